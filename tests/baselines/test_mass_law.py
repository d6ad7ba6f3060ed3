import functools
import math

import gymnasium as gym
import numpy as np
import pytest
from flights import fly  # tests/, on sys.path (beside conftest.py)
from scipy.integrate import solve_ivp

import ascent_gym.envs  # noqa: F401
from ascent_gym.baselines import mass_law as ml
from ascent_gym.envs.task.scenarios import SCENARIOS
from ascent_gym.envs.task.task import AscentTask
from ascent_gym.experiments.evaluation.flights import trace_episode
from ascent_gym.experiments.evaluation.protocol import evaluate
from ascent_gym.experiments.evaluation.suite import Suite

ASCENT = ("falcon9-leo200", "falcon9-200x400", "centaur-leo185", "sivb-parking185")

MU, R = 3.986004418e14, 6.371e6


@pytest.mark.parametrize("points", [3, 5, 8])
def test_gauss_legendre_single_and_double_integrals_are_exact_for_polynomials(points):
    nodes, weights = ml.gauss_legendre(points)
    degree = 2 * points - 1
    b = 7.3
    single = ml._single(lambda t: t**degree, b, nodes, weights)
    assert single == pytest.approx(b ** (degree + 1) / (degree + 1), rel=1e-12)
    # the nested (document's) rule for the double integral is exact one degree lower
    double = ml._double(lambda t: t ** (degree - 1), b, nodes, weights)
    assert double == pytest.approx(b ** (degree + 1) / (degree * (degree + 1)), rel=1e-12)


def test_double_integral_uses_the_documents_weights():
    nodes, weights = ml.gauss_legendre(3)
    f = math.exp
    b = 2.0
    s = [0.5 * b * (x + 1.0) for x in nodes]
    document = (
        0.5
        * b
        * (
            2.0 * ml._segment(f, 0.0, s[0], nodes, weights)
            + 13.0 / 9.0 * ml._segment(f, s[0], s[1], nodes, weights)
            + 5.0 / 9.0 * ml._segment(f, s[1], s[2], nodes, weights)
        )
    )
    assert ml._double(f, b, nodes, weights) == pytest.approx(document, rel=1e-15)


@pytest.mark.parametrize(
    ("reading", "h_tol", "vv_tol", "vh_tol"),
    [("final-pitch", 1e-4, 5e-4, 1e-6), ("third-pass", 0.1, 2e-3, 3e-3)],
)
def test_update_solves_the_documents_own_model(reading, h_tol, vv_tol, vh_tol):
    """[1]-[6] make the document's simplified model (A1-A3) reach h_pe and v_v = 0 at t_b.

    The model: dh/dt = v_v, dv_v/dt = a (sin thbar + cos thbar dtheta) + v_h(t)^2/(R+h_pe)
    - mu/(R+h_pe)^2 with v_h(t) from [1]'s formula and dtheta = theta0 + theta1 m(t). This
    checks the algebra of [4]-[6] (it is right) independently of the exact dynamics.

    With [1] recomputed at the final thbar ("final-pitch") the model is met exactly: measured
    2e-8 m in h and 0 in v_h; what is left in v_v (0.12 mm/s) is [2]'s three fixed passes.
    With the third pass's t_b (from the second thbar): 4 cm, 0.3 mm/s and 1.1 mm/s. A slip in
    the algebra (e.g. a sign error in one term of [6]) moves h(t_b) by kilometres.
    """
    m0, mdot, ce = 60_000.0, 287.0, 3413.0
    vh0, vv0, h0, hpe, hap = 5_000.0, 120.0, 190e3, 200e3, 200e3
    t_b, thbar, th0, th1 = ml.mass_law_update(
        m0, mdot, ce, vh0, vv0, h0, hpe, hap, R, MU, 16, burn_time=reading
    )
    rp = R + hpe

    def rhs(t, y):
        m = m0 - mdot * t
        a = mdot * ce / m
        vh = vh0 + ce * math.cos(thbar) * math.log(m0 / m)
        dtheta = th0 + th1 * m
        return [y[1], a * (math.sin(thbar) + math.cos(thbar) * dtheta) + vh * vh / rp - MU / rp**2]

    sol = solve_ivp(rhs, (0.0, t_b), [h0, vv0], method="DOP853", rtol=1e-12, atol=1e-9)
    assert sol.y[0, -1] == pytest.approx(hpe, abs=h_tol)
    assert sol.y[1, -1] == pytest.approx(0.0, abs=vv_tol)
    # [1]: at t_b the model's v_h reaches the vis-viva target
    vh_end = vh0 + ce * math.cos(thbar) * math.log(m0 / (m0 - mdot * t_b))
    assert vh_end == pytest.approx(math.sqrt(MU * (2 / rp - 2 / (2 * R + hpe + hap))), abs=vh_tol)


