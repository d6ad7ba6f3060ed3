"""Checks of the finite-burn targeter (``ascent_gym.envs.targeting``), with numbers.

The method is that of Barbieri & Wyatt, NASA TM-X-66180 (1972): coast to ``t0``, burn with a
thrust direction fixed in inertial space (or turning at a constant pitch rate, the report's option
(iv)), and iterate on ``(t0, pitch, yaw[, pitch rate])`` by MINMAX damped least squares.

References used here, all independent of the code under test:

* the Hohmann first impulse ``v1 (sqrt(2 r2 / (r1 + r2)) - 1)`` between circular and elliptic
  orbits, and the vis-viva sensitivity ``da/dv = 2 a^2 v / mu`` at periapsis;
* the steering loss of a burn held at a fixed inertial attitude while the velocity turns at the
  orbital rate ``n``: the thrust is misaligned by an angle ``phi(t)`` that sweeps ``n T``, and the
  along-track delta-v falls short by ``dv <phi^2> / 2``: ``dv (n T)^2 / 24`` for a burn centred on
  the velocity (``phi`` uniform on ``+-nT/2``), four times that, ``dv (n T)^2 / 6``, for one
  aligned with the velocity at ignition (``phi`` uniform on ``[0, nT]``);
* the impulsive plane change at a node, ``tan(delta_i) = dv_n / (v + dv_t)``, and its small-angle
  form ``delta_i ~ dv sin(yaw) / v``;
* the rocket equation and its closed-form quadrature in free space, for a thrust vector turning
  at a constant rate (``scipy.integrate.quad``);
* ``scipy``'s DOP853 at rtol 1e-12 (the targeter's own reference integrator option).

The measured figures quoted in comments are from this suite (run ``pytest -s`` to print them), at
commit 41b0ca8 (Broyden MINMAX); where the plain scheme of 667549c differed it is quoted too. Tests
marked ``xfail(strict=True)`` isolate bugs found while writing this file (the reason names the
place and the fix); they flip to failures once fixed, to be unmarked.
"""

from __future__ import annotations

import math
from dataclasses import fields, replace

import numpy as np
import pytest
from scipy.integrate import quad

from ascent_gym.envs.physics.dynamics import CartesianState, Cutoff
from ascent_gym.envs.physics.orbits import ClassicalElements, elements_to_state, state_to_elements
from ascent_gym.envs.targeting import solver
from ascent_gym.envs.targeting.attitude import attitude_frame, pitch_yaw_of, thrust_direction
from ascent_gym.envs.targeting.constraints import (
    CONSTRAINT_NAMES,
    OBJECTIVE_NAMES,
    Constraint,
    eccentricity_components,
    residual_weights,
)
from ascent_gym.envs.targeting.flight import integrate_burn
from ascent_gym.envs.targeting.problem import (
    Burn,
    MinmaxSettings,
    TargetingError,
    TargetingProblem,
    TargetingResult,
    with_integrator,
)
from ascent_gym.envs.targeting.solver import TRANSVERSE_WEIGHT, residuals, solve
from ascent_gym.envs.task.scenarios import SCENARIOS
from ascent_gym.experiments.targeting import loi

# --------------------------------------------------------------------------------------------
# An Earth orbit-to-orbit transfer with closed-form answers
# --------------------------------------------------------------------------------------------

MU = 3.986004418e14  # m^3/s^2
R_EARTH = 6.371e6  # m
R1 = R_EARTH + 300e3  # circular parking orbit
R2 = R_EARTH + 1000e3  # apoapsis of the transfer orbit
V1 = math.sqrt(MU / R1)
N1 = V1 / R1  # orbital rate, rad/s
A_TRANSFER = 0.5 * (R1 + R2)
DV_HOHMANN = V1 * (math.sqrt(2.0 * R2 / (R1 + R2)) - 1.0)  # 190.33 m/s
M0 = 1000.0  # kg
C_E = 3000.0  # m/s
BURN_S = 10.0  # short, high-thrust burn (T/W ~ 2)
INCLINATION = math.radians(28.5)


def mass_flow_for(dv: float, duration: float = BURN_S, m0: float = M0, c_e: float = C_E) -> float:
    """Mass flow whose burn of ``duration`` gives the ideal (rocket equation) delta-v ``dv``."""
    return m0 * (1.0 - math.exp(-dv / c_e)) / duration


def leo_state() -> CartesianState:
    """Circular 300 km orbit at 28.5 deg, at its ascending node at t = 0."""
    el = ClassicalElements(R1, 0.0, INCLINATION, 0.3, 0.0, 0.0)
    r, v = elements_to_state(el, MU)
    return CartesianState(*r, *v, M0)


def hohmann_problem(tolerance: float | None = None, a_target: float = A_TRANSFER, **kw: object):
    """First Hohmann burn, 300 km circular -> 300 x 1000 km, ideal delta-v = the impulse."""
    mdot = mass_flow_for(DV_HOHMANN)
    args = dict(
        mu_m3_s2=MU,
        coast_state=leo_state(),
        burn=Burn(mdot * C_E, mdot, duration_s=BURN_S),
        constraints=(
            Constraint("periapsis_radius_m", R1, tolerance),
            Constraint("semi_major_axis_m", a_target, tolerance),
        ),
        ignition_guess_s=0.0,
        pitch_guess_rad=0.1,  # 5.7 deg off prograde
        yaw_guess_rad=0.05,  # 2.9 deg out of plane
        free=("ignition_time", "pitch", "yaw"),
        min_radius_m=R_EARTH,
    )
    args.update(kw)
    return TargetingProblem(**args)  # type: ignore[arg-type]


