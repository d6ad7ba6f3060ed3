"""The UPFG equations (``ascent_gym.baselines.upfg_solver``) against physics they must obey.

References independent of the solver: quadrature of the rocket equation, the exact Kepler coast
and the Cartesian RK4 dynamics core, the analytic linear-tangent optimum of a flat-Earth ascent,
orbital elements of the state the guidance flies into. Tolerances are the measured differences
with a margin; each test says what it measured.
"""

import math
import sys

import numpy as np
import pytest
from scipy.integrate import dblquad, quad
from scipy.optimize import least_squares
from test_upfg import trace_obs  # tests/baselines, on sys.path

from ascent_gym.baselines.arithmetic import ARRAY, FLOAT
from ascent_gym.baselines.upfg import TERMINAL_S
from ascent_gym.baselines.upfg_solver import (
    RELAXATION,
    TGO_TOLERANCE_S,
    UpfgTarget,
    cold_start,
    conic_coast,
    plane_normal,
    thrust_direction,
    thrust_integrals,
    upfg_pass,
    upfg_update,
)
from ascent_gym.envs.physics.bodies import EARTH
from ascent_gym.envs.physics.dynamics import Cutoff, propagate_cartesian
from ascent_gym.envs.physics.orbits import (
    ClassicalElements,
    elements_to_state,
    kepler_propagate,
    period,
    state_to_elements,
)
from ascent_gym.envs.task.scenarios import SCENARIOS
from ascent_gym.envs.task.task import AscentTask

MU = EARTH.mu_m3_s2
EPS = sys.float_info.epsilon
_QUAD = {"epsabs": 0.0, "epsrel": 1e-13, "limit": 200}


# ---------------------------------------------------------------------------------------------
# 1. Thrust integrals
# ---------------------------------------------------------------------------------------------


def _quadrature_integrals(t_go, tau, ve):
    """L, J, S, Q, P, H of ``a(s) = v_e / (tau - s)`` over ``[0, t_go]`` by quadrature."""
    a = lambda s: ve / (tau - s)  # noqa: E731
    inner = {"epsabs": 0.0, "epsrel": 1e-13}
    return {
        "big_l": quad(a, 0.0, t_go, **_QUAD)[0],
        "big_j": quad(lambda s: a(s) * s, 0.0, t_go, **_QUAD)[0],
        "big_s": dblquad(lambda u, s: a(u), 0.0, t_go, 0.0, lambda s: s, **inner)[0],
        "big_q": dblquad(lambda u, s: a(u) * u, 0.0, t_go, 0.0, lambda s: s, **inner)[0],
        "big_p": dblquad(lambda u, s: a(u) * u * u, 0.0, t_go, 0.0, lambda s: s, **inner)[0],
        "big_h": quad(lambda s: a(s) * s * s, 0.0, t_go, **_QUAD)[0],
    }


#: ``(L, tau, v_e)``: the Falcon-9-like stage's whole burn (349 s of its tau 430 s), a
#: Centaur-like long low-thrust burn (785 s of 1297 s), a T/W 0.1 kick stage (1791 s of 3000 s),
#: a short 20 s burn (``t_go / tau`` = 0.046) and the last seconds of a burn (3.5 s and 0.26 s).
BURNS = [
    pytest.param(7000.0, 429.6, 3412.7, id="falcon9-like"),
    pytest.param(6000.0, 1296.5, 4422.8, id="centaur-like-long"),
    pytest.param(4000.0, 3000.0, 4400.0, id="low-thrust-kick"),
    pytest.param(162.0, 429.6, 3412.7, id="short-20s"),
    pytest.param(30.0, 400.0, 3400.0, id="last-3.5s"),
    pytest.param(3.0, 300.0, 3400.0, id="last-0.26s"),
]
#: Power of ``tau / t_go`` by which cancellation in each closed form loses precision.
_CANCELLATION_POWER = {"big_l": 0, "big_j": 2, "big_s": 2, "big_h": 3, "big_q": 3, "big_p": 4}


