"""Reproduction of Table I of NASA TM-X-66180 (``ascent_gym.experiments.targeting.loi``), with
numbers.

Barbieri & Wyatt (1972) target a 317.37 kg lunar orbiter (c_e = 2.84 km/s) into i = 88.7 deg,
RCA = 2428.88 km, minimum eccentricity, for burns of 5 s to 20 min. Their Table I:

=========  ========  ===========  ======  ==========  ========  ==========
burn (s)   i (deg)   RCA (km)     e       pitch (deg) yaw (deg) iterations
=========  ========  ===========  ======  ==========  ========  ==========
5          88.76     2428.88      .0006   -178.5      .002      8
20         88.76     2428.88      .0004   -179.1      .002      7
60         88.76     2428.83      .0009   +179.3      .003      4
=========  ========  ===========  ======  ==========  ========  ==========

plus, in the text: t0 never moved more than 0.4 s from its guess, the circular speed at the
insertion point is 1.4207 km/s and the periapsis speed reached 1.421 km/s in all three cases.

Two printed values are read as misprints: the table's "88.76" deg against the text's constraint
"88.7" (every row targets 88.7 and meets it to the 1e-3 deg tolerance), and the 60 s row's RCA
"2428.83" against the 2428.88 km constraint, met on every other row (we meet 2428.88 within
0.01 km at 60 s as well).

Measured here (``pytest -s`` prints them), MINMAX with Broyden updates, each row's ignition
guess centring its delta-v on the r = RCA crossing (``ignition_guess="impulse_centroid"``, see
``experiments/targeting/loi.py``); t0 shift from that guess and from the burn-midpoint guess:

=========  ==================  ============  ==============  =========  ==========  ===========
burn (s)   pitch (deg)         e             iterations/fev  t0 shift   from T/2    RCA (km)
=========  ==================  ============  ==============  =========  ==========  ===========
5          -178.5002           0.000601      5 / 25          -0.004 s   -0.114 s    2428.87988
20         -178.6713           0.000607      5 / 25          -0.004 s   -0.446 s    2428.87987
60         -179.1276           0.000656      6 / 33          +0.004 s   -1.323 s    2428.88
900        +170.64             0.01204       29 / 104        -17.76 s   -37.67 s    2428.878
=========  ==================  ============  ==============  =========  ==========  ===========

With the midpoint guess t0 - T/2 (the guess before this change, still ``loi_problem``'s
default) the rows were the same to 4e-7 in e and 5e-4 deg, in 5 / 5 / 8 iterations (25 / 25 / 28
integrations), and t0 moved -0.11 / -0.45 / -1.33 s: the distance from that guess to the
minimum, 0.0221 T (an independent minimum: -0.101 / -0.432 / -1.316 s), which the report's
"never more than 0.4 s" rules out as its guess for the 20 and 60 s rows.

The 5 s row is the one the approach was constructed for (``envs/task/scenarios.py``). Against the
report: 20 s pitch +0.43 deg and e +0.00021; 60 s pitch 1.57 deg (we are 0.87 deg short of
retrograde on the other side of 180: -179.13 vs +179.3) and e -0.00024.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import minimize

from ascent_gym.envs.targeting.attitude import pitch_yaw_of
from ascent_gym.envs.targeting.constraints import eccentricity_components
from ascent_gym.envs.targeting.flight import IntegratedBurn, integrate_burn
from ascent_gym.envs.targeting.solver import solve
from ascent_gym.experiments.targeting import loi

pytestmark = pytest.mark.slow  # the LOI table's solves (Table I is in the fast test_targeting)

REPORT = {row.burn_duration_s: row for row in loi.TABLE_I}
MU_MOON = loi._scenario().body.mu_m3_s2
V_CIRC = math.sqrt(MU_MOON / loi.RCA_M)  # 1420.755 m/s
E_PER_M_S = 2.0 / V_CIRC  # de/d(dv) near a circle: e_r = r v_t^2 / mu - 1 ~ 2 dv / v_c


@pytest.fixture(scope="module")
def rows() -> dict[float, dict]:
    return {d: loi.table_row(d, with_exact_budget=False) for d in loi.DURATIONS_S}


@pytest.fixture(scope="module")
def exact_60() -> float:
    """Ideal delta-v at which the 60 s burn reaches e = 0 (a bracketed root of ~20 solves)."""
    return loi.exact_budget_dv_m_s(60.0)


def _wrapped_deg(a: float) -> float:
    return math.degrees(math.remainder(math.radians(a), 2.0 * math.pi))


def test_report_table_is_transcribed():
    assert [r.burn_duration_s for r in loi.TABLE_I] == [5.0, 20.0, 60.0]
    assert [r.pitch_deg for r in loi.TABLE_I] == [-178.5, -179.1, 179.3]
    assert [r.eccentricity for r in loi.TABLE_I] == [0.0006, 0.0004, 0.0009]
    assert [r.iterations for r in loi.TABLE_I] == [8, 7, 4]
    assert [r.rca_km for r in loi.TABLE_I] == [2428.88, 2428.88, 2428.83]
    # the printed 88.76 deg; the constraint targeted is the text's 88.7 deg
    assert all(r.inclination_deg == 88.76 for r in loi.TABLE_I)
    assert math.degrees(loi.INCLINATION_RAD) == pytest.approx(88.7, abs=1e-12)
    assert loi.RCA_M == 2428.88e3


@pytest.mark.parametrize("duration", loi.DURATIONS_S)
def test_rows_meet_the_constraints(rows, duration):
    row = rows[duration]
    assert row["converged"], row["reason"]
    # 88.7 deg (the text), not the table's 88.76 (a misprint), to the 1e-3 deg tolerance
    assert row["inclination_deg"] == pytest.approx(88.7, abs=1e-3)
    # 2428.88 km on every row; the report's 60 s row reads 2428.83 (treated as a misprint)
    assert row["rca_km"] == pytest.approx(2428.88, abs=0.01)
    if duration in REPORT:
        # short burns end essentially at an apsis (horizontal burnout: e_t is nulled for free);
        # the 15 min burn's minimum trades e_t against e_r (burnout off the apsis line)
        assert row["burnout_radius_km"] == pytest.approx(row["rca_km"], abs=0.01)


def test_5s_row_reproduces_the_report(rows):
    row, rep = rows[5.0], REPORT[5.0]
    print(f"\n5 s: pitch {row['pitch_deg']:.5f} deg, e {row['eccentricity']:.7f}")
    assert row["pitch_deg"] == pytest.approx(rep.pitch_deg, abs=0.05)  # measured -178.5001
    assert row["eccentricity"] == pytest.approx(rep.eccentricity, abs=2e-5)  # measured 0.000601
    # A 5 s burn is nearly impulsive: its direction is that of the impulsive delta-v at the
    # r = RCA crossing, v_c t_hat - v (2.4 deg off -t_hat, 1.6 deg off -v).
    r, v = loi.crossing_state()
    h = np.cross(r, v)
    t_hat = np.cross(h / np.linalg.norm(h), r / np.linalg.norm(r))
    dv = V_CIRC * t_hat - v
    pitch_imp, yaw_imp = pitch_yaw_of(r, v, dv / np.linalg.norm(dv))
    assert math.degrees(pitch_imp) == pytest.approx(-178.444, abs=1e-3)
    assert abs(yaw_imp) < 1e-12
    assert row["pitch_deg"] == pytest.approx(math.degrees(pitch_imp), abs=0.1)


@pytest.mark.parametrize(
    ("duration", "ours_pitch", "ours_e"),
    [
        # measured: -178.6713 deg / 0.0006069 (report -179.1 / 0.0004: +0.43 deg, +0.00021)
        (20.0, -178.671, 0.0006070),
        # measured: -179.1276 deg / 0.0006561 (report +179.3 / 0.0009: 1.57 deg across 180,
        # -0.00024); from the midpoint guess -179.1280 deg / 0.0006558
        (60.0, -179.127, 0.0006560),
    ],
)
def test_20s_and_60s_rows(rows, duration, ours_pitch, ours_e):
    row, rep = rows[duration], REPORT[duration]
    print(
        f"\n{duration:.0f} s: pitch {row['pitch_deg']:.5f} deg "
        f"(report {rep.pitch_deg}, diff {_wrapped_deg(row['pitch_deg'] - rep.pitch_deg):+.3f}), "
        f"e {row['eccentricity']:.7f} (report {rep.eccentricity}, diff "
        f"{row['eccentricity'] - rep.eccentricity:+.6f})"
    )
    # Our reproduction, tightly (regression: the solver stops on a 1e-3 relative change of J,
    # worth a few 1e-7 in e and a few 1e-4 deg in pitch).
    assert row["pitch_deg"] == pytest.approx(ours_pitch, abs=0.01)
    assert row["eccentricity"] == pytest.approx(ours_e, abs=5e-6)
    # The report, loosely: near-retrograde burns, e within 1e-3 of the printed value.
    assert abs(_wrapped_deg(row["pitch_deg"] - 180.0)) < 2.0
    assert abs(_wrapped_deg(rep.pitch_deg - 180.0)) < 2.0
    assert row["eccentricity"] == pytest.approx(rep.eccentricity, abs=1e-3)
    # The longer the burn, the further the fixed attitude turns from the impulsive one.
    assert abs(_wrapped_deg(row["pitch_deg"] - 180.0)) < abs(
        _wrapped_deg(rows[5.0]["pitch_deg"] - 180.0)
    )


@pytest.mark.parametrize("duration", (5.0, 20.0, 60.0))
def test_minmax_effort_and_t0_shift(rows, duration):
    row = rows[duration]
    print(
        f"\n{duration:.0f} s: {row['iterations']} iterations, {row['function_evaluations']} "
        f"integrations, t0 shift {row['t0_shift_s']:+.4f} s, yaw {row['yaw_deg']:.2e} deg"
    )
    # report: 8 / 7 / 4 iterations; measured 5 / 5 / 6 (25 / 25 / 33 integrations; from the
    # midpoint guess 5 / 5 / 8 with 25 / 25 / 28)
    assert row["iterations"] <= 8
    assert row["function_evaluations"] <= 60
    # report: t0 within 0.4 s of the guess; measured -0.004 / -0.004 / +0.004 s from the
    # impulse-centroid guess (from the midpoint guess: -0.11 / -0.45 / -1.33 s)
    assert row["ignition_guess"] == "impulse_centroid"
    assert abs(row["t0_shift_s"]) <= loi.REPORT_T0_SHIFT_BOUND_S
    assert abs(row["t0_shift_s"]) < 0.02
    # Our approach lies in the target plane: no yaw is needed (report: .002-.003 deg).
    assert abs(row["yaw_deg"]) < 1e-6


def test_nominal_solution_is_the_60s_row(rows):
    problem, res = loi.nominal_solution()
    assert res.converged
    assert problem.burn.duration_s == 60.0
    assert math.degrees(res.achieved["inclination_rad"]) == pytest.approx(88.7, abs=1e-3)
    assert res.achieved["min_eccentricity"] == rows[60.0]["eccentricity"]


@pytest.mark.parametrize("duration", (5.0, 20.0, 60.0))
def test_periapsis_and_circular_speed(rows, duration):
    row = rows[duration]
    # report: 1.421 km/s at periapsis on all three rows; measured 1.42118-1.42122
    assert row["periapsis_speed_km_s"] == pytest.approx(loi.REPORT_PERIAPSIS_SPEED_KM_S, abs=1e-3)
    # vis-viva at periapsis: v_p = sqrt(mu (1 + e) / r_p)
    v_p = math.sqrt(MU_MOON * (1.0 + row["eccentricity"]) / (row["rca_km"] * 1e3)) / 1e3
    assert row["periapsis_speed_km_s"] == pytest.approx(v_p, rel=1e-12)
    assert row["periapsis_speed_km_s"] > V_CIRC / 1e3
    # report: 1.4207 km/s; sqrt(mu / RCA) with the DE421 lunar GM gives 1.420755 (the report's
    # figure is truncated, or from a GM ~1e-5 smaller)
    assert V_CIRC / 1e3 == pytest.approx(loi.REPORT_CIRCULAR_SPEED_KM_S, abs=1e-4)


def test_budget_rule_is_the_speed_difference():
    r, v = loi.crossing_state()
    speed = float(np.linalg.norm(v))
    assert float(np.linalg.norm(r)) == pytest.approx(loi.RCA_M, abs=1e-3)
    sin_gamma = float(r @ v) / (np.linalg.norm(r) * speed)
    assert math.degrees(math.asin(sin_gamma)) == pytest.approx(0.8268, abs=1e-4)
    budget, impulsive = loi.speed_difference_dv_m_s(), loi.impulsive_dv_m_s()
    assert budget == pytest.approx(speed - V_CIRC, rel=1e-14)
    assert budget == pytest.approx(754.71, abs=0.01)
    # |v_c t - v|^2 - (v - v_c)^2 = 2 v v_c (1 - cos gamma): the 0.43 m/s the rule leaves out
    cos_gamma = math.sqrt(1.0 - sin_gamma**2)
    assert impulsive**2 - budget**2 == pytest.approx(2 * speed * V_CIRC * (1 - cos_gamma), rel=1e-6)
    assert impulsive - budget == pytest.approx(0.4263, abs=1e-4)
    # the engine is sized by it: ideal delta-v = c_e ln(m0 / m1) = the budget
    p = loi.loi_problem(20.0)
    c_e = p.burn.thrust_n / p.burn.mass_flow_kg_s
    m0 = p.coast_state[6]
    assert c_e * math.log(m0 / (m0 - p.burn.mass_flow_kg_s * 20.0)) == pytest.approx(budget)


def test_eccentricity_grows_by_2_over_v_circ_per_m_s_of_shortfall():
    budget = loi.speed_difference_dv_m_s()
    e = [
        solve(loi.loi_problem(20.0, budget_dv_m_s=x)).achieved["min_eccentricity"]
        for x in (budget, budget - 1.0)
    ]
    slope = e[1] - e[0]
    print(f"\nde/d(shortfall) = {slope:.5e} per m/s, 2 / v_c = {E_PER_M_S:.5e}")
    # measured 1.4101e-3 vs 1.4077e-3 (+0.17 %)
    assert E_PER_M_S == pytest.approx(1.4e-3, abs=1e-5)
    assert slope == pytest.approx(E_PER_M_S, rel=0.02)


def test_gravity_loss_grows_with_burn_duration(rows, exact_60):
    budget, impulsive = loi.speed_difference_dv_m_s(), loi.impulsive_dv_m_s()
    loss_60 = exact_60 - impulsive
    shortfall_60 = exact_60 - budget
    print(
        f"\n60 s: exact budget {exact_60:.4f} m/s, loss {loss_60:.4f}, shortfall {shortfall_60:.4f}"
    )
    # measured: 755.1742 m/s, finite-burn loss 0.0386 m/s, shortfall 0.4649 m/s (667549c,
    # whose min-e solves stopped earlier: 755.1910, 0.0554, 0.4817). The loss is close to the
    # fixed-attitude steering loss dv (nT)^2 / 24 = 0.0388 m/s with n = v_c / RCA.
    assert exact_60 > impulsive > budget
    assert 0.0 < loss_60 < 0.2
    # the 60 s row's e is that shortfall at 2 / v_c per m/s (measured ratio 1.002)
    assert rows[60.0]["eccentricity"] == pytest.approx(E_PER_M_S * shortfall_60, rel=0.2)
    # The 900 s row at the same budget: its e implies a loss ~ T^2 times the 60 s one. The
    # fixed-attitude steering loss scales as dv (w T)^2 / 24, so 900 s should lose ~15^2 = 225
    # times more. (exact_budget_dv_m_s(900) = 763.350 m/s, 30 s to compute, is a loss of 8.21
    # m/s, x213; the e-implied one is 9.59 m/s, x248: at a 8.6 m/s shortfall e has grown 16 %
    # past the 2 / v_c slope. 667549c: 764.543 m/s, 9.41 m/s, e-implied 10.0 m/s.)
    e_900 = rows[900.0]["eccentricity"]
    loss_900 = e_900 / E_PER_M_S - (impulsive - budget)
    print(f"900 s: e {e_900:.5f}, implied loss {loss_900:.3f} m/s, x{loss_900 / loss_60:.0f}")
    # measured 210 at e 0.01204, loss 8.12 m/s (248 at e 0.0141 before the targeter's
    # unweighted second stage; 667549c: 180)
    assert 0.5 * 225 < loss_900 / loss_60 < 2.0 * 225
    assert e_900 > 10 * rows[60.0]["eccentricity"]


def _true_minimum_eccentricity(duration: float) -> tuple[float, float]:
    """Minimum of e itself (not e_r^2 + 100 e_t^2) on the constraints, by SLSQP from MINMAX."""
    problem = loi.loi_problem(duration)
    res = solve(problem)
    y0 = np.array([res.ignition_time_s, res.pitch_rad, res.yaw_rad])
    scale = np.array([1.0, 1e-3, 1e-3])
    cache: dict[bytes, IntegratedBurn] = {}

    def integrated(x: np.ndarray) -> IntegratedBurn:
        key = np.asarray(x, dtype=float).tobytes()
        if key not in cache:
            cache[key] = integrate_burn(problem, np.array([*(y0 + x * scale), 0.0]))
        return cache[key]

    def e2(x: np.ndarray) -> float:
        s = integrated(x).final_state
        e_r, e_t = eccentricity_components(np.array(s[:3]), np.array(s[3:6]), MU_MOON)
        return 1e6 * (e_r * e_r + e_t * e_t)

    def constraints(x: np.ndarray) -> np.ndarray:
        el = integrated(x).elements
        assert el is not None
        return np.array(
            [
                (el.inclination_rad - loi.INCLINATION_RAD) / math.radians(1e-3),
                (el.periapsis_radius_m - loi.RCA_M) / 10.0,
            ]
        )

    out = minimize(
        e2,
        np.zeros(3),
        method="SLSQP",
        constraints=[{"type": "eq", "fun": constraints}],
        options=dict(ftol=1e-14, maxiter=200),
    )
    assert out.success, out.message
    assert np.all(np.abs(constraints(out.x)) < 1e-3)
    return res.achieved["min_eccentricity"], math.sqrt(out.fun / 1e6)


def test_minimum_eccentricity_of_the_60s_row_against_slsqp():
    minmax, true_min = _true_minimum_eccentricity(60.0)
    print(f"\n60 s: MINMAX e {minmax:.7f}, SLSQP on e {true_min:.7f}")
    # measured 0.0006558 vs 0.0006544: the transverse weight costs 0.2 % (667549c: 0.28 %)
    assert true_min <= minmax * (1 + 1e-9)
    assert minmax == pytest.approx(true_min, rel=5e-3)


@pytest.mark.slow
def test_minimum_eccentricity_of_a_long_burn_is_the_minimum():
    minmax, true_min = _true_minimum_eccentricity(900.0)
    assert minmax == pytest.approx(true_min, rel=0.01)


# --------------------------------------------------------------------------------------------
# The ignition-time guess and the report's "t0 never varied by more than 0.4 s"
# --------------------------------------------------------------------------------------------

TABLE_I_DURATIONS = tuple(r.burn_duration_s for r in loi.TABLE_I)


def _propellant_fraction(duration: float) -> float:
    p = loi.loi_problem(duration)
    return p.burn.mass_flow_kg_s * duration / p.coast_state[6]


def test_impulse_centroid_fraction_is_the_acceleration_weighted_mean_time():
    from scipy.integrate import quad

    for mu in (1e-6, 5e-4, 1e-3, 0.05, _propellant_fraction(20.0), 0.9):
        # a(s) ~ 1 / (1 - mu s) over s = t / T in [0, 1]
        num = quad(lambda s, mu=mu: s / (1.0 - mu * s), 0.0, 1.0, epsabs=0, epsrel=1e-13)[0]
        den = quad(lambda s, mu=mu: 1.0 / (1.0 - mu * s), 0.0, 1.0, epsabs=0, epsrel=1e-13)[0]
        assert loi.impulse_centroid_fraction(mu) == pytest.approx(num / den, rel=1e-10)
    assert loi.impulse_centroid_fraction(0.0) == 0.5  # an impulse: its middle
    # the mass falls by the same ratio on every row (the engine is sized to one delta-v)
    fractions = [loi.impulse_centroid_fraction(_propellant_fraction(d)) for d in loi.DURATIONS_S]
    assert fractions == pytest.approx([0.52212] * 4, abs=1e-5)
    for bad in (-0.1, 1.0, math.nan):
        with pytest.raises(ValueError, match="propellant_fraction"):
            loi.impulse_centroid_fraction(bad)


def test_ignition_guess_conventions():
    t_c = loi.crossing_time_s()
    for d in loi.DURATIONS_S:
        # loi_problem's default is unchanged: the burn's middle on the crossing, bit for bit
        assert loi.loi_problem(d).ignition_guess_s == t_c - 0.5 * d
        centroid = loi.loi_problem(d, ignition_guess="impulse_centroid").ignition_guess_s
        assert t_c - centroid == pytest.approx(0.52212 * d, rel=1e-5)
    with pytest.raises(ValueError, match="ignition guess 'start'"):
        loi.loi_problem(20.0, ignition_guess="start")
    with pytest.raises(ValueError, match="ignition guess"):
        loi.table_row(20.0, ignition_guess="Midpoint", with_exact_budget=False)


def _independent_minimum_t0(duration: float) -> float:
    """t0 of the minimum-e burn, by our own flight and SLSQP: no code of the targeter.

    Two-body coast (DOP853, dense output) and fixed-inertial-direction burn (DOP853), the same
    pitch/yaw frame (report's Figure II), e from the eccentricity vector, i and RCA as equality
    constraints. Returns t0 - (t_c - T / 2), s.
    """
    sc = loi._scenario()
    mu = sc.body.mu_m3_s2
    burn, m0 = loi.loi_problem(duration).burn, sc.vehicle.gross_mass_kg  # the engine sizing

    def gravity(y: np.ndarray) -> np.ndarray:
        return -mu * y[:3] / np.linalg.norm(y[:3]) ** 3

    t_c = loi.crossing_time_s()
    coast = solve_ivp(
        lambda t, y: np.concatenate([y[3:], gravity(y)]),
        (0.0, t_c + 5.0),
        np.array(sc.initial_cartesian_state()[:6], float),
        method="DOP853",
        rtol=1e-13,
        atol=1e-7,
        dense_output=True,
    )
    midpoint = t_c - 0.5 * duration
    cache: dict[tuple[float, ...], tuple[float, float, float]] = {}

    def orbit(x: np.ndarray) -> tuple[float, float, float]:
        key = tuple(x)
        if key not in cache:
            s = coast.sol(midpoint + x[0])
            r, v = s[:3], s[3:]
            v_hat = v / np.linalg.norm(v)
            h_hat = np.cross(r, v) / np.linalg.norm(np.cross(r, v))
            pitch, yaw = math.pi + 1e-3 * x[1], 1e-3 * x[2]
            u = (
                math.cos(yaw) * (math.cos(pitch) * v_hat + math.sin(pitch) * np.cross(v_hat, h_hat))
                + math.sin(yaw) * h_hat
            )
            acc = burn.thrust_n * u

            def rhs(t: float, y: np.ndarray) -> np.ndarray:
                return np.concatenate([y[3:], gravity(y) + acc / (m0 - burn.mass_flow_kg_s * t)])

            y = solve_ivp(rhs, (0.0, duration), s, method="DOP853", rtol=1e-12, atol=1e-8).y[:, -1]
            r, v = y[:3], y[3:]
            h = np.cross(r, v)
            e = float(np.linalg.norm(((v @ v - mu / np.linalg.norm(r)) * r - (r @ v) * v) / mu))
            cache[key] = (e, math.acos(h[2] / np.linalg.norm(h)), float(h @ h) / mu / (1.0 + e))
        return cache[key]

    def constraints(x: np.ndarray) -> np.ndarray:
        _, inc, rp = orbit(x)
        return np.array([(inc - loi.INCLINATION_RAD) / math.radians(1e-3), (rp - loi.RCA_M) / 10])

    out = minimize(
        lambda x: 1e6 * orbit(x)[0] ** 2,
        np.zeros(3),
        method="SLSQP",
        constraints=[{"type": "eq", "fun": constraints}],
        options=dict(ftol=1e-12, maxiter=200),
    )
    assert out.success, out.message
    assert np.all(np.abs(constraints(out.x)) < 1e-3)
    return float(out.x[0])


@pytest.mark.parametrize("duration", TABLE_I_DURATIONS)
def test_t0_shift_is_the_delta_v_centroid_offset(rows, duration):
    """The midpoint guess's 0.45 / 1.33 s are where the minimum is; the new guess is on it."""
    row = rows[duration]
    offset = (loi.impulse_centroid_fraction(_propellant_fraction(duration)) - 0.5) * duration
    independent = _independent_minimum_t0(duration)  # from t_c - T/2
    print(
        f"\n{duration:.0f} s: minimum from the T/2 guess: 0.0221 T = {-offset:+.4f}, independent "
        f"{independent:+.4f}, MINMAX {row['t0_from_midpoint_s']:+.4f} s; from the centroid guess "
        f"MINMAX {row['t0_shift_s']:+.4f} s"
    )
    # measured independent: -0.1005 / -0.4322 / -1.3158 s (offsets 0.1106 / 0.4424 / 1.3272):
    # the first-order argument to 0.011 s, a difference that does not grow with T
    assert independent == pytest.approx(-offset, abs=0.015)
    # ours agrees with it (measured within 0.014 s: the stopping rule's 1e-3 of J)
    assert row["t0_from_midpoint_s"] == pytest.approx(independent, abs=0.02)
    # The explained behaviour: from the midpoint guess the minimum is out of the report's 0.4 s
    # on the 20 and 60 s rows (any burn over 0.4 / 0.0221 = 18 s) ...
    assert (abs(independent) > loi.REPORT_T0_SHIFT_BOUND_S) == (duration >= 20.0)
    # ... and from the impulse-centroid guess inside it, by a wide margin, on every row
    assert abs(independent + offset) < 0.1 * loi.REPORT_T0_SHIFT_BOUND_S
    assert abs(row["t0_shift_s"]) < 0.1 * loi.REPORT_T0_SHIFT_BOUND_S


@pytest.fixture(scope="module")
def midpoint_rows() -> dict[float, dict]:
    """The Table I rows from the guess t_c - T/2 (the burn's middle on the crossing)."""
    return {
        d: loi.table_row(d, ignition_guess="midpoint", with_exact_budget=False)
        for d in TABLE_I_DURATIONS
    }


def test_both_guesses_reach_the_same_minimum(rows, midpoint_rows):
    for d in TABLE_I_DURATIONS:
        mid, cen = midpoint_rows[d], rows[d]
        assert mid["converged"] and cen["converged"]
        assert mid["ignition_guess"] == "midpoint"
        # the midpoint guess moves t0 by the offset (measured -0.114 / -0.446 / -1.329 s)
        assert mid["t0_shift_s"] == pytest.approx(mid["t0_from_midpoint_s"], abs=1e-12)
        assert mid["t0_from_midpoint_s"] == pytest.approx(-0.0221 * d, abs=0.02)
        # same solution to the stopping rule (measured <= 0.006 s, 3.2e-7, 4.2e-4 deg)
        assert mid["t0_from_crossing_s"] == pytest.approx(cen["t0_from_crossing_s"], abs=0.01)
        assert mid["eccentricity"] == pytest.approx(cen["eccentricity"], abs=1e-6)
        assert mid["pitch_deg"] == pytest.approx(cen["pitch_deg"], abs=2e-3)


def test_holding_t0_at_the_midpoint_guess_costs_eccentricity(rows):
    """t0 is observable: had the report's iteration not moved it from t_c - T/2, e would show it."""
    held = []
    for d in TABLE_I_DURATIONS:
        res = solve(replace(loi.loi_problem(d, ignition_guess="midpoint"), free=("pitch", "yaw")))
        assert res.converged
        held.append(res.achieved["min_eccentricity"])
    free = [rows[d]["eccentricity"] for d in TABLE_I_DURATIONS]
    print(f"\ne with t0 held at t_c - T/2: {held}; free: {free}")
    # measured 0.000603 / 0.000623 / 0.000712 vs 0.000601 / 0.000607 / 0.000656
    assert all(h > f for h, f in zip(held, free, strict=True))
    assert held[2] - free[2] > 5e-5  # 60 s: +8.5 %


def test_printout_explains_the_t0_shift(rows, midpoint_rows):
    from ascent_gym.experiments.targeting.target_report import loi_table_text

    text = loi_table_text([rows[d] for d in loi.DURATIONS_S])
    print("\n" + text)
    assert "from T/2 guess [s]" in text
    assert "largest on the Table I rows 0.004 s, inside the report's 0.4 s" in text
    assert "delta-v centroid, 0.5221 of the burn" in text and "0.0221 T away" in text
    assert "-0.11, -0.45, -1.32 s" in text  # the midpoint distances, measured on the same minimum
    assert "The 900 s row (not in Table I) moves -17.76 s" in text
    # from the midpoint guess the same printout says that the report's bound is broken
    text = loi_table_text([midpoint_rows[d] for d in TABLE_I_DURATIONS])
    assert "from the 'midpoint' guess; largest on the Table I rows 1.329 s, OUTSIDE" in text