def centred_steering_loss(dv: float = DV_HOHMANN, duration: float = BURN_S) -> float:
    """Delta-v lost by a fixed-attitude burn centred on the turning velocity: dv (nT)^2 / 24."""
    return dv * (N1 * duration) ** 2 / 24.0


def semi_major_axis_per_dv() -> float:
    """``da/dv = 2 a^2 v_p / mu`` at the periapsis of the transfer orbit, s."""
    v_p = math.sqrt(MU * (2.0 / R1 - 1.0 / A_TRANSFER))
    return 2.0 * A_TRANSFER**2 * v_p / MU


def controls(res: TargetingResult) -> np.ndarray:
    return np.array([res.ignition_time_s, res.pitch_rad, res.yaw_rad, res.pitch_rate_rad_s])


# --------------------------------------------------------------------------------------------
# Constraint, Burn and TargetingProblem validation
# --------------------------------------------------------------------------------------------


def test_constraint_rejects_unknown_name_and_lists_the_valid_ones():
    with pytest.raises(ValueError) as err:
        Constraint("apoapsis_radius_m", 7e6)
    msg = str(err.value)
    assert "'apoapsis_radius_m'" in msg
    for name in ("semi_major_axis_m", "periapsis_radius_m", "inclination_rad", "min_eccentricity"):
        assert name in msg
    # Every documented name is accepted, and the report's list (its "arrival energy" both as
    # C3 and as specific energy) is all there.
    for name in CONSTRAINT_NAMES:
        Constraint(name, 0.0)
    report = (
        "semi_major_axis_m",
        "eccentricity",
        "inclination_rad",
        "argument_of_periapsis_rad",
        "true_anomaly_rad",
        "periapsis_radius_m",
        "raan_rad",
        "c3_m2_s2",
        "periapsis_speed_m_s",
        "time_from_periapsis_s",
        "angular_momentum_m2_s",
    )
    assert set(report) <= set(CONSTRAINT_NAMES)


@pytest.mark.parametrize("name", OBJECTIVE_NAMES)
def test_objectives_reject_non_zero_targets(name):
    with pytest.raises(ValueError, match="objective"):
        Constraint(name, 1e-3)
    c = Constraint(name)
    assert c.is_objective and c.target == 0.0


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(tolerance=0.0),
        dict(tolerance=-1.0),
        dict(tolerance=math.nan),
        dict(tolerance=math.inf),
        dict(weight=0.0),
        dict(weight=-2.0),
        dict(weight=math.nan),
        dict(target=math.inf),
        dict(target=math.nan),
    ],
)
def test_constraint_rejects_bad_tolerance_weight_and_target(kwargs):
    args = dict(name="semi_major_axis_m", target=7e6) | kwargs
    with pytest.raises(ValueError, match="Constraint"):
        Constraint(**args)


def test_constraint_scale_defaults_and_rows():
    assert Constraint("periapsis_radius_m", 7e6).scale == 10.0  # 10 m default
    assert Constraint("inclination_rad", 1.0).scale == pytest.approx(math.radians(1e-3))
    assert Constraint("periapsis_radius_m", 7e6, tolerance=0.5).scale == 0.5
    assert Constraint("min_eccentricity").rows == 2  # two eccentricity-vector rows
    assert Constraint("eccentricity", 0.1).rows == 1


def test_angle_residuals_wrap_and_are_target_minus_achieved():
    deg = math.radians
    raan = Constraint("raan_rad", deg(359.0))
    # target - achieved = 358 deg, wrapped: -2 deg (the short way round).
    assert raan.residual(deg(1.0)) == pytest.approx(deg(-2.0), abs=1e-14)
    assert Constraint("raan_rad", deg(1.0)).residual(deg(359.0)) == pytest.approx(deg(2.0))
    assert Constraint("argument_of_periapsis_rad", deg(10.0)).residual(deg(30.0)) == (
        pytest.approx(deg(-20.0))
    )
    # +180 deg stays +180 (the interval is closed above).
    assert Constraint("true_anomaly_rad", math.pi).residual(0.0) == pytest.approx(math.pi)
    # Non-angles are not wrapped.
    assert Constraint("semi_major_axis_m", 7e6).residual(7e6 - 100.0) == pytest.approx(100.0)
    assert Constraint("periapsis_radius_m", 10.0).residual(10.0 + 7.0) == pytest.approx(-7.0)


def test_angle_residual_never_returns_minus_pi():
    # target 0, achieved 180 deg: target - achieved = -pi, which (-pi, pi] writes as +pi.
    d = Constraint("raan_rad", 0.0).residual(math.pi)
    assert -math.pi < d <= math.pi


def test_burn_needs_exactly_one_of_duration_and_cutoff():
    cut = Cutoff("energy", -3e7)
    with pytest.raises(ValueError, match="exactly one"):
        Burn(1e3, 0.3)
    with pytest.raises(ValueError, match="exactly one"):
        Burn(1e3, 0.3, duration_s=10.0, cutoff=cut)
    Burn(1e3, 0.3, duration_s=10.0)
    Burn(1e3, 0.3, cutoff=cut, max_duration_s=100.0)
    for bad in (
        dict(thrust_n=0.0, mass_flow_kg_s=0.3, duration_s=10.0),
        dict(thrust_n=1e3, mass_flow_kg_s=-0.3, duration_s=10.0),
        dict(thrust_n=1e3, mass_flow_kg_s=0.3, duration_s=0.0),
        dict(thrust_n=1e3, mass_flow_kg_s=0.3, cutoff=cut, max_duration_s=0.0),
    ):
        with pytest.raises(ValueError):
            Burn(**bad)