@pytest.mark.parametrize(("big_l", "tau", "ve"), BURNS)
def test_thrust_integrals_match_quadrature_of_the_rocket_equation(big_l, tau, ve):
    """The by-parts closed forms equal the quadrature of ``a(s) = v_e / (tau - s)``.

    Whole burns: within 3.3e-15 relative (1e-12 asserted). The closed forms subtract nearly
    equal terms when ``t_go << tau`` (``J = L tau - v_e t_go``, then ``Q = S tau - ...``, ``P =
    Q tau - ...``), losing ``(tau / t_go)^k`` of precision with ``k`` in
    ``_CANCELLATION_POWER``: ``P`` is off by 9.6e-11 on the 20 s burn, 1.0e-7 with 3.5 s left
    and 3.4e-4 with 0.26 s left (``Q`` by 2.2e-12, 4.4e-10, 1.5e-7; mpmath agrees with the
    quadrature); asserted below ``64 eps (tau / t_go)^k``. The policy stops updating at 6 s,
    where ``tau`` is under 100 s (``P`` within 1e-11). The array path equals the float path.
    """
    closed = thrust_integrals(big_l, tau, ve)
    assert closed.t_go == pytest.approx(tau * (1.0 - math.exp(-big_l / ve)), rel=1e-15)
    ratio = tau / closed.t_go
    reference = _quadrature_integrals(closed.t_go, tau, ve)
    for name, power in _CANCELLATION_POWER.items():
        error = abs(getattr(closed, name) / reference[name] - 1.0)
        assert error < max(1e-12, 64.0 * EPS * ratio**power), name
    batch = thrust_integrals(np.array([big_l, 2.0 * big_l]), np.array([tau, 3.0 * tau]), ve, ARRAY)
    for alone, rows in zip(closed, batch, strict=True):
        assert rows[0] == alone


# ---------------------------------------------------------------------------------------------
# 2. The guidance's conic coast
# ---------------------------------------------------------------------------------------------


def _orbit(eccentricity, true_anomaly_rad):
    """A LEO-periapsis state (6571 km) of this eccentricity, inclined, and its period."""
    elements = ClassicalElements(
        6.571e6 * (1.0 + eccentricity), eccentricity, 0.9, 1.3, 0.2, true_anomaly_rad
    )
    r, v = elements_to_state(elements, MU)
    return tuple(float(x) for x in r), tuple(float(x) for x in v), period(elements, MU)


ORBITS = [
    pytest.param(1e-4, 1.0, id="circular"),
    pytest.param(0.01, 2.0, id="near-circular"),
    pytest.param(0.3, 0.5, id="e0.3-near-periapsis"),
    pytest.param(0.3, 3.0, id="e0.3-near-apoapsis"),
]


@pytest.mark.parametrize(("eccentricity", "anomaly"), ORBITS)
def test_conic_coast_matches_the_exact_kepler_coast(eccentricity, anomaly):
    """From 1 ms (the Stumpff series, ``|z| < 1e-2``, which covers coasts under ~85 s in LEO) to
    one period: position and velocity within 1e-13 relative of ``kepler_propagate`` (measured
    3.3e-15); the array form equals the float form bit for bit."""
    r, v, orbit_period = _orbit(eccentricity, anomaly)
    durations = [1e-3, 1.0, 60.0, 100.0, 600.0, 3000.0, 0.5 * orbit_period, orbit_period]
    rows = (
        tuple(np.full(len(durations), x) for x in r),
        tuple(np.full(len(durations), x) for x in v),
    )
    batch = conic_coast(*rows, np.array(durations), MU, ARRAY)
    for i, dt in enumerate(durations):
        position, velocity, ok = conic_coast(r, v, dt, MU, FLOAT)
        assert ok
        exact_r, exact_v = kepler_propagate(r, v, dt, MU)
        assert np.linalg.norm(np.subtract(position, exact_r)) < 1e-13 * np.linalg.norm(exact_r)
        assert np.linalg.norm(np.subtract(velocity, exact_v)) < 1e-13 * np.linalg.norm(exact_v)
        assert all(
            b[i] == a for a, b in zip((*position, *velocity), (*batch[0], *batch[1]), strict=True)
        )
        assert batch[2][i]


