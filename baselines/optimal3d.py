"""The optimal reference in 3-D: minimum-time steering into a target orbit and plane.

For constant thrust the least propellant is the least burn time. From a Cartesian state ``(r,
v, m)`` the problem is: reach ``|r| = r_p``, ``r . v = 0``, ``|v| = v_p`` (insertion at the
target's periapsis) and ``r . n = 0``, ``v . n = 0`` (in the plane of unit normal ``n``), with
the downrange position free, in minimum time, steering the direction ``i_F`` of constant
thrust ``F`` in the exact equations of :func:`~ascent_gym.envs.physics.dynamics.rk4_cartesian`
(``r'' = -mu r / |r|^3 + a i_F``, ``a = F / (m0 - mdot t)``). It is the 3-D form of
:mod:`ascent_gym.baselines.optimal`, with the same conventions.

Indirect method (Pontryagin). With ``H = lambda_r . v + lambda_v . (-mu r / |r|^3 + a i_F)``
the costates obey ``lambda_r' = (mu / |r|^3) (lambda_v - 3 (u_r . lambda_v) u_r)`` (``u_r =
r / |r|``) and ``lambda_v' = -lambda_r``, and the thrust lies along the primer vector ``p =
-lambda_v``. The costates are scaled so that ``|p(0)| = 1``, ``p(0)`` given by an initial pitch
and yaw. Downrange is free: the terminal manifold is invariant under rotations about ``n``
(``dr = n x r``, ``dv = n x v``), so transversality asks ``n . (r x lambda_r + v x lambda_v) =
0`` at cutoff. Along an extremal ``r x lambda_r + v x lambda_v`` is constant (its derivative is
``a i_F x lambda_v = 0``, the gravity terms cancel), so the condition holds at ``t = 0``,
where it fixes ``lambda_r``'s component along ``n x r``. The unknowns are then the initial
pitch and yaw of the primer, ``lambda_r``'s radial and cross components and the burn time,
solved by shooting (``scipy.optimize.fsolve``) on the five terminal conditions. As in the
plane, the multiplier of the cost ``lambda_0 = -H(t_f)`` must be positive (a minimum);
:func:`solve_optimal3d` checks it. In the plane (``n`` along ``r x v``) the cross costate and
the yaw stay zero and the problem is :func:`~ascent_gym.baselines.optimal.solve_optimal`'s.

Direct cross-check (:func:`solve_direct3d`): pitch and yaw piecewise linear in time on 20
segments (against the vehicle's own local frame: radial, along-track, orbit normal), SLSQP on
the node angles and the burn time, integrated with the shared RK4 kernel (all the columns of a
finite-difference Jacobian in one array pass), started from the yaw law's first update
(:mod:`ascent_gym.baselines.yaw_law`), not from the indirect solution.

As a policy (:class:`Optimal3DPlayback`, ``optimal-open-loop`` on the 3-D task): the optimum
from the task's nominal ignition state (:func:`optimal3d_for_scenario`), converted to the env's
pitch and yaw along its own trajectory (:func:`local_attitude`) and played back by time.

Measured (``tests/baselines/test_optimal3d.py``, falcon9-leo200 from staging, 51.6 deg plane):
in the plane the 3-D burn time equals the planar optimum's to 2e-11 s; the direct burn times
lie 2.5e-5 to 2.8e-5 s above the indirect, the cost of holding the angles over each of the 256
steps (6.3e-6 s with 512, 1.6e-6 s with 1024; 10 to 40 segments change it by 1e-6 s); a start
0.3 deg out
of the plane costs 0.240 s (69.1 kg) over the in-plane optimum, a 1.5 deg dog-leg 0.056 s
(16.0 kg).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve, minimize

from ascent_gym.baselines.optimal import guess_from_pitch_rate
from ascent_gym.baselines.policy import AttitudePlayback, task_of
from ascent_gym.baselines.yaw_law import yaw_law_update
from ascent_gym.envs.physics.dynamics import PlanarState, rk4_cartesian
from ascent_gym.envs.task.scenarios import Scenario, target_plane_normal
from ascent_gym.envs.task.task3d import draw_episode_start_3d

#: Acceptance of the shooting: terminal errors below these (m, m/s).
POSITION_TOLERANCE_M = 1e-3
SPEED_TOLERANCE_M_S = 1e-6
_SCALE = np.array([1e-3, 1.0, 1.0, 1e-3, 1.0])
#: Finite-difference steps of the shooting's Jacobian: pitch, yaw (rad), costates (1/s), time.
_STEPS = (1e-6, 1e-6, 1e-9, 1e-9, 1e-4)


@dataclass(frozen=True)
class Target3D:
    """Insertion at the periapsis of the target orbit, in the plane of unit ``normal``."""

    periapsis_radius_m: float
    periapsis_speed_m_s: float
    normal: tuple[float, float, float]

    def __post_init__(self) -> None:
        for field in ("periapsis_radius_m", "periapsis_speed_m_s"):
            value = getattr(self, field)
            if not 0.0 < value < math.inf:
                raise ValueError(f"Target3D.{field} = {value!r} must be finite and > 0")
        normal = tuple(float(c) for c in self.normal)
        if len(normal) != 3 or not abs(math.hypot(*normal) - 1.0) < 1e-9:
            raise ValueError(f"Target3D.normal = {self.normal!r} must be a unit 3-vector")
        object.__setattr__(self, "normal", normal)


@dataclass(frozen=True)
class Optimal3DSolution:
    """Result of the indirect shooting (SI units, time from the initial state).

    ``unknowns`` are ``(pitch [rad], yaw [rad], radial costate [1/s], cross costate [1/s],
    burn time [s])``; ``extremal`` the rows ``(r, v, lambda_r, lambda_v)`` and ``directions``
    the unit thrust vectors at ``times_s`` (inertial).
    """

    unknowns: tuple[float, float, float, float, float]
    burn_time_s: float
    cost_multiplier: float
    terminal_residual: tuple[float, float, float, float, float]
    times_s: np.ndarray
    extremal: np.ndarray
    directions: np.ndarray
    final_state: tuple[float, ...]

    def direction_at(self, time_s: float) -> np.ndarray:
        """The optimal unit thrust vector at ``time_s`` (interpolated, renormalised)."""
        d = np.array([np.interp(time_s, self.times_s, self.directions[:, k]) for k in range(3)])
        return d / np.linalg.norm(d)


def _frame(r: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Radial, downrange (``n x u_r``, in the plane) and cross (``u_r x h``) unit vectors."""
    u_r = r / np.linalg.norm(r)
    h = np.cross(n, u_r)
    h /= np.linalg.norm(h)
    return u_r, h, np.cross(u_r, h)


