"""Mass-law pitch with a linear yaw program: the planar guidance extended to a target plane.

The mass-law ascent guidance document (:mod:`ascent_gym.baselines.mass_law`) steers in one
plane. This module is our extension to 3-D, of the classical kind (the yaw channel of the
Saturn iterative guidance mode, reduced to one stage): the pitch is the mass law's, applied
above the local horizontal, and a yaw rotates the thrust out of the target plane to bring the
vehicle into it at cutoff.

**Out-of-plane motion.** With ``n`` the unit normal of the target plane (fixed in inertial
space, :func:`~ascent_gym.baselines.upfg_solver.plane_normal`), ``z = r . n`` and ``v_z = v .
n`` obey exactly

    z'' = -mu z / |r|^3 + a(s) sin psi(s),

where ``sin psi = n . i_F`` is the out-of-plane part of the thrust direction (the yaw, as
:func:`thrust_direction` builds it) and ``a(s) = v_e / (tau - s)`` the thrust acceleration
``s`` seconds from now (``tau = m / mdot``). At cutoff both must vanish: then ``r`` and ``v``
lie in the plane and the orbit's plane is the target's (wedge angle zero).

**The yaw program** ``psi(s) = psi0 + psi1 s`` (``s`` from the update), re-solved at 1 Hz with
``T = t_b``, the mass law's burn time to go. In small angles (``sin psi ~ psi``) the thrust
terms are the rocket equation's integrals over ``T`` (:func:`~ascent_gym.baselines.
upfg_solver.thrust_integrals`: ``L = int a``, ``J = int a s``, ``S = int int a``, ``Q = int
int a s``). Gravity across the plane is held at the mean of its value now and at cutoff
(where ``z = 0``): ``g_z = -mu z / (2 |r|^3)``. The two conditions

    v_z(T) = v_z + g_z T + psi0 L + psi1 J = 0,
    z(T) = z + v_z T + g_z T^2 / 2 + psi0 S + psi1 Q = 0

are linear in ``(psi0, psi1)``: with ``A = -(v_z + g_z T)``, ``B = -(z + v_z T + g_z T^2/2)``
and ``D = L Q - J S``, ``psi0 = (A Q - J B) / D`` and ``psi1 = (L B - S A) / D``
(:func:`yaw_program`). Both approximations (``sin psi ~ psi``, mean gravity) shrink with
what is left to remove, so the 1 Hz re-solve converges through them. Over a flat Earth the
primer vector's out-of-plane part is linear in time (``lambda_v' = -lambda_r``, ``lambda_r``
constant), so where the primer's length changes little a linear yaw has the optimum's shape:
measured on the Falcon-9-like stage (``tests/baselines/test_yaw_law.py``), the law's plane
change costs within 0.7 % of the optimal plane change (0.2418 s of burn against 0.2403 s
from 0.3 deg out of the plane, 0.0559 s against 0.0558 s for a 1.5 deg dog-leg;
:mod:`ascent_gym.baselines.optimal3d`).

**Coupling with the pitch.** The mass law is given the 3-D state reduced to its planar
quantities (altitude ``|r| - R``, radial speed ``v . r/|r|``, horizontal speed ``|r x v| /
|r|``, which is what the environments' cutoff rule measures) and knows nothing of the yaw. The
yaw takes ``1 - cos psi`` of the horizontal thrust (9e-3 at the 7.6 deg a start 0.3 deg out of
the plane asks for; ``tests/baselines/test_yaw_law.py``), which the pitch law's re-solve makes
up. When the mass law switches to terminal guidance (``t_b`` below 10 s), the
caller holds ``thbar`` and flies the last yaw program on: both are open loop to cutoff.

Every function works on floats (``xp=FLOAT``, numpy's kernels for the transcendental
functions, so a float state and an array row give the same bits) or on numpy arrays of rows
(``xp=ARRAY``). Vectors are 3-tuples of components. The inputs are what a flight computer
has: position and velocity, the mass (or the thrust over the sensed acceleration), the nominal
engine and the target orbit and plane; nothing of an episode's dispersions.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, NamedTuple

from ascent_gym.baselines.arithmetic import FLOAT
from ascent_gym.baselines.mass_law import mass_law_update
from ascent_gym.baselines.upfg_solver import Vector, cross, dot, norm, thrust_integrals

#: Below this ``|D| / (L Q)`` the program is degenerate (``T -> 0``): zero yaw.
_DETERMINANT_FLOOR = 1e-12


class PlaneCoordinates(NamedTuple):
    """The state as the two channels see it (SI units).

    ``radius_m``, ``radial_speed_m_s`` and ``horizontal_speed_m_s`` (``|r x v| / |r|``) feed the
    mass law; ``out_of_plane_m`` (``r . n``) and ``out_of_plane_speed_m_s`` (``v . n``) the yaw.
    """

    radius_m: Any
    radial_speed_m_s: Any
    horizontal_speed_m_s: Any
    out_of_plane_m: Any
    out_of_plane_speed_m_s: Any


def plane_coordinates(
    position_m: Vector, velocity_m_s: Vector, normal: Vector, xp: SimpleNamespace = FLOAT
) -> PlaneCoordinates:
    """Planar quantities of a 3-D state and its offsets from the plane of unit ``normal``."""
    radius = norm(position_m, xp)
    return PlaneCoordinates(
        radius,
        dot(position_m, velocity_m_s) / radius,
        norm(cross(position_m, velocity_m_s), xp) / radius,
        dot(position_m, normal),
        dot(velocity_m_s, normal),
    )


def yaw_program(
    out_of_plane_m: Any,
    out_of_plane_speed_m_s: Any,
    radius_m: Any,
    time_to_go_s: Any,
    tau_s: Any,
    exhaust_velocity_m_s: float,
    mu_m3_s2: float,
    xp: SimpleNamespace = FLOAT,
) -> tuple[Any, Any]:
    """``(psi0, psi1)`` of ``psi(s) = psi0 + psi1 s`` that null ``z`` and ``v_z`` after ``T``.

    The closed form of the module docstring; ``tau_s = m / mdot`` (or ``v_e / a_T`` from the
    sensed thrust acceleration). ``T <= 0`` or a vanishing determinant (the burn is over)
    gives zero yaw; ``T`` is kept below ``tau`` (the thrust integrals diverge there).
    """
    ve = exhaust_velocity_m_s
    t_go = xp.minimum(xp.maximum(time_to_go_s, 0.0), tau_s * (1.0 - 1e-12))
    big_l = -ve * xp.log(1.0 - t_go / tau_s)
    _, big_l, big_j, big_s, big_q, _, _ = thrust_integrals(big_l, tau_s, ve, xp)
    z, vz = out_of_plane_m, out_of_plane_speed_m_s
    g_z = -0.5 * mu_m3_s2 * z / (radius_m * radius_m * radius_m)
    a = -(vz + g_z * t_go)
    b = -(z + vz * t_go + 0.5 * g_z * t_go * t_go)
    det = big_l * big_q - big_j * big_s
    ok = xp.abs(det) > _DETERMINANT_FLOOR * xp.abs(big_l * big_q)
    safe = xp.where(ok, det, 1.0)
    psi0 = xp.where(ok, (a * big_q - big_j * b) / safe, 0.0)
    psi1 = xp.where(ok, (big_l * b - big_s * a) / safe, 0.0)
    return psi0, psi1


def thrust_direction(
    position_m: Vector, normal: Vector, pitch_rad: Any, yaw_rad: Any, xp: SimpleNamespace = FLOAT
) -> Vector:
    """Unit thrust vector: ``pitch_rad`` above the local horizontal, ``n . i_F = sin(yaw_rad)``.

    With ``u_r = r / |r|``, ``sin beta = u_r . n``, ``h = unit(n x u_r)`` (horizontal, in the
    plane, downrange for prograde flight) and ``b = u_r x h`` (horizontal, ``b . n = cos
    beta``): ``i_F = sin(pitch) u_r + cos(pitch) (cos(phi) h + sin(phi) b)`` with ``sin phi =
    (sin(yaw) - sin(pitch) sin beta) / (cos(pitch) cos beta)``, clipped to [-1, 1]. So the pitch
    is exactly the mass law's and the out-of-plane thrust exactly the yaw program's, also
    where the vehicle is not yet in the plane (``beta != 0``).
    """
    radius = norm(position_m, xp)
    u_r = (position_m[0] / radius, position_m[1] / radius, position_m[2] / radius)
    h = cross(normal, u_r)
    cos_beta = norm(h, xp)
    h = (h[0] / cos_beta, h[1] / cos_beta, h[2] / cos_beta)
    b = cross(u_r, h)
    sin_beta = dot(u_r, normal)
    sp, cp = xp.sin(pitch_rad), xp.cos(pitch_rad)
    sin_phi = (xp.sin(yaw_rad) - sp * sin_beta) / (cp * cos_beta)
    sin_phi = xp.minimum(1.0, xp.maximum(-1.0, sin_phi))
    cos_phi = xp.sqrt(1.0 - sin_phi * sin_phi)
    ch, cb = cp * cos_phi, cp * sin_phi
    return tuple(sp * u_r[k] + ch * h[k] + cb * b[k] for k in range(3))


class YawLawUpdate(NamedTuple):
    """One inner-loop update: the mass law's ``(t_b, thbar, theta0, theta1)`` and the yaw's.

    Pitch ``thbar + theta0 + theta1 m`` (``m`` the current mass), yaw ``psi0 + psi1 (t -
    t_update)``, both in rad (``theta1`` in rad/kg, ``psi1`` in rad/s).
    """

    t_b: Any
    thbar: Any
    theta0: Any
    theta1: Any
    psi0: Any
    psi1: Any


def yaw_law_update(
    position_m: Vector,
    velocity_m_s: Vector,
    mass_kg: Any,
    mass_flow_kg_s: float,
    exhaust_velocity_m_s: float,
    normal: Vector,
    periapsis_altitude_m: float,
    apoapsis_altitude_m: float,
    body_radius_m: float,
    mu_m3_s2: float,
    xp: SimpleNamespace = FLOAT,
    **mass_law_options: Any,
) -> YawLawUpdate:
    """The mass law on the planar quantities of the state, then the yaw program for its ``t_b``.

    ``mass_law_options`` go to :func:`~ascent_gym.baselines.mass_law.mass_law_update`
    (``gravity_radius``, ``burn_time``, ``quadrature_points``); the engine data are the nominal
    ones. ``dv_h <= 0`` gives ``t_b = 0`` and zero angles, as the mass law does.
    """
    c = plane_coordinates(position_m, velocity_m_s, normal, xp)
    t_b, thbar, theta0, theta1 = mass_law_update(
        mass_kg,
        mass_flow_kg_s,
        exhaust_velocity_m_s,
        c.horizontal_speed_m_s,
        c.radial_speed_m_s,
        c.radius_m - body_radius_m,
        periapsis_altitude_m,
        apoapsis_altitude_m,
        body_radius_m,
        mu_m3_s2,
        xp=xp,
        **mass_law_options,
    )
    psi0, psi1 = yaw_program(
        c.out_of_plane_m,
        c.out_of_plane_speed_m_s,
        c.radius_m,
        t_b,
        mass_kg / mass_flow_kg_s,
        exhaust_velocity_m_s,
        mu_m3_s2,
        xp,
    )
    return YawLawUpdate(t_b, thbar, theta0, theta1, psi0, psi1)