@pytest.mark.parametrize(("eccentricity", "anomaly"), ORBITS)
def test_conic_coast_matches_the_dynamics_core_with_the_engine_off(eccentricity, anomaly):
    """Against ``propagate_cartesian`` with no thrust, RK4 at 1 s steps: within 1e-12 relative
    over a tenth of an orbit and a whole one (measured 3.6e-13, the RK4 error)."""
    r, v, orbit_period = _orbit(eccentricity, anomaly)
    for dt in (0.1 * orbit_period, orbit_period):
        position, velocity, ok = conic_coast(r, v, dt, MU, FLOAT)
        coast = propagate_cartesian(
            (*r, *v, 1000.0),
            dt,
            thrust_n=0.0,
            mass_flow_kg_s=0.0,
            dry_mass_kg=1.0,
            direction=(1.0, 0.0, 0.0),
            local_frame=False,
            mu_m3_s2=MU,
            substeps=math.ceil(dt),
        ).state
        assert ok
        assert np.linalg.norm(np.subtract(position, coast[:3])) < 1e-12 * np.linalg.norm(coast[:3])
        assert np.linalg.norm(np.subtract(velocity, coast[3:6])) < 1e-12 * np.linalg.norm(v)


def test_conic_coast_flags_what_it_cannot_solve():
    """A nonfinite state, a coast its 12 Newton steps do not settle to 1e-8 (e = 0.9999, 300 000
    s), a zero radius, a hyperbolic coast whose ``cosh`` overflows and an infinite duration come
    back ``ok`` false in a batch beside a good row, which is unchanged. As floats the first two
    do too; the zero radius raises ZeroDivisionError there (``upfg_update`` catches it)."""
    leo = ((7e6, 0.0, 0.0), (0.0, 7.5e3, 0.0), 600.0)
    bad = [
        ((math.nan, 0.0, 0.0), (0.0, 7e3, 0.0), 10.0),
        ((7e6, 0.0, 0.0), (0.0, math.sqrt(MU / 7e6 * 1.9999), 0.0), 3e5),
        ((0.0, 0.0, 0.0), (0.0, 7e3, 0.0), 10.0),
        ((7e6, 0.0, 0.0), (0.0, 3e4, 0.0), 1e6),
        ((7e6, 0.0, 0.0), (0.0, 7.5e3, 0.0), math.inf),
    ]
    cases = [leo, *bad]
    rows = [tuple(np.array([c[j][k] for c in cases]) for k in range(3)) for j in range(2)]
    with np.errstate(all="ignore"):
        position, velocity, ok = conic_coast(*rows, np.array([c[2] for c in cases]), MU, ARRAY)
    assert ok.tolist() == [True] + [False] * len(bad)
    alone = conic_coast(*leo[:2], leo[2], MU, FLOAT)
    assert all(
        b[0] == a for a, b in zip((*alone[0], *alone[1]), (*position, *velocity), strict=True)
    )
    for r, v, dt in bad[:2]:
        assert not conic_coast(r, v, dt, MU, FLOAT)[2]
    with pytest.raises(ZeroDivisionError):
        conic_coast(*bad[2][:2], bad[2][2], MU, FLOAT)


def test_degenerate_updates_come_back_not_ok_as_floats_and_as_rows():
    """A dead engine (``a_T = 0``: ``tau`` divides by it) and a NaN position give ``ok`` false
    from ``upfg_update``, as floats and as array rows, never an exception."""
    target = UpfgTarget(7e6, 7.5e3, (0.0, 0.0, 1.0))
    good = ((6.9e6, 0.0, 0.0), (100.0, 7.2e3, 0.0), 10.0)
    cases = [
        ((6.9e6, 0.0, 0.0), (100.0, 7.2e3, 0.0), 0.0),
        ((math.nan, 0.0, 0.0), (100.0, 7.2e3, 0.0), 10.0),
    ]
    rows = [good, *cases]
    for (r, v, accel), expected in zip(rows, (True, False, False), strict=True):
        start = cold_start(r, v, 10.0, 3e3, target, MU)
        assert upfg_update(start, RELAXATION, r, v, 0.0, accel, 3e3, target, MU, 5).ok == expected
    r = tuple(np.array([c[0][k] for c in rows]) for k in range(3))
    v = tuple(np.array([c[1][k] for c in rows]) for k in range(3))
    accel = np.array([c[2] for c in rows])
    with np.errstate(all="ignore"):
        start = cold_start(r, v, np.full(3, 10.0), 3e3, target, MU, ARRAY)
        out = upfg_update(start, RELAXATION, r, v, np.zeros(3), accel, 3e3, target, MU, 5, ARRAY)
    assert out.ok.tolist() == [True, False, False]