def test_targeting_problem_validation():
    base = hohmann_problem()
    with pytest.raises(ValueError, match="free"):
        replace(base, free=("roll",))
    with pytest.raises(ValueError, match="free"):
        replace(base, free=())
    with pytest.raises(ValueError, match="free"):
        replace(base, free=("pitch", "pitch"))
    with pytest.raises(ValueError, match="integrator"):
        replace(base, integrator="euler")
    with pytest.raises(ValueError, match="at least one constraint"):
        replace(base, constraints=())
    with pytest.raises(ValueError, match="rk4_step_s"):
        replace(base, rk4_step_s=0.0)
    # Ignition guess outside the bounds.
    with pytest.raises(ValueError, match="ignition_bounds_s"):
        replace(base, ignition_guess_s=-1.0, ignition_bounds_s=(0.0, 100.0))
    with pytest.raises(ValueError, match="ignition_bounds_s"):
        replace(base, ignition_guess_s=100.5, ignition_bounds_s=(0.0, 100.0))
    replace(base, ignition_guess_s=100.0, ignition_bounds_s=(0.0, 100.0))  # bounds are inclusive
    # A fixed-duration burn that uses all the mass, or more.
    with pytest.raises(ValueError, match="more mass"):
        replace(base, burn=Burn(3e5, 100.0, duration_s=10.0))  # 1000 kg of 1000 kg
    with pytest.raises(ValueError, match="more mass"):
        replace(base, burn=Burn(3e5, 100.0, duration_s=12.0))
    replace(base, burn=Burn(3e5, 100.0, duration_s=9.99))


def _sivb_cutoff_problem(**burn_kw: object) -> TargetingProblem:
    sc = SCENARIOS["sivb-parking185"]
    eng = sc.vehicle.engine
    return TargetingProblem(
        sc.body.mu_m3_s2,
        sc.initial_cartesian_state(),
        Burn(eng.thrust_n, eng.mass_flow_kg_s, **burn_kw),  # type: ignore[arg-type]
        (Constraint("periapsis_radius_m", sc.target.periapsis_radius_m(sc.body)),),
        ignition_guess_s=0.0,
        pitch_guess_rad=0.0,
        free=("pitch",),
    )


def test_cutoff_burn_longer_than_the_mass_allows_is_rejected():
    sc = SCENARIOS["sivb-parking185"]
    # 167 t at 242 kg/s is gone after 689.5 s; max_duration_s = 1000 s cannot be integrated.
    assert sc.vehicle.gross_mass_kg / sc.vehicle.engine.mass_flow_kg_s < 1000.0
    with pytest.raises(ValueError, match="mass"):
        _sivb_cutoff_problem(cutoff=sc.cutoff_rule, max_duration_s=1000.0)


def test_unreachable_cutoff_is_reported_infeasible():
    # An energy cutoff far above escape is never met: the whole 167 t would be burnt.
    problem = _sivb_cutoff_problem(cutoff=Cutoff("energy", 1e12))
    integrated = integrate_burn(problem, problem.guess)
    assert not integrated.feasible
    assert integrated.reason


def test_cutoff_burn_stops_on_the_rule_and_the_mass_drop_is_mdot_times_duration():
    sc = SCENARIOS["sivb-parking185"]
    problem = _sivb_cutoff_problem(cutoff=sc.cutoff_rule, max_duration_s=sc.vehicle.burn_time_s)
    integrated = integrate_burn(problem, problem.guess)
    assert integrated.feasible
    r, v = np.array(integrated.final_state[:3]), np.array(integrated.final_state[3:6])
    v_h = float(np.linalg.norm(np.cross(r, v))) / float(np.linalg.norm(r))
    assert v_h == pytest.approx(sc.cutoff_rule.target, abs=1e-6)  # the rule is met at cutoff
    used = sc.vehicle.gross_mass_kg - integrated.final_state[6]
    assert used == pytest.approx(sc.vehicle.engine.mass_flow_kg_s * integrated.burn_duration_s)
    assert 0.0 < integrated.burn_duration_s < sc.vehicle.burn_time_s


# --------------------------------------------------------------------------------------------
# Attitude angles
# --------------------------------------------------------------------------------------------


def _random_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    r = rng.normal(size=3) * 7e6
    v = rng.normal(size=3) * 7e3
    return r, v