def _rhs(t: float, y: np.ndarray, thrust: float, mdot: float, m0: float, mu: float) -> np.ndarray:
    r, v, lr, lv = y[0:3], y[3:6], y[6:9], y[9:12]
    a = thrust / (m0 - mdot * t)
    radius = math.sqrt(r @ r)
    k = mu / radius**3
    u_r = r / radius
    out = np.empty(12)
    out[0:3] = v
    out[3:6] = -k * r - a * lv / math.sqrt(lv @ lv)
    out[6:9] = k * (lv - 3.0 * (u_r @ lv) * u_r)
    out[9:12] = -lr
    return out


def _integrate(y0: np.ndarray, t_f: float, args: tuple, dense: bool = False):
    return solve_ivp(
        _rhs,
        (0.0, t_f),
        y0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-10,
        args=args,
        dense_output=dense,
    )


def initial_costates(
    position_m: np.ndarray,
    velocity_m_s: np.ndarray,
    normal: np.ndarray,
    pitch_rad: float,
    yaw_rad: float,
    radial_costate: float,
    cross_costate: float,
) -> tuple[np.ndarray, np.ndarray]:
    """``(lambda_r, lambda_v)`` at ``t = 0`` from the shooting unknowns, transversality applied.

    ``-lambda_v`` is the unit primer at ``pitch_rad`` above the horizontal and ``yaw_rad``
    towards the cross direction; ``lambda_r`` has ``radial_costate`` along ``u_r``,
    ``cross_costate`` along the cross direction and, along ``n x u_r``, what makes ``n . (r x
    lambda_r + v x lambda_v) = 0``.
    """
    u_r, h, b = _frame(position_m, normal)
    cp = math.cos(pitch_rad)
    lv = -(math.sin(pitch_rad) * u_r + cp * math.cos(yaw_rad) * h + cp * math.sin(yaw_rad) * b)
    along = -float(normal @ np.cross(velocity_m_s, lv)) / float(
        np.linalg.norm(np.cross(normal, position_m))
    )
    lr = radial_costate * u_r + cross_costate * b + along * h
    return lr, lv