# ---------------------------------------------------------------------------------------------
# Closed-loop flight with the dynamics core
# ---------------------------------------------------------------------------------------------


def _gravity(r, mu):
    n = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    return tuple(-mu * x / n**3 for x in r)


def _fly(state, thrust, ve, dry, mu, target, cutoff, terminal_s):
    """Fly UPFG at 1 Hz from the true state through the Cartesian RK4 core.

    Each 1 s step holds the thrust direction of the last linear tangent law at the step's
    mid-point; updates (40 passes at the cold start, 10 later, warm-started as the policy does:
    the previous ``v_go`` less the thrust velocity sensed since) stop once ``t_go`` falls below
    ``terminal_s``, and the last law then flies to the cutoff rule. Returns the state at cutoff,
    the burn time, the unconverged updates and ``(t_mid, direction, position)`` per step.
    """
    mdot = thrust / ve
    st = tuple(float(x) for x in state)
    t = t_update = 0.0
    solution, relaxation, since, steps, unconverged = None, RELAXATION, None, [], 0
    while True:
        r, v = st[:3], st[3:6]
        if solution is None or solution.t_go - (t - t_update) > terminal_s:
            accel = thrust / st[6]
            if solution is None:
                start, passes = cold_start(r, v, accel, ve, target, mu), 40
            else:
                g0, g1 = since[1], _gravity(r, mu)
                dt = t - t_update
                sensed = [v[k] - since[0][k] - 0.5 * (g0[k] + g1[k]) * dt for k in range(3)]
                v_go = tuple(solution.v_go[k] - sensed[k] for k in range(3))
                start, passes = solution._replace(v_go=v_go), 10
            out = upfg_update(start, relaxation, r, v, t, accel, ve, target, mu, passes)
            assert out.ok
            solution, relaxation = out.solution, out.relaxation
            t_update, since = t, (v, _gravity(r, mu))
            unconverged += not out.converged
        direction = thrust_direction(solution, t + 0.5)
        steps.append((t + 0.5, direction, r))
        step = propagate_cartesian(
            st,
            1.0,
            thrust_n=thrust,
            mass_flow_kg_s=mdot,
            dry_mass_kg=dry,
            direction=direction,
            local_frame=False,
            mu_m3_s2=mu,
            cutoff=cutoff,
        )
        st, t = tuple(step.state), t + step.elapsed_s
        if step.event:
            return st, t, unconverged, steps


# ---------------------------------------------------------------------------------------------
# 3. Flat Earth: the linear tangent optimum
# ---------------------------------------------------------------------------------------------

#: A body so large that over these burns gravity is uniform to ~1e-7 (``mu = g R^2``).
FLAT_RADIUS_M = 1e12

#: ``(g, v_e, tau, h0, horizontal v0, vertical v0, target height, target speed)``, with the
#: measured results: max |pitch(UPFG cold start) - pitch(optimum)| over the burn, the cold
#: start's ``t_go - t_f``, the closed loop's burn time less ``t_f``, its max pitch difference.
FLAT = [
    pytest.param(
        (1.62, 3050.0, 1017.0, 0.0, 0.0, 20.0, 18e3, 1700.0),
        {"cold_pitch": 9.9e-3, "cold_t_go": (-0.298, 0.0), "burn": 1.53e-3, "pitch": 8.3e-3},
        id="lunar-ascent-466s",
    ),
    pytest.param(
        (1.62, 3050.0, 300.0, 5e3, 1000.0, 30.0, 8e3, 1700.0),
        {"cold_pitch": 2.1e-2, "cold_t_go": (-0.0072, 0.0), "burn": 4.9e-4, "pitch": 6.2e-3},
        id="lunar-short-63s",
    ),
    pytest.param(
        (9.81, 3400.0, 430.0, 0.0, 1200.0, 600.0, 30e3, 2000.0),
        {"cold_pitch": 3.8e-3, "cold_t_go": (-0.0095, 0.0), "burn": 3.0e-4, "pitch": 1.2e-3},
        id="earth-g-98s",
    ),
]


