"""The equations of Unified Powered Flight Guidance (UPFG) for one constant-thrust burn, in 3-D.

The guidance of Brand, Brown and Higgins (1973), "Space Shuttle GN&C Equation Document"
(ascent UPFG), and Jaggers (1977), "An explicit solution to the exoatmospheric powered flight
guidance and trajectory optimization problem for rocket propelled vehicles", reduced to one
stage. The thrust direction follows the linear tangent law

    i_F(t) = unit(lambda + lambda_dot (t - t_lambda)),   lambda . lambda_dot ~ 0,

and a predictor-corrector finds the velocity to be gained ``v_go`` that puts the vehicle at
the target radius, with the target speed and zero flight-path angle (insertion at periapsis,
the environment's cutoff rule), in the target plane (unit normal ``n`` along the angular
momentum). One pass (:func:`upfg_pass`), in the order of the equation document:

1. Thrust integrals (:func:`thrust_integrals`) of the rocket equation over the remaining burn,
   with ``a(s) = v_e / (tau - s)`` the thrust acceleration ``s`` seconds from now, ``tau =
   v_e / a_T`` (``a_T`` the *sensed* thrust acceleration, ``v_e`` the nominal exhaust velocity):
   ``L = int a ds = |v_go|`` gives ``t_go = tau (1 - exp(-L / v_e))``; ``J = int a s ds = L tau
   - v_e t_go``; ``S = int int a = -J + L t_go``; ``Q = int int a s = S tau - v_e t_go^2 / 2``;
   ``P = int int a s^2 = Q tau - v_e t_go^3 / 6``; ``H = int a s^2 = J t_go - Q`` (integrate
   ``s^k / (tau - s)`` by parts; ``tests/baselines/test_upfg_physics.py`` checks them against
   quadrature).
2. Steering: ``lambda = unit(v_go)``; the position to go ``r_go = r_d - (r + v t_go + r_grav)``
   with its downrange component (along ``i_z = unit(r_d x i_y)``, ``i_y = -n``) free, chosen so
   that ``lambda . r_go = S`` (to first order the thrust displaces the vehicle by ``S lambda +
   (Q - S J / L) lambda_dot``), plus ``r_bias``; then ``lambda_dot = (r_go - S lambda) / (Q - S J
   / L)`` and ``t_lambda = t + J / L`` (which makes ``lambda`` the mean thrust direction).
   Adding ``r_bias`` after the downrange choice, as the equation document and PEGAS do, leaves
   ``lambda . unit(lambda_dot)`` at -0.05 to -0.15 once converged instead of 0; adding it first
   makes the orthogonality exact but lengthens the flat-Earth closed-loop burn (1.5 ms over the
   minimum time becomes 9.2 ms), so the document's order is kept.
3. The thrust-only gains of this law to second order in its turning angle ``phi`` (between
   ``i_F(t)`` and ``lambda``; ``phi_dot = -phi L / J``): ``v_thrust = (L - L phi^2/2 - J phi
   phi_dot - H phi_dot^2/2) lambda - (L phi + J phi_dot) i_turn``, ``r_thrust`` the same with
   ``S, Q, P``; ``r_bias = r_go - r_thrust`` (what the linear model of step 2 misses, fed to the
   next pass).
4. Gravity over the burn from a conic: the coast (:func:`conic_coast`) of the substitute state
   ``r - r_thrust/10 - v_thrust t_go/30``, ``v + 1.2 r_thrust/t_go - v_thrust/10`` for
   ``t_go`` gives ``v_grav`` and ``r_grav`` (the equation document's substitute arc, which
   matches the powered arc's gravity integrals for a linearly varying thrust displacement).
5. Prediction and target: ``r_p = r + v t_go + r_grav + r_thrust`` projected into the plane
   sets ``i_x``; ``r_d = r_T i_x``, ``v_d = v_T (cos gamma_T (i_x x i_y) + sin gamma_T i_x)``
   (``gamma_T`` the target flight-path angle, 0 for the environments); the miss ``v_p - v_d`` with
   ``v_p = v + v_thrust + v_grav``.

The corrector ``v_go <- v_go - k (v_p - v_d)`` (:func:`upfg_update`) is relaxed. On a long burn
the fixed point has a mode of ratio about ``-2`` to ``-3`` (a longer ``t_go`` coasts the vehicle
further along a velocity that, 40 deg of arc from the target, points partly up: ``r_go``'s
radial part changes with ``t_go``, and through ``lambda_dot`` the second-order terms of step 3
move ``v_thrust``), so the textbook ``k = 1`` falls into a growing period-2 oscillation on
centaur-leo185 (a 785 s burn). A fixed ``k = 0.5`` contracts it, but at only 0.9 per pass in
flight, so most updates stop unconverged and the propellant excess is 0.07 %. Here ``k`` adapts
per row: after each pass the ratio ``rho`` of successive ``t_go`` changes estimates the slowest
mode of the relaxed map, ``1 - k (1 - lambda_G)``, and ``k`` is set to ``2 / (1 + (1 - rho) /
k)``, the value that makes that mode and a non-oscillating one contract alike (clamped to
[:data:`MIN_RELAXATION`, 1]); it is kept between updates. Converged means ``t_go`` moved by less
than :data:`TGO_TOLERANCE_S` *and* ``v_go`` turned by less than
:data:`DIRECTION_TOLERANCE_RAD`: on a low thrust-to-weight stage ``t_go`` barely depends on the
direction, so a ``t_go`` test alone stops with the steering still off.

Every function works on floats (``xp=FLOAT``: one state in microseconds, with numpy's kernels
for ``exp``, ``cos``, ``acos`` and the like) or on numpy arrays of rows (``xp=ARRAY``) with the
same arithmetic, so a row of a batch equals the same state solved alone bit for bit. Vectors
are 3-tuples of components. Degenerate rows (a nonfinite number, ``t_go <= 0``, an unconverged
conic) come back with ``ok`` false, never as an exception.

Approximations, each named where it is made: one stage of constant thrust and nominal exhaust
velocity (``tau`` from the sensed acceleration, so no mass is needed); no coast, no throttle;
the second-order thrust gains (step 3); the substitute conic for gravity (step 4).
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any, NamedTuple

import numpy as np

from ascent_gym.baselines.arithmetic import FLOAT

#: Convergence: t_go change and v_go direction change between passes.
TGO_TOLERANCE_S = 1e-2
DIRECTION_TOLERANCE_RAD = 1e-5
#: First relaxation of a row, and the bounds of its adaptation.
RELAXATION = 0.5
MIN_RELAXATION = 0.15
#: A t_go change ratio below this (an oscillating or fast mode) adapts the relaxation.
_ADAPT_BELOW = 0.95
_TINY_TGO_CHANGE_S = 1e-9
#: Newton iterations of the universal Kepler equation, and its convergence: a step below this
#: fraction of chi is the last one (Newton is quadratic: the error left after it is about
#: e/2 (step/chi)^2 < 1e-16 of chi).
CONIC_ITERATIONS = 12
_CONIC_TOLERANCE = 1e-8
#: Below this |z| the Stumpff functions use their series (no cancellation).
_STUMPFF_SERIES = 1e-2
_FREE_DIRECTION_FLOOR = 1e-9


Vector = tuple[Any, Any, Any]


def dot(a: Vector, b: Vector) -> Any:
    """Scalar product of two 3-tuples."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Vector, b: Vector) -> Vector:
    """Vector product of two 3-tuples."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _add(a: Vector, b: Vector) -> Vector:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _sub(a: Vector, b: Vector) -> Vector:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _mul(s: Any, a: Vector) -> Vector:
    return (s * a[0], s * a[1], s * a[2])


def norm(a: Vector, xp: SimpleNamespace) -> Any:
    """Length of a 3-tuple."""
    return xp.sqrt(dot(a, a))


def unit(a: Vector, xp: SimpleNamespace) -> Vector:
    """``a / |a|``; a zero vector stays zero."""
    n = norm(a, xp)
    return _mul(1.0 / xp.where(n > 0.0, n, 1.0), a)


def angle(a: Vector, b: Vector, xp: SimpleNamespace) -> Any:
    """Angle between two vectors (rad); 0 where one is zero."""
    n = norm(a, xp) * norm(b, xp)
    c = dot(a, b) / xp.where(n > 0.0, n, 1.0)
    return xp.acos(xp.minimum(1.0, xp.maximum(-1.0, c)))


class ThrustIntegrals(NamedTuple):
    """Integrals of the thrust acceleration over the remaining burn (SI units)."""

    t_go: Any
    big_l: Any
    big_j: Any
    big_s: Any
    big_q: Any
    big_p: Any
    big_h: Any


def thrust_integrals(
    velocity_to_go_m_s: Any, tau_s: Any, exhaust_velocity_m_s: float, xp: SimpleNamespace = FLOAT
) -> ThrustIntegrals:
    """The rocket equation's thrust integrals for a burn that gains ``L = velocity_to_go_m_s``.

    With ``a(s) = v_e / (tau - s)``: ``L = int_0^t_go a ds = v_e ln(tau / (tau - t_go))``, so
    ``t_go = tau (1 - exp(-L / v_e))``; by parts, ``J = int a s = L tau - v_e t_go``,
    ``S = int_0^t_go int_0^s a = L t_go - J``, ``Q = int_0^t_go int_0^s a u du ds = S tau - v_e
    t_go^2 / 2``, ``P = int_0^t_go int_0^s a u^2 du ds = Q tau - v_e t_go^3 / 6`` and ``H =
    int a s^2 = J t_go - Q`` (Jaggers 1977, the equation document's THRUST INTEGRALS block).
    """
    ve = exhaust_velocity_m_s
    big_l = velocity_to_go_m_s
    t_go = tau_s * (1.0 - xp.exp(-big_l / ve))
    big_j = big_l * tau_s - ve * t_go
    big_s = -big_j + t_go * big_l
    big_q = big_s * tau_s - 0.5 * ve * t_go * t_go
    big_p = big_q * tau_s - ve * t_go * t_go * t_go / 6.0
    big_h = big_j * t_go - big_q
    return ThrustIntegrals(t_go, big_l, big_j, big_s, big_q, big_p, big_h)


def _stumpff(z: Any, xp: SimpleNamespace) -> tuple[Any, Any]:
    """``c2(z)``, ``c3(z)`` of the universal variable, by series near zero."""
    series_c2 = 0.5 - z / 24.0 + z * z / 720.0 - z * z * z / 40320.0
    series_c3 = 1.0 / 6.0 - z / 120.0 + z * z / 5040.0 - z * z * z / 362880.0
    if not xp.array:
        if abs(z) < _STUMPFF_SERIES:
            return series_c2, series_c3
        if z > 0.0:
            s = math.sqrt(z)
            return (1.0 - xp.cos(s)) / z, (s - xp.sin(s)) / (z * s)
        s = math.sqrt(-z)
        return (xp.cosh(s) - 1.0) / -z, (xp.sinh(s) - s) / (-z * s)
    with np.errstate(all="ignore"):
        pos = np.sqrt(np.where(z > 0.0, z, 1.0))
        neg = np.sqrt(np.where(z < 0.0, -z, 1.0))
        c2 = np.where(z > 0.0, (1.0 - np.cos(pos)) / z, (np.cosh(neg) - 1.0) / -z)
        c3 = np.where(z > 0.0, (pos - np.sin(pos)) / (z * pos), (np.sinh(neg) - neg) / (-z * neg))
    small = np.abs(z) < _STUMPFF_SERIES
    return np.where(small, series_c2, c2), np.where(small, series_c3, c3)


def conic_coast(
    position_m: Vector, velocity_m_s: Vector, dt_s: Any, mu_m3_s2: float, xp: SimpleNamespace
) -> tuple[Vector, Vector, Any]:
    """The guidance's own Kepler coast: ``(position, velocity, ok)`` after ``dt_s``.

    Universal variable with the Lagrange ``f, g`` coefficients from the initial state, Newton on
    the universal Kepler equation from the elliptic guess ``chi = sqrt(mu) dt alpha`` for at
    most :data:`CONIC_ITERATIONS` steps (a row stops after a step below ``1e-8 |chi|``, which
    leaves under 1e-16 of ``chi`` by Newton's quadratic convergence; ``ok`` is false where no
    step got there). It serves the substitute arcs of UPFG,
    near-circular coasts of under an orbit, where the robust
    :func:`~ascent_gym.envs.physics.orbits.kepler_propagate` (which this matches to 3e-15
    relative from 1 ms to one orbit, tested) would cost ten times more and has no batch form.
    """
    position, velocity, ok, _ = _conic(position_m, velocity_m_s, dt_s, mu_m3_s2, 0.0, xp)
    return position, velocity, ok


def _conic(
    position_m: Vector,
    velocity_m_s: Vector,
    dt_s: Any,
    mu_m3_s2: float,
    guess: Any,
    xp: SimpleNamespace,
) -> tuple[Vector, Vector, Any, Any]:
    """:func:`conic_coast` started from ``guess`` where it is positive, with the anomaly found.

    The previous pass's universal anomaly is within a fraction of a percent of the next one's,
    so Newton starts on its quadratic tail (one or two steps fewer than the elliptic guess).
    """
    sqrt_mu = math.sqrt(mu_m3_s2)
    r0 = norm(position_m, xp)
    sigma0 = dot(position_m, velocity_m_s) / sqrt_mu
    alpha = 2.0 / r0 - dot(velocity_m_s, velocity_m_s) / mu_m3_s2
    target = sqrt_mu * dt_s
    chi = xp.where(guess > 0.0, guess, target * xp.where(alpha > 0.0, alpha, 1.0 / r0))
    done = False if not xp.array else np.zeros(np.shape(chi), dtype=bool)
    for _ in range(CONIC_ITERATIONS):
        z = alpha * chi * chi
        c2, c3 = _stumpff(z, xp)
        radius = chi * chi * c2 + sigma0 * chi * (1.0 - z * c3) + r0 * (1.0 - z * c2)
        residual = chi * chi * chi * c3 + sigma0 * chi * chi * c2 + r0 * chi * (1.0 - z * c3)
        step = (residual - target) / xp.where(radius > 0.0, radius, 1.0)
        if not xp.array:
            chi = chi - step
            if abs(step) <= _CONIC_TOLERANCE * abs(chi):
                done = True
                break
        else:
            chi = np.where(done, chi, chi - step)
            done = done | (np.abs(step) <= _CONIC_TOLERANCE * np.abs(chi))
            if np.all(done):
                break
    z = alpha * chi * chi
    c2, c3 = _stumpff(z, xp)
    u2 = chi * chi * c2
    u1 = chi * (1.0 - z * c3)
    f = 1.0 - u2 / r0
    g = (r0 * u1 + sigma0 * u2) / sqrt_mu
    position = _add(_mul(f, position_m), _mul(g, velocity_m_s))
    radius = norm(position, xp)
    safe = xp.where(radius > 0.0, radius, 1.0)
    f_dot = -sqrt_mu * u1 / (safe * r0)
    g_dot = 1.0 - u2 / safe
    velocity = _add(_mul(f_dot, position_m), _mul(g_dot, velocity_m_s))
    ok = done & (radius > 0.0) & xp.isfinite(chi)
    return position, velocity, ok, chi


class UpfgTarget(NamedTuple):
    """Cutoff target: radius, speed and flight-path angle, in the plane of ``normal``.

    The environments cut off at the target's periapsis (flight-path angle 0); a nonzero angle
    targets another point of an orbit through that radius.
    """

    radius_m: float
    speed_m_s: float
    normal: Vector
    flight_path_angle_rad: float = 0.0


def _target_velocity(target: UpfgTarget, ix: Vector, iy: Vector) -> Vector:
    """The target velocity at the target point ``r_T ix``, tilted up by the flight-path angle.

    Horizontal is along ``ix x iy`` (the downrange direction of motion in the plane).
    """
    gamma = target.flight_path_angle_rad
    horizontal = _mul(target.speed_m_s * math.cos(gamma), cross(ix, iy))
    return _add(horizontal, _mul(target.speed_m_s * math.sin(gamma), ix))


def plane_normal(inclination_rad: float, ascending_node_rad: float) -> Vector:
    """Unit angular-momentum direction of the plane with this inclination and ascending node.

    In the body's inertial equatorial frame (z the pole, x the node's reference direction):
    ``(sin i sin Omega, -sin i cos Omega, cos i)``.
    """
    si = math.sin(inclination_rad)
    return (
        si * math.sin(ascending_node_rad),
        -si * math.cos(ascending_node_rad),
        math.cos(inclination_rad),
    )


class UpfgSolution(NamedTuple):
    """The solution carried between passes and updates (inertial frame, SI units)."""

    v_go: Vector
    r_grav: Vector
    r_bias: Vector
    r_d: Vector
    t_go: Any
    lam: Vector
    lam_dot: Vector
    t_lambda: Any
    chi: Any = 0.0  # the gravity conic's universal anomaly (0: none yet), its next first guess


#: Number of scalar fields of a flattened :class:`UpfgSolution`.
SOLUTION_FIELDS = 21


def upfg_pass(
    solution: UpfgSolution,
    position_m: Vector,
    velocity_m_s: Vector,
    time_s: Any,
    thrust_acceleration_m_s2: Any,
    exhaust_velocity_m_s: float,
    target: UpfgTarget,
    mu_m3_s2: float,
    xp: SimpleNamespace = FLOAT,
) -> tuple[UpfgSolution, Vector, Any]:
    """One pass from the state ``r, v`` at ``time_s``: ``(solution, miss, ok)``.

    The new solution keeps the old ``v_go``; ``miss = v_p - v_d`` is the predicted cutoff
    velocity error the corrector removes. ``ok`` is false on degenerate numbers.
    """
    r, v = position_m, velocity_m_s
    ve = exhaust_velocity_m_s
    tau = ve / thrust_acceleration_m_s2
    v_go = solution.v_go
    big_l = norm(v_go, xp)
    t_go, big_l, big_j, big_s, big_q, big_p, big_h = thrust_integrals(big_l, tau, ve, xp)
    ok = (t_go > 0.0) & (big_l > 0.0) & xp.isfinite(t_go)
    safe_l = xp.where(big_l > 0.0, big_l, 1.0)
    safe_t = xp.where(t_go > 0.0, t_go, 1.0)
    safe_j = xp.where(big_j != 0.0, big_j, 1.0)
    lam = _mul(1.0 / safe_l, v_go)
    iy = _mul(-1.0, target.normal)
    # Position to go; its downrange component is free, set so that lambda . r_go = S.
    r_go = _sub(solution.r_d, _add(_add(r, _mul(t_go, v)), solution.r_grav))
    iz = unit(cross(solution.r_d, iy), xp)
    r_go_xy = _sub(r_go, _mul(dot(iz, r_go), iz))
    lam_iz = dot(lam, iz)
    ok = ok & (xp.abs(lam_iz) >= _FREE_DIRECTION_FLOOR)
    r_go_z = (big_s - dot(lam, r_go_xy)) / xp.where(ok, lam_iz, 1.0)
    r_go = _add(_add(r_go_xy, _mul(r_go_z, iz)), solution.r_bias)
    denominator = big_q - big_s * big_j / safe_l
    ok = ok & (denominator != 0.0)
    lam_dot = _mul(1.0 / xp.where(ok, denominator, 1.0), _sub(r_go, _mul(big_s, lam)))
    t_lambda = time_s + big_j / safe_l
    # Thrust-only gains of the turning law, second order in the turning angle.
    i_f = unit(_sub(lam, _mul(big_j / safe_l, lam_dot)), xp)
    phi = xp.acos(xp.minimum(1.0, xp.maximum(-1.0, dot(i_f, lam))))
    phi_dot = -phi * big_l / safe_j
    turn = unit(lam_dot, xp)
    v_along = big_l - 0.5 * big_l * phi * phi - big_j * phi * phi_dot
    v_along = v_along - 0.5 * big_h * phi_dot * phi_dot
    v_thrust = _sub(_mul(v_along, lam), _mul(big_l * phi + big_j * phi_dot, turn))
    r_along = big_s - 0.5 * big_s * phi * phi - big_q * phi * phi_dot
    r_along = r_along - 0.5 * big_p * phi_dot * phi_dot
    r_thrust = _sub(_mul(r_along, lam), _mul(big_s * phi + big_q * phi_dot, turn))
    r_bias = _sub(r_go, r_thrust)
    # Gravity over the burn: the conic coast of the substitute state.
    rc1 = _sub(_sub(r, _mul(0.1, r_thrust)), _mul(t_go / 30.0, v_thrust))
    vc1 = _sub(_add(v, _mul(1.2 / safe_t, r_thrust)), _mul(0.1, v_thrust))
    rc2, vc2, coasted, chi = _conic(rc1, vc1, safe_t, mu_m3_s2, solution.chi, xp)
    ok = ok & coasted
    v_grav = _sub(vc2, vc1)
    r_grav = _sub(_sub(rc2, rc1), _mul(t_go, vc1))
    # Predicted cutoff; the target at the target radius in the plane, zero flight-path angle.
    r_p = _add(_add(_add(r, _mul(t_go, v)), r_grav), r_thrust)
    r_p = _sub(r_p, _mul(dot(r_p, iy), iy))
    ix = unit(r_p, xp)
    r_d = _mul(target.radius_m, ix)
    v_d = _target_velocity(target, ix, iy)
    miss = _sub(_add(_add(v, v_thrust), v_grav), v_d)
    for x in (*miss, *r_grav, *r_bias, *lam_dot, t_lambda):
        ok = ok & xp.isfinite(x)
    new = UpfgSolution(v_go, r_grav, r_bias, r_d, t_go, lam, lam_dot, t_lambda, chi)
    return new, miss, ok


def cold_start(
    position_m: Vector,
    velocity_m_s: Vector,
    thrust_acceleration_m_s2: Any,
    exhaust_velocity_m_s: float,
    target: UpfgTarget,
    mu_m3_s2: float,
    xp: SimpleNamespace = FLOAT,
) -> UpfgSolution:
    """The first guess, from which the corrector converges: the target straight above.

    The target point is above the current position (projected into the plane), ``v_go`` the
    target velocity there less the current one, and gravity the current field held over the
    rocket-equation estimate of ``t_go``.
    """
    iy = _mul(-1.0, target.normal)
    ix = unit(_sub(position_m, _mul(dot(position_m, iy), iy)), xp)
    r_d = _mul(target.radius_m, ix)
    v_go = _sub(_target_velocity(target, ix, iy), velocity_m_s)
    tau = exhaust_velocity_m_s / thrust_acceleration_m_s2
    t_go = thrust_integrals(norm(v_go, xp), tau, exhaust_velocity_m_s, xp).t_go
    radius = norm(position_m, xp)
    r_grav = _mul(-0.5 * mu_m3_s2 / (radius * radius * radius) * t_go * t_go, position_m)
    zero = 0.0 * radius
    zeros = (zero, zero, zero)
    return UpfgSolution(v_go, r_grav, zeros, r_d, t_go, zeros, zeros, zero, zero)


class UpfgUpdate(NamedTuple):
    """The result of :func:`upfg_update` per row."""

    solution: UpfgSolution
    relaxation: Any
    passes: Any
    converged: Any
    ok: Any


def _pass_and_correct(
    solution: UpfgSolution,
    relaxation: Any,
    previous_change: Any,
    first: bool,
    state: tuple[Vector, Vector, Any, Any],
    constants: tuple[float, UpfgTarget, float],
    xp: SimpleNamespace,
) -> tuple[UpfgSolution, Any, Any, Any, Any]:
    """One pass and the adaptive relaxed correction: ``(solution, k, change, done, ok)``."""
    r, v, t, accel = state
    ve, target, mu = constants
    new, miss, ok = upfg_pass(solution, r, v, t, accel, ve, target, mu, xp)
    change = new.t_go - solution.t_go
    known = xp.abs(previous_change) > _TINY_TGO_CHANGE_S
    ratio = change / xp.where(known, previous_change, 1.0)
    adapt = known & (ratio < _ADAPT_BELOW)
    k = xp.where(relaxation > 0.0, relaxation, 1.0)
    adapted = xp.minimum(1.0, xp.maximum(MIN_RELAXATION, 2.0 / (1.0 + (1.0 - ratio) / k)))
    k = xp.where(adapt, adapted, relaxation)
    v_go = _sub(solution.v_go, _mul(k, miss))
    done = (
        (not first)
        & (xp.abs(change) < TGO_TOLERANCE_S)
        & (angle(v_go, solution.v_go, xp) < DIRECTION_TOLERANCE_RAD)
    )
    new = new._replace(v_go=v_go)
    # The first pass compares against the warm start (a second earlier): no ratio from it.
    change = xp.where(first, math.nan, change)
    return new, k, change, done, ok


def upfg_update(
    solution: UpfgSolution,
    relaxation: Any,
    position_m: Vector,
    velocity_m_s: Vector,
    time_s: Any,
    thrust_acceleration_m_s2: Any,
    exhaust_velocity_m_s: float,
    target: UpfgTarget,
    mu_m3_s2: float,
    max_passes: Any,
    xp: SimpleNamespace = FLOAT,
) -> UpfgUpdate:
    """Iterate :func:`upfg_pass` with the adaptive relaxed corrector until converged.

    ``solution`` is the warm start (or :func:`cold_start`); ``relaxation`` the row's ``k``;
    ``max_passes`` the passes allowed (per row for arrays). A row stops when converged, when it
    has used its passes, or when a pass is degenerate (``ok`` false: discard the row).
    """
    state = (position_m, velocity_m_s, time_s, thrust_acceleration_m_s2)
    constants = (exhaust_velocity_m_s, target, mu_m3_s2)
    if not xp.array:
        k, change, used, done, ok = relaxation, math.nan, 0, False, True
        with np.errstate(all="ignore"):
            while used < max_passes and not done:
                try:
                    solution, k, change, done, ok = _pass_and_correct(
                        solution, k, change, used == 0, state, constants, xp
                    )
                except (ZeroDivisionError, ValueError, OverflowError):
                    ok = False
                used += 1
                if not ok:
                    break
        return UpfgUpdate(solution, k, used, done, ok)
    n = np.shape(time_s)[0]
    limit = np.broadcast_to(np.asarray(max_passes), (n,))
    k = np.array(np.broadcast_to(relaxation, (n,)), dtype=float)
    change = np.full(n, math.nan)
    used = np.zeros(n, dtype=np.int64)
    done = np.zeros(n, dtype=bool)
    ok = np.ones(n, dtype=bool)
    fields = [np.array(np.broadcast_to(x, (n,)), dtype=float) for x in solution_fields(solution)]
    rows = np.arange(n)
    with np.errstate(all="ignore"):
        while rows.size:
            sub = solution_from_fields([f[rows] for f in fields])
            sub_state = tuple(_take(x, rows) for x in state)
            new, k_r, change_r, done_r, ok_r = _pass_and_correct(
                sub, k[rows], change[rows], False, sub_state, constants, xp
            )
            first = used[rows] == 0
            # The first pass of a row compares against its warm start: recompute its flags.
            done_r = done_r & ~first
            change_r = np.where(first, math.nan, change_r)
            for f, x in zip(fields, solution_fields(new), strict=True):
                f[rows] = x
            k[rows], change[rows], done[rows], ok[rows] = k_r, change_r, done_r, ok_r
            used[rows] += 1
            keep = ~done_r & ok_r & (used[rows] < limit[rows])
            rows = rows[keep]
    return UpfgUpdate(solution_from_fields(fields), k, used, done, ok)


def _take(x: Any, rows: np.ndarray) -> Any:
    if isinstance(x, tuple):
        return tuple(c[rows] for c in x)
    return x[rows]


def solution_fields(solution: UpfgSolution) -> list[Any]:
    """The solution as :data:`SOLUTION_FIELDS` scalars (floats or arrays), for storage."""
    s = solution
    return [*s.v_go, *s.r_grav, *s.r_bias, *s.r_d, s.t_go, *s.lam, *s.lam_dot, s.t_lambda, s.chi]


def solution_from_fields(x: list[Any]) -> UpfgSolution:
    """The inverse of :func:`solution_fields`."""
    return UpfgSolution(
        (x[0], x[1], x[2]),
        (x[3], x[4], x[5]),
        (x[6], x[7], x[8]),
        (x[9], x[10], x[11]),
        x[12],
        (x[13], x[14], x[15]),
        (x[16], x[17], x[18]),
        x[19],
        x[20],
    )


def thrust_direction(solution: UpfgSolution, time_s: Any, xp: SimpleNamespace = FLOAT) -> Vector:
    """The linear tangent law's unit thrust direction at ``time_s``."""
    return unit(_add(solution.lam, _mul(time_s - solution.t_lambda, solution.lam_dot)), xp)