def _residual(state: np.ndarray, target: Target3D) -> np.ndarray:
    r, v = state[0:3], state[3:6]
    radius = math.sqrt(r @ r)
    n = np.asarray(target.normal)
    return np.array(
        [
            radius - target.periapsis_radius_m,
            (r @ v) / radius,
            math.sqrt(v @ v) - target.periapsis_speed_m_s,
            r @ n,
            v @ n,
        ]
    )


def solve_optimal3d(
    state: tuple[float, ...],
    thrust_n: float,
    mass_flow_kg_s: float,
    mu_m3_s2: float,
    target: Target3D,
    guess: tuple[float, float, float, float, float],
) -> Optimal3DSolution:
    """Minimum-time steering from the Cartesian ``state`` ``(x, y, z, vx, vy, vz, m)``.

    Parameters
    ----------
    guess : tuple
        ``(pitch [rad], yaw [rad], radial costate [1/s], cross costate [1/s], burn time [s])``,
        e.g. :func:`guess_from_yaw_law`.

    Raises
    ------
    RuntimeError
        If the shooting does not meet the terminal conditions (:data:`POSITION_TOLERANCE_M`,
        :data:`SPEED_TOLERANCE_M_S`) or the extremal is not a minimum (``lambda_0 <= 0``).
    """
    r0, v0, m0 = np.asarray(state[0:3], float), np.asarray(state[3:6], float), float(state[6])
    n = np.asarray(target.normal, float)
    args = (thrust_n, mass_flow_kg_s, m0, mu_m3_s2)

    def start(x: np.ndarray) -> np.ndarray:
        lr, lv = initial_costates(r0, v0, n, *x[:4])
        return np.concatenate([r0, v0, lr, lv])

    def residual(x: np.ndarray) -> np.ndarray:
        if x[4] <= 0.0:
            return np.full(5, 1e6)
        sol = _integrate(start(x), x[4], args)
        return _residual(sol.y[:, -1], target) * _SCALE

    def jacobian(x: np.ndarray) -> np.ndarray:
        # Absolute steps: the yaw and cross costate are zero in the plane, where fsolve's
        # own steps (relative to |x|) would vanish.
        f = residual(x)
        columns = [(residual(x + h * e) - f) / h for h, e in zip(_STEPS, np.eye(5), strict=True)]
        return np.stack(columns, axis=1)

    x, _, _, msg = fsolve(
        residual, np.asarray(guess, float), fprime=jacobian, full_output=True, xtol=1e-13
    )
    res = residual(x) / _SCALE
    met = np.all(np.abs(res[[0, 3]]) < POSITION_TOLERANCE_M) and np.all(
        np.abs(res[[1, 2, 4]]) < SPEED_TOLERANCE_M_S
    )
    if not met:
        raise RuntimeError(
            f"3-D optimal shooting did not converge ({msg.strip()}); residuals r, v_r, v, "
            f"r.n, v.n: {', '.join(f'{e:.3g}' for e in res)}"
        )
    y0 = start(x)
    dense = _integrate(y0, x[4], args, dense=True)
    times = np.linspace(0.0, x[4], 2001)
    rows = dense.sol(times).T
    lv = rows[:, 9:12]
    directions = -lv / np.linalg.norm(lv, axis=1, keepdims=True)
    y = dense.y[:, -1]
    r, v, lr, lvf = y[0:3], y[3:6], y[6:9], y[9:12]
    a = thrust_n / (m0 - mass_flow_kg_s * x[4])
    gravity = -mu_m3_s2 * r / math.sqrt(r @ r) ** 3
    # lambda_0 = -H(t_f), with the thrust along the primer (a |p| replaces lambda_v . a i_F).
    hamiltonian = lr @ v + lvf @ gravity - a * math.sqrt(lvf @ lvf)
    multiplier = -float(hamiltonian)
    if not multiplier > 0.0:
        raise RuntimeError(f"the extremal is not a minimum: lambda_0 = {multiplier:.3g} <= 0")
    return Optimal3DSolution(
        unknowns=tuple(float(v) for v in x),
        burn_time_s=float(x[4]),
        cost_multiplier=multiplier,
        terminal_residual=tuple(float(e) for e in res),
        times_s=times,
        extremal=rows,
        directions=directions,
        final_state=(*(float(c) for c in y[0:6]), m0 - mass_flow_kg_s * float(x[4])),
    )