def _linear_tangent_flight(case, tan0, rate, burn_s):
    """Horizontal and vertical speed and height after ``burn_s`` of ``tan(theta) = tan0 - rate
    t`` under uniform gravity, by quadrature (``a(t) = v_e / (tau - t)``)."""
    g, ve, tau, h0, vh0, vr0, _, _ = case

    def cos_sin(s):
        tan = tan0 - rate * s
        c = 1.0 / math.sqrt(1.0 + tan * tan)
        return c, tan * c

    def a(s):
        return ve / (tau - s)

    vh = vh0 + quad(lambda s: a(s) * cos_sin(s)[0], 0.0, burn_s, **_QUAD)[0]
    vr = vr0 - g * burn_s + quad(lambda s: a(s) * cos_sin(s)[1], 0.0, burn_s, **_QUAD)[0]
    lift = quad(lambda s: a(s) * cos_sin(s)[1] * (burn_s - s), 0.0, burn_s, **_QUAD)[0]
    return vh, vr, h0 + vr0 * burn_s - 0.5 * g * burn_s * burn_s + lift


def _flat_optimum(case, guess):
    """``(tan theta0, c, t_f)`` of the minimum-time transfer, shooting on the closed form."""
    *_, h, speed = case

    def miss(p):
        vh, vr, height = _linear_tangent_flight(case, *p)
        return [(vh - speed) / speed, vr / speed, (height - h) / h]

    fit = least_squares(miss, guess, xtol=1e-15, ftol=1e-15, gtol=1e-15, method="lm")
    assert np.max(np.abs(fit.fun)) < 1e-12
    return fit.x


def _pitch(direction, position):
    """Angle of a direction above the local horizontal (rad)."""
    up = np.asarray(position) / np.linalg.norm(position)
    return math.asin(float(np.dot(direction, up)))


@pytest.mark.parametrize(("case", "measured"), FLAT)
def test_flat_earth_ascent_is_near_the_linear_tangent_optimum(case, measured):
    """Uniform gravity, free downrange: the minimum-time law is ``tan theta = tan theta0 - c t``.

    UPFG's family does not contain it. The optimum's primer vector ``(1, tan theta)`` turns at
    a vertical rate (a free downrange position has zero costate). UPFG's law ``unit(lambda +
    lambda_dot (t - t_lambda))`` fixes ``t_lambda = t + J/L`` with ``lambda = unit(v_go)``, the
    mean thrust direction, and places its target downrange by ``lambda . r_go = S``, a
    consistency condition of its linear model, not the optimality condition: its
    ``lambda_dot`` is 3 to 21 deg off the vertical here. Measured (table
    ``FLAT``): the converged cold start's pitch differs from the optimum's by up to 1e-2 rad
    (0.5 deg; 2e-2 on the short lunar burn), not 1e-4; its ``t_go`` is *shorter* than the
    minimum time ``t_f`` (by 0.3 s of 466 s on the lunar ascent). That is the predictor's error,
    not a better law: the thrust gains are second order in the turning angle, and the law flown
    open loop for that ``t_go`` misses the height by 1.2 km there. Flown closed loop at 1 Hz
    (updates stop at ``TERMINAL_S`` = 6 s, as in the policy; continued to 1 s they diverge on
    earth-g-98s), the re-solved law reaches the target within 6 cm and 0.015 m/s and burns at
    most 1.5 ms longer than ``t_f``: the minimum is flat, so 1e-2 rad of pitch costs 3e-6 of
    the burn. Asserted: the measured bands with a margin, one-sided ``t_go < t_f`` for the cold
    start and ``burn > t_f - 1e-4 s`` for the closed loop.
    """
    g, ve, tau, h0, vh0, vr0, h, speed = case
    mu = g * FLAT_RADIUS_M**2
    target = UpfgTarget(FLAT_RADIUS_M + h, speed, (0.0, 0.0, 1.0))
    r, v = (FLAT_RADIUS_M + h0, 0.0, 0.0), (vr0, vh0, 0.0)
    accel = ve / tau
    out = upfg_update(
        cold_start(r, v, accel, ve, target, mu), RELAXATION, r, v, 0.0, accel, ve, target, mu, 40
    )
    assert out.converged
    solution = out.solution
    first = _pitch(thrust_direction(solution, 0.0), r)
    last = _pitch(thrust_direction(solution, solution.t_go), r)
    guess = [math.tan(first), (math.tan(first) - math.tan(last)) / solution.t_go, solution.t_go]
    tan0, rate, t_f = _flat_optimum(case, guess)

    times = np.linspace(0.0, t_f, 50)
    cold = max(
        abs(_pitch(thrust_direction(solution, t), r) - math.atan(tan0 - rate * t)) for t in times
    )
    assert cold < 1.3 * measured["cold_pitch"]
    low, _ = measured["cold_t_go"]
    assert 1.3 * low < solution.t_go - t_f < 0.0

    m0 = 1000.0
    cutoff = Cutoff("horizontal_speed", speed)
    state = (*r, *v, m0)
    final, burn, _, steps = _fly(state, m0 * accel, ve, 1.0, mu, target, cutoff, TERMINAL_S)
    radius = math.sqrt(sum(x * x for x in final[:3]))
    radial_speed = sum(final[k] * final[k + 3] for k in range(3)) / radius
    assert abs(radius - target.radius_m) < 0.2
    assert abs(radial_speed) < 0.05
    assert -1e-4 < burn - t_f < 1.5 * measured["burn"]
    flown = max(abs(_pitch(d, p) - math.atan(tan0 - rate * t)) for t, d, p in steps)
    assert flown < 1.3 * measured["pitch"]