@pytest.mark.parametrize(
    ("vh", "vv"), [(8_000.0, 0.0), (7_784.0, 5.0), (1.0, -3_000.0), (7_700.0, 2_000.0)]
)
def test_degenerate_inputs_give_finite_results(vh, vv):
    out = ml.mass_law_update(20_000.0, 287.0, 3413.0, vh, vv, 150e3, 200e3, 200e3, R, MU)
    assert all(math.isfinite(x) for x in out)
    if vh >= 7_784.3:
        assert out[0] == 0.0


def _fly(name, dt=1.0, **kwargs):
    """The nominal episode's last ``info``, flown by the protocol's episode loop."""

    def factory(task, batched):
        return ml.MassLawGuidance(task, batched=batched, **kwargs)

    suite = Suite(name, episodes=1, dispersions=False, control_interval_s=dt)
    return trace_episode(factory, suite, 0)[-1]


@pytest.mark.parametrize("name", ["falcon9-leo200", "falcon9-200x400", "sivb-parking185"])
def test_nominal_insertion_within_0_1_km(name):
    info = _fly(name)
    assert info["termination"] == "cutoff"
    assert abs(info["periapsis_error_m"]) < 100.0
    assert abs(info["apoapsis_error_m"]) < 100.0


@functools.lru_cache(maxsize=8)
def _optimal_propellant(name):
    optimal = evaluate(
        "optimal-open-loop", Suite(name, episodes=1, dispersions=False), batched=False
    )
    return optimal.episodes[0]["propellant_used_kg"]


def _excess(name, info):
    """Propellant used over the optimal playback's, as a fraction."""
    return info["propellant_used_kg"] / _optimal_propellant(name) - 1.0


@pytest.mark.slow
def test_document_law_misses_the_lofted_centaur_for_two_measured_reasons():
    """On centaur-leo185 the document's law misses the 0.1 km and 0.05 % nominal targets.

    That ascent climbs 100 km above h_pe before it descends to insertion (T/W 0.35 from a
    4.6 km/s, 12 deg staging state). Measured (default burn-time reading "final-pitch"):
    periapsis -0.17 km, apoapsis +0.18 km, 0.22 % more propellant than the optimum ("third-pass":
    -0.23 / +0.28 km, 0.27 %). Two of the document's approximations, one cause each:

    * the propellant excess is A1 (R + h ~ R + h_pe): no switch time, quadrature or control
      interval moves it, and the current radius takes it to ~0.03 %;
    * the height errors are the 10 s terminal hold, open loop from a steep pitch and a
      descending v_r; 5 s of hold leave less than 0.1 km.

    This test deliberately pins a known shortfall of the document's law, so its lower bounds
    (height errors above 0.1 km, excess above 0.15 % with the document's settings and with the
    knobs that do not address A1, the current radius's height error above 0.1 km) prove the
    shortfall and its two causes exist: if one fails, our implementation no longer flies the
    document's law as measured, which is a finding to explain, not a bound to relax. Its upper
    bounds only cap how large the shortfall may grow. The two departures that remove a cause
    are checked one-sided: better passes.
    """
    law = _fly("centaur-leo185")
    # the shortfall (lower bounds, kept on purpose) and a cap on it
    assert 0.1 < abs(law["periapsis_error_m"]) / 1e3 < 0.4
    assert 0.1 < abs(law["apoapsis_error_m"]) / 1e3 < 0.4
    assert 0.0015 < _excess("centaur-leo185", law) < 0.004
    # A1 is the excess: no switch time, quadrature or control interval removes it
    for knobs in ({"terminal_switch_s": 2.0}, {"quadrature_points": 8}):
        assert 0.0015 < _excess("centaur-leo185", _fly("centaur-leo185", **knobs)) < 0.004
    assert 0.0015 < _excess("centaur-leo185", _fly("centaur-leo185", 0.5)) < 0.004
    current = _fly("centaur-leo185", gravity_radius="current")
    assert _excess("centaur-leo185", current) < 5e-4  # the current radius removes it
    # the hold is the height error: the current radius leaves it (shortfall, kept on purpose)
    assert abs(current["periapsis_error_m"]) > 100.0
    short = _fly("centaur-leo185", terminal_switch_s=5.0)
    assert abs(short["periapsis_error_m"]) < 100.0 and abs(short["apoapsis_error_m"]) < 100.0


@pytest.mark.slow
@pytest.mark.parametrize("name", ASCENT)
def test_tuned_law_meets_the_nominal_targets_on_every_ascent_preset(name):
    """``mass-law-tuned`` (current radius, 5 s switch): measured at most 31 m and +0.026 %.

    Upper bounds, better passes; the -1e-5 floor is not a band on the law but a check on the
    yardstick: no guidance may beat the optimal playback by more than its own accuracy.
    """
    info = _fly(name, **ml.TUNED_SETTINGS)
    assert info["termination"] == "cutoff"
    assert abs(info["periapsis_error_m"]) < 100.0 and abs(info["apoapsis_error_m"]) < 100.0
    assert -1e-5 < _excess(name, info) < 5e-4