def guess_from_yaw_law(
    state: tuple[float, ...],
    mass_flow_kg_s: float,
    exhaust_velocity_m_s: float,
    mu_m3_s2: float,
    body_radius_m: float,
    target: Target3D,
) -> tuple[float, float, float, float, float]:
    """Shooting guess from the yaw law's update at ``state``.

    The pitch, its rate (``-theta1 mdot``) and ``t_b`` give the radial costate as in the plane
    (:func:`~ascent_gym.baselines.optimal.guess_from_pitch_rate`); the yaw program's ``psi0``
    the primer's yaw and ``psi1`` the cross costate (``p' = lambda_r`` with ``|p| ~ 1``).
    """
    r, v, m = state[0:3], state[3:6], float(state[6])
    rp, ra = target.periapsis_radius_m, _apoapsis_radius(target, mu_m3_s2)
    upd = yaw_law_update(
        r,
        v,
        m,
        mass_flow_kg_s,
        exhaust_velocity_m_s,
        target.normal,
        rp - body_radius_m,
        ra - body_radius_m,
        body_radius_m,
        mu_m3_s2,
    )
    pitch = upd.thbar + upd.theta0 + upd.theta1 * m
    radius = math.sqrt(sum(c * c for c in r))
    vr = sum(r[k] * v[k] for k in range(3)) / radius
    vh = math.sqrt(max(sum(c * c for c in v) - vr * vr, 0.0))
    planar = PlanarState(radius, 0.0, vr, vh, m)
    _, lr, t_b = guess_from_pitch_rate(pitch, -upd.theta1 * mass_flow_kg_s, upd.t_b, planar)
    return pitch, float(upd.psi0), lr, float(upd.psi1), t_b


def _interpolation_matrix(nodes: int, chunks: int) -> np.ndarray:
    """``(chunks, nodes + 1)`` weights of the piecewise-linear law at each step's mid-point."""
    tau = np.linspace(0.0, 1.0, nodes + 1)
    mid = (np.arange(chunks) + 0.5) / chunks
    return np.stack([np.interp(mid, tau, np.eye(nodes + 1)[j]) for j in range(nodes + 1)], axis=1)