# ---------------------------------------------------------------------------------------------
# 4. 3-D plane targeting
# ---------------------------------------------------------------------------------------------

INCLINATION = math.radians(51.6)
NODE = math.radians(30.0)


def _staging(out_of_plane_rad, yaw_rad, latitude_argument_rad=0.7):
    """The falcon9-leo200 staging state (80 km, 2.3 km/s, 25 deg) beside the target plane.

    The position is ``out_of_plane_rad`` out of the plane, at this argument of latitude; the
    horizontal velocity is parallel to the plane, then yawed by ``yaw_rad`` out of it.
    """
    n = np.array(plane_normal(INCLINATION, NODE))
    node = np.array([math.cos(NODE), math.sin(NODE), 0.0])
    up = math.cos(latitude_argument_rad) * node + math.sin(latitude_argument_rad) * np.cross(
        n, node
    )
    up = math.cos(out_of_plane_rad) * up + math.sin(out_of_plane_rad) * n
    along = np.cross(n, up)
    along = along / np.linalg.norm(along)
    along = math.cos(yaw_rad) * along + math.sin(yaw_rad) * n
    sc = SCENARIOS["falcon9-leo200"]
    fpa = sc.initial_state.flight_path_angle_rad
    r = (EARTH.radius_m + sc.initial_state.altitude_m) * up
    v = sc.initial_state.speed_m_s * (math.sin(fpa) * up + math.cos(fpa) * along)
    return (*r, *v, sc.vehicle.gross_mass_kg)


def _wedge_rad(position, velocity, normal):
    h = np.cross(position, velocity)
    return math.acos(min(1.0, float(np.dot(h, normal)) / float(np.linalg.norm(h))))