def _p95(spec, name):
    records = evaluate(spec, Suite(name, episodes=200)).episodes
    return max(
        np.percentile([abs(r[key]) for r in records], 95)
        for key in ("periapsis_error_km", "apoapsis_error_km")
    )


@pytest.mark.slow
@pytest.mark.parametrize("name", ASCENT)
def test_dispersed_95th_percentile_of_each_height_error_under_0_5_km(name):
    """200 dispersed episodes, guidance knowing the true mass but only the nominal engine.

    Measured p95 of the larger height error (document's law / tuned): falcon9-leo200 0.37 /
    0.18 km, falcon9-200x400 0.03 / 0.005 km, centaur-leo185 0.41 / 0.09 km (0.69 km with the
    "third-pass" burn time), sivb-parking185 0.07 / 0.03 km. One-sided for each law: better
    passes (the tuned law need not stay behind or ahead of the document's).
    """
    assert _p95("mass-law", name) < 0.5
    assert _p95("mass-law-tuned", name) < 0.5


@pytest.mark.parametrize("gravity_radius", ml.GRAVITY_RADII)
def test_array_update_equals_the_float_update_row_by_row(gravity_radius):
    """The vector env's numpy path and the single env's float path: the same law per row."""
    rng = np.random.default_rng(5)
    n = 64
    m, vh = rng.uniform(40e3, 120e3, n), rng.uniform(2e3, 7.7e3, n)
    vv, h = rng.uniform(-300.0, 900.0, n), rng.uniform(80e3, 290e3, n)
    fixed = (200e3, 200e3, R, MU, 3)
    arrays = ml.mass_law_update(m, 287.0, 3413.0, vh, vv, h, *fixed, ml._ARRAY, gravity_radius)
    for i in range(n):
        row = ml.mass_law_update(
            m[i], 287.0, 3413.0, vh[i], vv[i], h[i], *fixed, ml._FLOAT, gravity_radius
        )
        for a, b in zip(arrays, row, strict=True):
            assert a[i] == pytest.approx(b, rel=1e-12, abs=1e-12)


def test_gravity_radius_is_validated():
    env = gym.make("AscentEnv-v0")
    with pytest.raises(ValueError, match="gravity_radius"):
        ml.MassLawGuidance(env.unwrapped, gravity_radius="mean")
    with pytest.raises(ValueError, match="gravity_radius"):
        ml.mass_law_update(6e4, 287.0, 3413.0, 5e3, 0.0, 2e5, 2e5, 2e5, R, MU, 3, ml._FLOAT, "x")


def test_batched_guidance_equals_single():
    """A batch of one gives the single policy's action at every step of a dispersed episode."""
    task = AscentTask.from_options()
    single = ml.MassLawGuidance(task)
    batched = ml.MassLawGuidance(task, batched=True)
    batched.reset()

    def both(obs):
        a = single(obs)
        b = batched(obs[None, :])
        assert b.shape == (1, 1) and a.shape == (1,)
        assert a[0] == b[0, 0]
        return a

    _, _, flight = fly(task, both, seed=3)
    assert flight.termination == "cutoff" and flight.steps > 300


def test_guidance_uses_nominal_engine_data_only():
    sc = SCENARIOS["falcon9-leo200"]
    env = gym.make("AscentEnv-v0")
    policy = ml.MassLawGuidance(env.unwrapped)
    assert policy.mass_flow == sc.vehicle.engine.mass_flow_kg_s
    assert policy.exhaust_velocity == sc.vehicle.engine.exhaust_velocity_m_s


def test_what_the_3_point_rule_costs():
    """Measured: the document's 3-point rule and an 8-point rule give the same insertion to 0.1 m
    on the default scenario (the integrands are smooth over each inner-loop horizon)."""
    three = _fly("falcon9-leo200")
    eight = _fly("falcon9-leo200", quadrature_points=8)
    assert abs(three["periapsis_error_m"] - eight["periapsis_error_m"]) < 1.0
    assert abs(three["apoapsis_error_m"] - eight["apoapsis_error_m"]) < 1.0
    # a single update on a long horizon does see the rule: t_b and the angles differ slightly
    args = (120_000.0, 287.0, 3413.0, 2_100.0, 900.0, 80e3, 200e3, 200e3, R, MU)
    a, b = ml.mass_law_update(*args, 3), ml.mass_law_update(*args, 8)
    assert a[0] == pytest.approx(b[0], rel=1e-3) and a != b