def solve_direct3d(
    state: tuple[float, ...],
    thrust_n: float,
    mass_flow_kg_s: float,
    exhaust_velocity_m_s: float,
    mu_m3_s2: float,
    body_radius_m: float,
    target: Target3D,
    nodes: int = 20,
    chunks: int = 256,
    max_iterations: int = 80,
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Direct cross-check of the 3-D optimum from ``state``.

    Pitch and yaw (against the local radial, along-track and orbit-normal axes, which
    :func:`~ascent_gym.envs.physics.dynamics.rk4_cartesian` builds at every stage) are piecewise
    linear in time on ``nodes`` equal segments; SLSQP minimises the burn time subject to the
    five terminal conditions, with ``chunks`` equal RK4 steps, the angles held at each step's
    mid-point. Its starting point is the yaw law's first update (pitch linear in mass, yaw
    linear in time, ``t_b``).

    Returns
    -------
    tuple
        ``(burn time [s], node times [s], node pitches [rad], node yaws [rad])``.

    Raises
    ------
    RuntimeError
        If the terminal conditions are not met to 1 mm and 1 mm/s.
    """
    m0 = float(state[6])
    weights = _interpolation_matrix(nodes, chunks)
    k = nodes + 1
    upd = yaw_law_update(
        state[0:3],
        state[3:6],
        m0,
        mass_flow_kg_s,
        exhaust_velocity_m_s,
        target.normal,
        target.periapsis_radius_m - body_radius_m,
        _apoapsis_radius(target, mu_m3_s2) - body_radius_m,
        body_radius_m,
        mu_m3_s2,
    )
    t_guess = float(upd.t_b)
    tau = np.linspace(0.0, 1.0, k) * t_guess
    pitch0 = upd.thbar + upd.theta0 + upd.theta1 * (m0 - mass_flow_kg_s * tau)
    yaw0 = upd.psi0 + upd.psi1 * tau
    n = np.asarray(target.normal)

    def terminal(x: np.ndarray) -> np.ndarray:
        """Scaled terminal errors for the rows of ``x`` (``(rows, 2 k + 1)``)."""
        x = np.atleast_2d(x)
        pitch = x[:, :k] @ weights.T
        yaw = x[:, k : 2 * k] @ weights.T
        h = x[:, -1] * t_guess / chunks
        s = [np.full(x.shape[0], float(c)) for c in state]
        for j in range(chunks):
            cp = np.cos(pitch[:, j])
            s = rk4_cartesian(
                *s,
                h,
                thrust_n,
                mass_flow_kg_s,
                np.sin(pitch[:, j]),
                cp * np.cos(yaw[:, j]),
                cp * np.sin(yaw[:, j]),
                True,
                mu_m3_s2,
                np.sqrt,
            )
        r, v = np.stack(s[0:3]), np.stack(s[3:6])
        radius = np.sqrt(np.sum(r * r, axis=0))
        out = np.stack(
            [
                (radius - target.periapsis_radius_m) / 1e3,
                np.sum(r * v, axis=0) / radius / 10.0,
                (np.sqrt(np.sum(v * v, axis=0)) - target.periapsis_speed_m_s) / 10.0,
                (n @ r) / 1e3,
                (n @ v) / 10.0,
            ],
            axis=1,
        )
        return out

    step = 1e-7

    def jacobian(x: np.ndarray) -> np.ndarray:
        rows = np.vstack([x, x + step * np.eye(x.size)])
        f = terminal(rows)
        return ((f[1:] - f[0]) / step).T

    x0 = np.concatenate([pitch0, yaw0, [1.0]])
    gradient = np.zeros_like(x0)
    gradient[-1] = 1.0
    result = minimize(
        lambda x: x[-1],
        x0,
        jac=lambda x: gradient,
        method="SLSQP",
        constraints=[{"type": "eq", "fun": lambda x: terminal(x)[0], "jac": jacobian}],
        options={"maxiter": max_iterations, "ftol": 1e-14},
    )
    residual = terminal(result.x)[0] * np.array([1e3, 10.0, 10.0, 1e3, 10.0])
    if np.max(np.abs(residual)) > 1e-3:
        raise RuntimeError(f"direct method did not meet the terminal conditions: {residual}")
    t_f = float(result.x[-1] * t_guess)
    return t_f, np.linspace(0.0, t_f, k), result.x[:k], result.x[k : 2 * k]


def _apoapsis_radius(target: Target3D, mu_m3_s2: float) -> float:
    """The apoapsis radius of the orbit with this periapsis radius and speed (vis-viva)."""
    rp, vp = target.periapsis_radius_m, target.periapsis_speed_m_s
    return rp / (2.0 * mu_m3_s2 / (rp * vp * vp) - 1.0)


def target_of(scenario: Scenario) -> Target3D:
    """The 3-D task's target of ``scenario``: its periapsis and its plane."""
    body, target = scenario.body, scenario.target
    return Target3D(
        target.periapsis_radius_m(body),
        target.periapsis_speed_m_s(body),
        target_plane_normal(target),
    )