@pytest.mark.parametrize(
    ("out_of_plane_deg", "yaw_deg"),
    [pytest.param(0.3, 0.0, id="0.3deg-out-of-plane"), pytest.param(0.0, 1.5, id="1.5deg-dog-leg")],
)
def test_3d_flight_reaches_the_target_plane_and_orbit(out_of_plane_deg, yaw_deg):
    """The Falcon-9-like stage from staging beside a 51.6 deg plane into a 200 km circular orbit.

    1 Hz updates from the true state until ``t_go`` < 1 s, cutoff by the scenario's rule
    (horizontal speed). Measured: wedge angle to the target plane 4.5e-6 deg (0.3 deg out of
    plane) and 8.5e-7 deg (1.5 deg dog-leg); periapsis and apoapsis heights within 8.4 m; no
    unconverged update. Stopping the updates at 6 s gives 27 m, at 2 s 145 m (the last updates'
    amplification the policy's module docstring describes). Cutting off on the guidance's own
    ``t_go`` instead of the rule gives apoapsis errors of 300 to 430 m: a converged ``t_go`` is
    known to ``TGO_TOLERANCE_S`` = 10 ms, and at burnout the stage accelerates at 6 g.
    """
    sc = SCENARIOS["falcon9-leo200"]
    engine = sc.vehicle.engine
    radius = sc.target.periapsis_radius_m(sc.body)
    normal = plane_normal(INCLINATION, NODE)
    target = UpfgTarget(radius, sc.target.periapsis_speed_m_s(sc.body), normal)
    state = _staging(math.radians(out_of_plane_deg), math.radians(yaw_deg))
    assert _wedge_rad(state[:3], state[3:6], normal) == pytest.approx(
        math.radians(out_of_plane_deg + yaw_deg), rel=1e-9
    )
    final, _, unconverged, _ = _fly(
        state,
        engine.thrust_n,
        engine.exhaust_velocity_m_s,
        sc.vehicle.dry_mass_kg,
        MU,
        target,
        sc.cutoff_rule,
        1.0,
    )
    assert final[6] > sc.vehicle.dry_mass_kg
    assert unconverged == 0
    assert math.degrees(_wedge_rad(final[:3], final[3:6], normal)) < 1e-4
    elements = state_to_elements(final[:3], final[3:6], MU)
    assert abs(elements.periapsis_radius_m - radius) < 20.0
    assert abs(elements.apoapsis_radius_m - radius) < 20.0
    assert elements.inclination_rad == pytest.approx(INCLINATION, abs=1e-6)
    assert elements.raan_rad == pytest.approx(NODE, abs=1e-6)


@pytest.mark.parametrize(
    ("inclination_deg", "node_deg"), [(51.6, 30.0), (28.5, 250.0), (97.8, 120.0), (5.0, 0.0)]
)
def test_plane_normal_is_the_angular_momentum_of_a_state_in_that_plane(inclination_deg, node_deg):
    """``plane_normal(i, node)`` is the unit angular momentum of any state built in the plane,
    and ``state_to_elements`` reads back the inclination and node (to 1e-12 rad)."""
    i, node = math.radians(inclination_deg), math.radians(node_deg)
    normal = np.array(plane_normal(i, node))
    assert np.linalg.norm(normal) == pytest.approx(1.0, abs=1e-15)
    for argument, eccentricity in ((0.4, 0.0), (2.5, 0.1)):
        elements = ClassicalElements(7e6, eccentricity, i, node, argument, 1.0)
        r, v = elements_to_state(elements, MU)
        h = np.cross(r, v)
        assert np.linalg.norm(h / np.linalg.norm(h) - normal) < 1e-14
        back = state_to_elements(r, v, MU)
        assert back.inclination_rad == pytest.approx(i, abs=1e-12)
        assert back.raan_rad == pytest.approx(node, abs=1e-12)


# ---------------------------------------------------------------------------------------------
# 5. A batch row equals the row solved alone
# ---------------------------------------------------------------------------------------------