def test_thrust_direction_and_pitch_yaw_of_are_inverses():
    rng = np.random.default_rng(20240601)
    for _ in range(200):
        r, v = _random_state(rng)
        pitch = rng.uniform(-math.pi, math.pi)
        yaw = rng.uniform(-0.499 * math.pi, 0.499 * math.pi)
        d = thrust_direction(r, v, pitch, yaw)
        assert np.linalg.norm(d) == pytest.approx(1.0, abs=1e-14)
        p2, y2 = pitch_yaw_of(r, v, d)
        assert math.remainder(p2 - pitch, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        assert y2 == pytest.approx(yaw, abs=1e-12)
        # and the other way round, from a random unit vector
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        np.testing.assert_allclose(thrust_direction(r, v, *pitch_yaw_of(r, v, u)), u, 0, 1e-13)


def test_reference_attitudes():
    rng = np.random.default_rng(7)
    for _ in range(50):
        r, v = _random_state(rng)
        v_hat = v / np.linalg.norm(v)
        h_hat = np.cross(r, v) / np.linalg.norm(np.cross(r, v))
        np.testing.assert_allclose(thrust_direction(r, v, 0.0, 0.0), v_hat, 0, 1e-15)
        # pitch 180 deg is retrograde (anti-velocity), either sign
        np.testing.assert_allclose(thrust_direction(r, v, math.pi, 0.0), -v_hat, 0, 1e-15)
        np.testing.assert_allclose(thrust_direction(r, v, -math.pi, 0.0), -v_hat, 0, 1e-15)
        # yaw +90 deg is the orbit normal h = r x v, whatever the pitch
        np.testing.assert_allclose(thrust_direction(r, v, 1.234, math.pi / 2), h_hat, 0, 1e-15)
        # pitch +90 deg: in the plane, normal to v, and "up" (positive radial component; always
        # so, since r . (v_hat x h_hat) = |r x v_hat| > 0)
        up = thrust_direction(r, v, math.pi / 2, 0.0)
        assert abs(up @ v_hat) < 1e-15 and abs(up @ h_hat) < 1e-15
        assert up @ r / np.linalg.norm(r) > 0.0
        assert up @ r / np.linalg.norm(r) == pytest.approx(
            np.linalg.norm(np.cross(r / np.linalg.norm(r), v_hat)), rel=1e-12
        )


def test_eccentricity_components_square_sum_is_e_squared():
    rng = np.random.default_rng(3)
    for _ in range(50):
        r, v = _random_state(rng)
        e_r, e_t = eccentricity_components(r, v, MU)
        e = state_to_elements(r, v, MU).eccentricity
        assert math.hypot(e_r, e_t) == pytest.approx(e, rel=1e-11, abs=1e-14)


# --------------------------------------------------------------------------------------------
# Orbit-to-orbit transfers against closed forms
# --------------------------------------------------------------------------------------------


def test_hohmann_first_burn_targeted_from_scratch():
    problem = hohmann_problem()
    res = solve(problem)
    print(
        f"\nHohmann: {res.iterations} it, {res.function_evaluations} fev, pitch "
        f"{math.degrees(res.pitch_rad):.4f} deg, yaw {math.degrees(res.yaw_rad):.4f} deg, "
        f"residuals {res.residuals}"
    )
    # measured: 6 iterations, 13 integrations (667549c: 5 / 36)
    assert res.converged, res.reason
    assert res.iterations <= 10
    for c in problem.constraints:
        assert abs(res.residuals[c.name]) <= c.scale
    el = res.integrated.elements
    assert el is not None
    # ra = 2 a - rp, so the two 10 m tolerances allow 30 m of apoapsis error (measured -12.0 m).
    assert abs(el.apoapsis_radius_m - R2) <= 30.0
    # The 10 m tolerance on a is a delta-v tolerance of 10 m / (da/dv) = 5.1 mm/s. A yaw beta
    # costs dv (1 - cos beta): within 5.1 mm/s only if |beta| <= sqrt(2 * 5.1e-3 / 190) = 0.42
    # deg; the same cosine bound holds for the pitch around the centred attitude -nT/2.
    angle_bound = math.sqrt(2.0 * 10.0 / semi_major_axis_per_dv() / DV_HOHMANN)
    assert math.degrees(angle_bound) == pytest.approx(0.42, abs=0.01)
    assert abs(res.yaw_rad) <= angle_bound  # measured 0.078 deg
    assert abs(res.pitch_rad + 0.5 * N1 * BURN_S) <= angle_bound  # measured pitch -0.067 deg
    # The ignition time along a circular orbit is a symmetry: it must not wander.
    assert abs(res.ignition_time_s) < 1e-3
    # The mass used is exactly the burn's: rocket equation gives the Hohmann impulse.
    m_end = res.integrated.final_state[6]
    assert C_E * math.log(M0 / m_end) == pytest.approx(DV_HOHMANN, rel=1e-12)


def test_fixed_attitude_steering_loss_matches_closed_form():
    """A 1 m tolerance cannot be met: the fixed-attitude loss costs 2.09 m of semi-major axis.

    The best point must be the centred burn (pitch = -nT/2 at ignition), falling short in ``a``
    by ``(da/dv) dv (nT)^2 / 24``, and it must be reported as not converged.
    """
    problem = hohmann_problem(tolerance=1.0, free=("pitch", "yaw"))
    res = solve(problem)
    shortfall = centred_steering_loss() * semi_major_axis_per_dv()
    print(
        f"\nsteering loss: a short by {res.residuals['semi_major_axis_m']:.4f} m "
        f"(closed form {shortfall:.4f} m), pitch {math.degrees(res.pitch_rad):.5f} deg "
        f"(-nT/2 = {-math.degrees(0.5 * N1 * BURN_S):.5f}), {res.reason}"
    )
    # measured: 2.0857 m vs 2.0859 m closed form; pitch -0.33546 deg vs -0.33195 deg.
    assert shortfall == pytest.approx(2.086, abs=1e-3)
    assert not res.converged
    assert res.reason == "no step decreases the performance index"
    assert res.residuals["semi_major_axis_m"] == pytest.approx(shortfall, rel=2e-3)
    assert abs(res.residuals["periapsis_radius_m"]) < 1e-3
    assert res.pitch_rad == pytest.approx(-0.5 * N1 * BURN_S, abs=math.radians(0.01))
    assert abs(res.yaw_rad) < math.radians(1e-3)
    with pytest.raises(TargetingError):
        res.require_converged()


def test_pitch_rate_tracking_the_velocity_removes_the_steering_loss():
    """Option (iv): a pitch rate of -n turns the thrust with the velocity (pitch > 0 is "up")."""
    problem = hohmann_problem()

    def a_short(pitch: float, rate: float) -> float:
        el = integrate_burn(problem, np.array([0.0, pitch, 0.0, rate])).elements
        assert el is not None
        return A_TRANSFER - el.semi_major_axis_m

    centred = a_short(-0.5 * N1 * BURN_S, 0.0)
    aligned_at_ignition = a_short(0.0, 0.0)
    tracking = a_short(0.0, -N1)
    half_rate = a_short(-0.25 * N1 * BURN_S, -0.5 * N1)
    print(
        f"\na short: centred {centred:.4f}, aligned {aligned_at_ignition:.4f}, "
        f"tracking {tracking:.4f}, half rate {half_rate:.4f} m"
    )
    # measured: 2.0864, 8.3226, 0.1201, 0.5869 m
    expected = centred_steering_loss() * semi_major_axis_per_dv()
    assert centred == pytest.approx(expected, rel=2e-3)
    assert aligned_at_ignition == pytest.approx(4.0 * expected, rel=5e-3)  # dv (nT)^2 / 6
    # Half the rate leaves a quarter of the sweep: a quarter of the loss (plus the rest).
    assert half_rate == pytest.approx(0.25 * expected, rel=0.25)
    # Tracking at the orbital rate leaves < 10 % (the velocity turns a little slower than n
    # as the burn speeds the vehicle up).
    assert 0.0 < tracking < 0.1 * expected


def test_plane_change_yaw_matches_the_node_formula():
    dv, delta_i = 20.0, math.radians(0.1)
    mdot = mass_flow_for(dv)
    base = TargetingProblem(
        MU,
        leo_state(),
        Burn(mdot * C_E, mdot, duration_s=BURN_S),
        (Constraint("inclination_rad", INCLINATION + delta_i, tolerance=1e-9),),
        ignition_guess_s=-0.5 * BURN_S,  # centred on the ascending node
        pitch_guess_rad=0.0,
        free=("yaw",),
        min_radius_m=R_EARTH,
    )
    # yaw scale 1 rad: the default 0.1 rad W_b scale also converges but needs ~20 iterations
    settings = MinmaxSettings(step_scales=(1.0, 0.1, 1.0, 1e-3))
    asc = solve(base, settings)
    # half a period later: the descending node
    desc = solve(replace(base, ignition_guess_s=-0.5 * BURN_S + math.pi / N1), settings)
    print(
        f"\nplane change: yaw {math.degrees(asc.yaw_rad):.5f} / {math.degrees(desc.yaw_rad):.5f}"
        f" deg, {asc.iterations} / {desc.iterations} it"
    )
    for res in (asc, desc):
        assert res.converged and res.iterations <= 6  # measured 5
        assert abs(res.residuals["inclination_rad"]) <= 1e-9
    # Thrust towards +h at the ascending node raises the inclination; at the descending node it
    # lowers it, so the yaw flips sign there.
    assert asc.yaw_rad > 0.0 > desc.yaw_rad
    assert desc.yaw_rad == pytest.approx(-asc.yaw_rad, rel=1e-6)
    yaw = asc.yaw_rad
    # impulsive at the node: tan(di) = dv sin(yaw) / (v + dv cos(yaw)) (finite-burn terms ~(nT)^2)
    impulsive = math.atan2(dv * math.sin(yaw), V1 + dv * math.cos(yaw))
    assert impulsive == pytest.approx(delta_i, rel=2e-4)
    # small-angle: di ~ dv sin(yaw) / v, off by the (v + dv cos(yaw)) / v = 1.002 ratio
    assert dv * math.sin(yaw) / V1 == pytest.approx(delta_i, rel=5e-3)
    assert math.degrees(yaw) == pytest.approx(42.52, abs=0.01)  # asin(di v / dv) = 42.42 deg


def test_every_accepted_step_respects_the_step_bound():
    """MINMAX bound ``dy^T W_b dy <= S0``, checked on the history of a long plane change."""
    dv = 20.0
    mdot = mass_flow_for(dv)
    problem = TargetingProblem(
        MU,
        leo_state(),
        Burn(mdot * C_E, mdot, duration_s=BURN_S),
        (Constraint("inclination_rad", INCLINATION + math.radians(0.1)),),
        ignition_guess_s=-0.5 * BURN_S,
        pitch_guess_rad=0.0,
        free=("yaw",),
    )
    settings = MinmaxSettings()
    res = solve(problem, settings)
    assert res.converged
    h = np.array(res.history)
    assert len(h) == res.iterations + 1
    steps = np.diff(h[:, :4], axis=0) / np.array(settings.step_scales)
    assert np.all(np.sum(steps**2, axis=1) <= settings.bound * (1 + 1e-12))
    assert np.all(np.diff(h[:, 4]) < 0.0)  # J decreases at every accepted step
    # Surprising but documented here: the x10 lambda ladder makes the bounded steps only ~15 %
    # of S0 (0.83 deg of yaw each, the S0 = 1 bound allows 5.7 deg), so a 42 deg change takes
    # ~20 iterations (measured 20, 23 integrations; 2-4 with a 1 rad yaw scale).
    assert res.iterations >= 10


# --------------------------------------------------------------------------------------------
# Non-convergence is reported
# --------------------------------------------------------------------------------------------


def test_impossible_apoapsis_is_reported_not_hidden():
    a_far = 0.5 * (R1 + R_EARTH + 40_000e3)  # 40 000 km apoapsis with a 190 m/s burn
    problem = hohmann_problem(a_target=a_far, free=("pitch", "yaw"))
    res = solve(problem)
    assert not res.converged
    assert res.reason  # e.g. "no step decreases the performance index"
    assert res.reason != "constraints met"
    # The best point is the most energetic burn: the Hohmann orbit less the steering loss.
    best_a = A_TRANSFER - centred_steering_loss() * semi_major_axis_per_dv()
    assert res.residuals["semi_major_axis_m"] == pytest.approx(a_far - best_a, abs=0.05)
    assert res.pitch_rad == pytest.approx(-0.5 * N1 * BURN_S, abs=math.radians(0.01))

    with pytest.raises(TargetingError) as err:
        res.require_converged()
    msg = str(err.value)
    assert "semi_major_axis_m" in msg and "periapsis_radius_m" in msg
    assert res.reason in msg
    assert err.value.result is res

    with pytest.raises(TargetingError) as err2:
        solve(problem, require_converged=True)
    assert "semi_major_axis_m" in str(err2.value)
    assert not err2.value.result.converged
    assert err2.value.result.residuals["semi_major_axis_m"] == res.residuals["semi_major_axis_m"]


def test_require_converged_returns_self_when_converged():
    res = solve(hohmann_problem())
    assert res.require_converged() is res
    assert solve(hohmann_problem(), require_converged=True).converged


def test_infeasible_initial_guess_is_reported():
    problem = hohmann_problem(min_radius_m=R1 + 100e3)  # the burn ends "below the surface"
    res = solve(problem)
    assert not res.converged
    assert res.reason.startswith("initial guess infeasible")
    assert res.function_evaluations == 1
    assert all(math.isnan(v) for v in res.residuals.values())
    with pytest.raises(TargetingError, match="periapsis_radius_m = nan"):
        res.require_converged()


# --------------------------------------------------------------------------------------------
# Integrators, pitch rate
# --------------------------------------------------------------------------------------------


def test_rk4_and_dop853_agree_on_the_lunar_insertion():
    rk4 = loi.loi_problem(20.0)
    dop = loi.loi_problem(20.0, integrator="dop853")
    assert dop == with_integrator(rk4, "dop853")
    res_rk4 = solve(rk4)
    y = controls(res_rk4)
    ref = np.array(integrate_burn(dop, y).final_state)
    errors = []
    for h in (1.0, 0.5):
        s = np.array(integrate_burn(replace(rk4, rk4_step_s=h), y).final_state)
        errors.append((np.linalg.norm(s[:3] - ref[:3]), np.linalg.norm(s[3:6] - ref[3:6])))
        assert s[6] == pytest.approx(ref[6], abs=1e-9)  # linear mass: exact in both
    print(f"\nRK4 vs DOP853, 20 s LOI: h=1 s {errors[0]}, h=0.5 s {errors[1]} (m, m/s)")
    # measured: 1.36e-5 m / 2.1e-7 m/s at the 1 s step used, 8.2e-7 m at 0.5 s
    (dr, dv), (dr_half, _) = errors
    assert dr < 1e-3 and dv < 1e-5  # far inside centimetres and mm/s
    assert 10.0 < dr / dr_half < 25.0  # fourth order: 2^4 = 16
    res_dop = solve(dop)
    assert res_dop.converged and res_rk4.converged
    assert math.degrees(abs(res_dop.pitch_rad - res_rk4.pitch_rad)) < 1e-4  # measured 1.7e-9
    assert abs(res_dop.ignition_time_s - res_rk4.ignition_time_s) < 1e-4
    assert res_dop.achieved["min_eccentricity"] == pytest.approx(
        res_rk4.achieved["min_eccentricity"], abs=1e-8
    )


def _free_space_problem(rk4_step_s: float) -> tuple[TargetingProblem, CartesianState]:
    # mu = 1 m^3/s^2 at 1e6 km: gravity 1e-18 m/s^2, i.e. free space, but orbit elements exist.
    state = CartesianState(1e9, 0.0, 0.0, 0.0, 1000.0, 0.0, 1000.0)
    problem = TargetingProblem(
        1.0,
        state,
        Burn(2.0 * C_E, 2.0, duration_s=20.0),
        (Constraint("eccentricity", 0.0),),
        ignition_guess_s=0.0,
        pitch_guess_rad=0.0,
        rk4_step_s=rk4_step_s,
    )
    return problem, state


def test_pitch_rate_turns_the_thrust_about_the_ignition_orbit_normal():
    m0, mdot, duration = 1000.0, 2.0, 20.0
    pitch0, yaw, rate = 0.3, 0.2, 0.02
    for h in (1.0, 0.5):
        problem, s = _free_space_problem(h)
        r0, v0 = np.array(s[:3]), np.array(s[3:6])
        integrated = integrate_burn(problem, np.array([0.0, pitch0, yaw, rate]))
        dv_vec = np.array(integrated.final_state[3:6]) - v0
        v_hat, up, h_hat = attitude_frame(r0, v0)

        def accel(t: float) -> float:
            return mdot * C_E / (m0 - mdot * t)

        along = quad(lambda t: accel(t) * math.cos(pitch0 + rate * t), 0, duration, epsabs=1e-13)
        upward = quad(lambda t: accel(t) * math.sin(pitch0 + rate * t), 0, duration, epsabs=1e-13)
        ideal = C_E * math.log(m0 / (m0 - mdot * duration))
        exact = math.cos(yaw) * (along[0] * v_hat + upward[0] * up) + math.sin(yaw) * ideal * h_hat
        # The direction is held at its mid-step value over each step (zero-order hold): each
        # step's delta-v is c_e ln(m_k / m_k+1) along the mid-step direction.
        zoh = np.zeros(3)
        for k in range(round(duration / h)):
            dvk = C_E * math.log((m0 - mdot * k * h) / (m0 - mdot * (k + 1) * h))
            zoh += dvk * thrust_direction(r0, v0, pitch0 + rate * (k + 0.5) * h, yaw)
        assert np.linalg.norm(dv_vec - zoh) < 1e-11 * ideal  # measured 1.5e-13 relative
        # The hold shortens each step's chord by sinc(qh/2) ~ 1 - (qh)^2 / 24.
        rel = np.linalg.norm(dv_vec - exact) / np.linalg.norm(exact)
        assert rel == pytest.approx((rate * h) ** 2 / 24.0, rel=0.02)
        # A rotation about the ignition normal leaves the normal component alone.
        assert dv_vec @ h_hat == pytest.approx(math.sin(yaw) * ideal, rel=1e-12)
        # The ignition direction is reported.
        np.testing.assert_allclose(
            integrated.direction, thrust_direction(r0, v0, pitch0, yaw), 0, 1e-15
        )


def test_zero_pitch_rate_reproduces_the_fixed_attitude_burn_exactly():
    # The smallest subnormal rate takes the stepped (pitch-rate) code path with a direction
    # identical to the fixed one: the states must agree bit for bit.
    for problem in (_free_space_problem(1.0)[0], loi.loi_problem(20.0), hohmann_problem()):
        y = problem.guess
        fixed = integrate_burn(problem, y)
        stepped = integrate_burn(problem, y + np.array([0.0, 0.0, 0.0, 5e-324]))
        assert stepped.final_state == fixed.final_state
        assert stepped.burn_duration_s == fixed.burn_duration_s


# --------------------------------------------------------------------------------------------
# Objectives, ignition bounds, weights, determinism
# --------------------------------------------------------------------------------------------

SIVB_SETTINGS = MinmaxSettings(step_scales=(20.0, 0.1, 0.1, 1e-3))


def sivb_problem(objective: bool, tolerance: float | None = None) -> TargetingProblem:
    sc = SCENARIOS["sivb-parking185"]
    engine = sc.vehicle.engine
    rp = sc.target.periapsis_radius_m(sc.body)
    ra = sc.target.apoapsis_radius_m(sc.body)
    constraints: tuple[Constraint, ...] = (
        Constraint("periapsis_radius_m", rp, tolerance),
        Constraint("semi_major_axis_m", 0.5 * (rp + ra), tolerance),
    )
    if objective:
        constraints += (Constraint("min_burn_duration"),)
    return TargetingProblem(
        sc.body.mu_m3_s2,
        sc.initial_cartesian_state(),
        Burn(
            engine.thrust_n,
            engine.mass_flow_kg_s,
            cutoff=sc.cutoff_rule,
            max_duration_s=sc.vehicle.burn_time_s,
        ),
        constraints,
        ignition_guess_s=0.0,
        pitch_guess_rad=0.4,
        pitch_rate_guess_rad_s=-1.5e-3,
        free=("ignition_time", "pitch", "pitch_rate"),
        ignition_bounds_s=(0.0, 600.0),
        min_radius_m=sc.body.radius_m,
    )


@pytest.fixture(scope="module")
def sivb_solutions() -> tuple[TargetingResult, TargetingResult]:
    return solve(sivb_problem(False), SIVB_SETTINGS), solve(sivb_problem(True), SIVB_SETTINGS)


def test_min_burn_duration_objective_on_the_sivb_ascent(sivb_solutions):
    plain, objective = sivb_solutions
    sc = SCENARIOS["sivb-parking185"]
    print(
        f"\nS-IVB: plain {plain.integrated.burn_duration_s:.8f} s ({plain.iterations} it), "
        f"objective {objective.integrated.burn_duration_s:.8f} s ({objective.iterations} it), t0 "
        f"{plain.ignition_time_s:.4f} / {objective.ignition_time_s:.4f} s"
    )
    # measured: 127.89001681 s / 127.88999912 s, 10 / 10 iterations, t0 39.461 s (667549c:
    # 127.97886407 / 127.97886217 s, 7 / 7 iterations, t0 41.075 s)
    for res in (plain, objective):
        assert res.converged, res.reason
        assert 0.0 <= res.ignition_time_s <= 600.0
        assert abs(res.residuals["periapsis_radius_m"]) <= 10.0
        assert abs(res.residuals["semi_major_axis_m"]) <= 10.0
        assert 0.0 < res.integrated.burn_duration_s < sc.vehicle.burn_time_s
        el = res.integrated.elements
        assert el is not None
        assert el.apoapsis_radius_m == pytest.approx(sc.target.apoapsis_radius_m(sc.body), abs=30)
        # burnout on the 185 km circle, horizontal
        r = np.array(res.integrated.final_state[:3])
        assert np.linalg.norm(r) == pytest.approx(sc.target.periapsis_radius_m(sc.body), abs=30)
    assert objective.reason == "constraints met; objective stationary"
    assert objective.residuals["min_burn_duration"] == -objective.integrated.burn_duration_s
    # Not longer than without the objective. The margin 1e-6 s is 1000x the 1e-9 s to which the
    # cutoff instant is located; the objective's gain here is only 1.8e-5 s (667549c: 1.9e-6 s),
    # although 0.75 s is there to take (see the xfail below).
    assert objective.integrated.burn_duration_s <= plain.integrated.burn_duration_s + 1e-6


@pytest.mark.xfail(
    strict=True,
    reason="BUG solver.py solve(): with min_burn_duration the iteration stops 'objective "
    "stationary' at t0 = 39.5 s and 127.890 s of burn (667549c: 41.1 s, 127.979 s), while t0 = "
    "0 (inside the bounds) meets the constraints to 2 mm with 127.143 s and a lower J (1.6165 "
    "vs 1.6356): Gauss-Newton steps along the curved constraint valley are rejected",
)
def test_min_burn_duration_reaches_the_shorter_burn_at_the_ignition_bound(sivb_solutions):
    _, objective = sivb_solutions
    # The same constraints with ignition fixed at the lower bound, met to 1 cm.
    at_bound = solve(
        replace(sivb_problem(False, tolerance=0.01), free=("pitch", "pitch_rate")), SIVB_SETTINGS
    )
    assert at_bound.converged
    assert at_bound.integrated.burn_duration_s == pytest.approx(127.143, abs=0.01)  # measured
    y = controls(at_bound)
    rho = residuals(sivb_problem(True), y)
    assert rho is not None
    j_at_bound = float(rho @ (residual_weights(sivb_problem(True)) * rho))
    assert j_at_bound < objective.performance_index  # a better feasible point exists
    assert objective.integrated.burn_duration_s <= at_bound.integrated.burn_duration_s + 0.05


def _bounded_loi() -> tuple[TargetingProblem, float]:
    problem = loi.loi_problem(20.0)
    g = problem.ignition_guess_s
    return replace(problem, ignition_bounds_s=(g - 0.1, g + 0.1)), g


def test_ignition_bounds_are_respected():
    problem = loi.loi_problem(20.0)
    free_t0 = solve(problem).ignition_time_s - problem.ignition_guess_s
    # measured -0.446 s (667549c: -0.443 s); the report's t0 moved by at most 0.4 s
    assert free_t0 == pytest.approx(-0.444, abs=0.01)
    bounded_problem, g = _bounded_loi()
    bounded = solve(bounded_problem)
    assert g - 0.1 <= bounded.ignition_time_s <= g + 0.1
    # The solution wants to go earlier: it ends on the lower bound, and never left the interval.
    assert bounded.ignition_time_s == pytest.approx(g - 0.1, abs=1e-9)
    assert all(g - 0.1 - 1e-9 <= row[0] <= g + 0.1 + 1e-9 for row in bounded.history)
    assert abs(bounded.residuals["inclination_rad"]) <= math.radians(1e-3)
    assert abs(bounded.residuals["periapsis_radius_m"]) <= 10.0
    # 0.35 s later than it wants costs a little eccentricity (measured 0.000618 vs 0.000607)
    assert (
        0.0
        < bounded.achieved["min_eccentricity"]
        - loi.table_row(20.0, with_exact_budget=False)["eccentricity"]
        < 5e-5
    )
    # a guess outside the bounds is refused
    with pytest.raises(ValueError, match="outside ignition_bounds_s"):
        replace(problem, ignition_bounds_s=(g + 1.0, g + 2.0))


def test_solution_on_an_ignition_bound_converges():
    bounded_problem, g = _bounded_loi()
    bounded = solve(bounded_problem)
    # The same problem with t0 held at the bound converges (measured: 7 iterations, 20 fev).
    held = solve(replace(bounded_problem, ignition_guess_s=g - 0.1, free=("pitch", "yaw")))
    assert held.converged
    assert bounded.converged, bounded.reason
    assert bounded.function_evaluations <= 80  # 667549c: 9 iterations, 72 integrations


def test_transverse_weight_speeds_up_table_i(monkeypatch):
    problem = loi.loi_problem(20.0)
    tol_i, tol_r = math.radians(1e-3), 10.0
    np.testing.assert_allclose(
        residual_weights(problem), [1 / tol_i**2, 1 / tol_r**2, 1e6, 1e6], rtol=1e-12
    )
    np.testing.assert_allclose(
        residual_weights(problem, TRANSVERSE_WEIGHT),
        [1 / tol_i**2, 1 / tol_r**2, 1e6, TRANSVERSE_WEIGHT * 1e6],
        rtol=1e-12,
    )
    durations = (5.0, 20.0, 60.0)
    weighted = [solve(loi.loi_problem(d)).iterations for d in durations]
    monkeypatch.setattr(solver, "TRANSVERSE_WEIGHT", 1.0)
    plain = [solve(loi.loi_problem(d)).iterations for d in durations]
    print(f"\niterations with TRANSVERSE_WEIGHT 100: {weighted}, with 1: {plain}")
    # measured at HEAD 667549c: [3, 4, 5] and [4, 4, 8]; with the Broyden/stationarity rework
    # in progress in the working tree: [5, 5, 8] and [12, 21, 40] (the comment's "7-40").
    assert max(weighted) <= 8  # the report's worst row took 8
    assert sum(weighted) <= sum(plain)


def _result_fields_equal(a: TargetingResult, b: TargetingResult) -> bool:
    for f in fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "direction":
            if not np.array_equal(x, y):
                return False
        elif f.name == "integrated":
            for g in fields(x):
                if not np.array_equal(getattr(x, g.name), getattr(y, g.name)):
                    return False
        elif x != y:
            return False
    return True


def test_solving_twice_gives_identical_results():
    for problem, settings in ((loi.loi_problem(20.0), None), (hohmann_problem(), None)):
        a, b = solve(problem, settings), solve(problem, settings)
        assert _result_fields_equal(a, b)
        assert a.history == b.history and a.achieved == b.achieved


def test_results_compare_with_equals():
    # Fixed in the working tree after 41b0ca8 (direction: field(compare=False)); == raised
    # "truth value of an array is ambiguous" before.
    problem = hohmann_problem()
    a, b = solve(problem), solve(problem)
    assert a == b
    assert a.integrated == b.integrated
    assert solve(replace(problem, pitch_guess_rad=0.2)) != a


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("step_scales", (1.0,), "needs 4 values"),
        ("step_scales", (10.0, 0.0, 0.1, 1e-3), r"step_scales\[1\]"),
        ("jacobian_typical", "abcd", "must be 4 numbers"),
        ("bound", float("nan"), "bound must be finite"),
        ("lambda_down", 1.5, "lambda_down"),
        ("max_iterations", 0, "positive integer"),
        ("max_function_evaluations", 2.5, "positive integer"),
        ("jacobian_update", "bogus", "jacobian_update"),
    ],
)
def test_minmax_settings_refuse_what_the_iteration_cannot_use(field, value, message):
    from ascent_gym.envs.targeting.problem import MinmaxSettings

    with pytest.raises(ValueError, match=message):
        MinmaxSettings(**{field: value})
    assert MinmaxSettings(step_scales=[10.0, 0.1, 0.1, 1e-3]).step_scales == (10.0, 0.1, 0.1, 1e-3)