@lru_cache(maxsize=16)
def optimal3d_for_scenario(scenario: Scenario) -> Optimal3DSolution:
    """The 3-D optimum from the nominal ignition state of ``scenario`` (cached per scenario).

    The nominal ignition state is the 3-D task's undispersed start
    (:func:`~ascent_gym.envs.task.task3d.draw_episode_start_3d`); the nominal engine steers.
    The shooting starts from the yaw law's guess (:func:`guess_from_yaw_law`), then from a few
    scaled variants of its pitch and costates if that fails.

    Raises
    ------
    RuntimeError
        If no starting guess converges to a minimum.
    """
    state = tuple(float(c) for c in draw_episode_start_3d(scenario, None).state)
    engine, body = scenario.vehicle.engine, scenario.body
    target = target_of(scenario)
    base = guess_from_yaw_law(
        state,
        engine.mass_flow_kg_s,
        engine.exhaust_velocity_m_s,
        body.mu_m3_s2,
        body.radius_m,
        target,
    )
    errors = []
    for f_pitch, f_costate in ((1.0, 1.0), (1.0, 0.5), (0.8, 1.0), (1.2, 1.0), (1.0, 2.0)):
        pitch, yaw, radial, cross, t_b = base
        guess = (pitch * f_pitch, yaw, radial * f_costate, cross * f_costate, t_b)
        try:
            return solve_optimal3d(
                state, engine.thrust_n, engine.mass_flow_kg_s, body.mu_m3_s2, target, guess
            )
        except RuntimeError as err:
            errors.append(str(err))
    raise RuntimeError(f"no 3-D optimal solution for {scenario.name!r}: {errors[-1]}")


def local_attitude(solution: Optimal3DSolution) -> tuple[np.ndarray, np.ndarray]:
    """The optimum's thrust as the 3-D env's ``(pitch, yaw)`` at ``solution.times_s`` (rad).

    Pitch above the local horizontal and yaw out of the current orbit plane (towards ``h = r
    x v``), in the local frame of the optimal trajectory itself, which is the attitude the env
    holds (:mod:`ascent_gym.envs.task.task3d`).
    """
    r, v = solution.extremal[:, 0:3], solution.extremal[:, 3:6]
    d = solution.directions
    r_hat = r / np.linalg.norm(r, axis=1, keepdims=True)
    h = np.cross(r, v)
    h_hat = h / np.linalg.norm(h, axis=1, keepdims=True)
    along = np.cross(h_hat, r_hat)
    up = np.sum(d * r_hat, axis=1)
    fore = np.sum(d * along, axis=1)
    side = np.sum(d * h_hat, axis=1)
    return np.arctan2(up, np.hypot(fore, side)), np.arctan2(side, fore)


class Optimal3DPlayback(AttitudePlayback):
    """The nominal 3-D optimum played back open loop, by time since ignition, pitch and yaw.

    The optimum (:func:`optimal3d_for_scenario`) is converted once to the env's attitude along
    its own trajectory (:func:`local_attitude`) and played back by time
    (:class:`~ascent_gym.baselines.policy.AttitudePlayback`). Optimal undispersed; under
    dispersions nothing closes the loop.

    Raises
    ------
    ValueError
        On the planar task (:class:`~ascent_gym.baselines.optimal.OptimalPlayback` flies it).
    """

    def __init__(self, task: Any, *, batched: bool = False) -> None:
        task = task_of(task)
        if not hasattr(task.codec, "target_normal"):
            raise ValueError("Optimal3DPlayback flies the 3-D task; OptimalPlayback the planar one")
        self.solution = optimal3d_for_scenario(task.scenario)
        pitch, yaw = local_attitude(self.solution)
        super().__init__(task, self.solution.times_s, pitch, yaw, batched=batched)