def test_a_batch_of_cold_starts_equals_each_row_solved_alone_bit_for_bit():
    """16 varied states near a 51.6 deg plane (80 to 190 km, 2.3 to 6.9 km/s, flight-path 0 to
    27 deg, up to 0.5 deg out of the plane and 2 deg of yaw, thrust 4 to 12 m/s^2, per-row clock
    and pass limit 10 to 40): every field of ``cold_start`` and of ``upfg_update`` (solution,
    relaxation, passes, converged, ok) is equal as an array row and as floats. 9 rows converge,
    7 use all their passes."""
    rng = np.random.default_rng(0)
    n = 16
    frac = rng.uniform(0.0, 1.0, n)
    altitude = 80e3 + 100e3 * frac + rng.uniform(-10e3, 10e3, n)
    speed = 2300.0 + 4600.0 * frac
    fpa = np.radians(25.0 * (1.0 - frac) + rng.uniform(0.0, 2.0, n))
    argument = rng.uniform(0.0, 2.0 * math.pi, n)
    out_of_plane = np.radians(rng.uniform(-0.5, 0.5, n))
    yaw = np.radians(rng.uniform(-2.0, 2.0, n))
    accel, clock = rng.uniform(4.0, 12.0, n), rng.uniform(0.0, 100.0, n)
    passes = rng.integers(10, 41, n)
    normal = np.array(plane_normal(INCLINATION, NODE))
    node = np.array([math.cos(NODE), math.sin(NODE), 0.0])
    up = np.cos(argument)[:, None] * node + np.sin(argument)[:, None] * np.cross(normal, node)
    up = np.cos(out_of_plane)[:, None] * up + np.sin(out_of_plane)[:, None] * normal
    along = np.cross(normal, up)
    along /= np.linalg.norm(along, axis=1, keepdims=True)
    along = np.cos(yaw)[:, None] * along + np.sin(yaw)[:, None] * normal
    r = (EARTH.radius_m + altitude)[:, None] * up
    v = speed[:, None] * (np.sin(fpa)[:, None] * up + np.cos(fpa)[:, None] * along)
    ve, radius = 4000.0, EARTH.radius_m + 200e3
    target = UpfgTarget(radius, math.sqrt(MU / radius), plane_normal(INCLINATION, NODE))
    rows_r, rows_v = tuple(r.T), tuple(v.T)
    start = cold_start(rows_r, rows_v, accel, ve, target, MU, ARRAY)
    batch = upfg_update(
        start, np.full(n, RELAXATION), rows_r, rows_v, clock, accel, ve, target, MU, passes, ARRAY
    )
    assert np.count_nonzero(batch.converged) == 9 and np.all(batch.ok)
    for i in range(n):
        ri, vi = tuple(float(x) for x in r[i]), tuple(float(x) for x in v[i])
        alone_start = cold_start(ri, vi, float(accel[i]), ve, target, MU, FLOAT)
        alone = upfg_update(
            alone_start,
            RELAXATION,
            ri,
            vi,
            float(clock[i]),
            float(accel[i]),
            ve,
            target,
            MU,
            int(passes[i]),
            FLOAT,
        )
        assert _fields(alone_start) == [x[i] for x in _fields(start)]
        assert _fields(alone.solution) == [x[i] for x in _fields(batch.solution)]
        assert (alone.relaxation, alone.passes, alone.converged, alone.ok) == (
            batch.relaxation[i],
            batch.passes[i],
            batch.converged[i],
            batch.ok[i],
        )


def _fields(solution):
    out = []
    for field in solution:
        out.extend(field if isinstance(field, tuple) else (field,))
    return out


# ---------------------------------------------------------------------------------------------
# 6. The adaptive relaxation
# ---------------------------------------------------------------------------------------------


def test_adaptive_relaxation_converges_where_the_textbook_corrector_oscillates():
    """centaur-leo185's ignition state (a 785 s burn at T/W 0.35): from the cold start the
    adaptive corrector converges in 39 of its 40 passes (measured; relaxation down to its
    floor 0.15), the fixed ``k = 1`` corrector falls into a period-2 oscillation of ``t_go``
    between 730.6 s and 784.8 s that still grows after 40 passes."""
    task = AscentTask.from_options(scenario="centaur-leo185", dispersions=False)
    obs = task.codec.decode(trace_obs(task, 1)[0])
    sc = task.scenario
    ve, mu = float(sc.vehicle.engine.exhaust_velocity_m_s), float(sc.body.mu_m3_s2)
    target = UpfgTarget(
        float(sc.target.periapsis_radius_m(sc.body)),
        float(sc.target.periapsis_speed_m_s(sc.body)),
        (0.0, 0.0, 1.0),
    )
    r = (float(obs.radius_m), 0.0, 0.0)
    v = (float(obs.radial_speed_m_s), float(obs.horizontal_speed_m_s), 0.0)
    accel = float(obs.thrust_acceleration_m_s2)
    start = cold_start(r, v, accel, ve, target, mu)

    adaptive = upfg_update(start, RELAXATION, r, v, 0.0, accel, ve, target, mu, 40)
    assert adaptive.ok and adaptive.converged

    solution, t_go = start, []
    for _ in range(40):
        solution, miss, ok = upfg_pass(solution, r, v, 0.0, accel, ve, target, mu)
        assert ok
        solution = solution._replace(
            v_go=tuple(g - m for g, m in zip(solution.v_go, miss, strict=True))
        )
        t_go.append(solution.t_go)
    change = np.diff(t_go[-11:])
    assert np.all(np.abs(change) > 1000.0 * TGO_TOLERANCE_S)
    assert np.all(change[1:] * change[:-1] < 0.0)
    assert abs(change[-1]) > abs(change[0])
    assert abs(t_go[-1] - adaptive.solution.t_go) > 10.0 * TGO_TOLERANCE_S
