"""The optimal reference: minimum-time (so minimum-propellant) steering of the planar ascent.

For constant thrust the least propellant is the least burn time. From an initial state
``(r, v_r, v_h, m)`` the problem is: reach ``r = r_p``, ``v_r = 0``, ``v_h = v_p`` (insertion at
the target's periapsis, downrange free) in minimum time, steering the pitch ``theta`` of
constant thrust ``F`` in the exact planar equations of :mod:`ascent_gym.envs.physics.dynamics`.

Indirect method (Pontryagin). With ``H = lambda_r v_r + lambda_vr (a sin theta + v_h^2/r -
mu/r^2) + lambda_vh (a cos theta - v_r v_h / r)`` and ``a = F / (m0 - mdot t)``, the costates
obey ``lambda_dot = -dH/dx`` (the downrange costate is 0: downrange is free) and the pitch lies
along the primer vector ``p = -(lambda_vr, lambda_vh)``: ``(sin theta, cos theta) = p / |p|``.
The costates are scaled so that ``|p(0)| = 1``; the unknowns are the initial pitch (primer
angle), the radial costate ``lambda_r(0)`` and the burn time, solved by shooting
(``scipy.optimize.fsolve``) on the three terminal conditions. For a minimum the multiplier of
the cost, ``lambda_0 = -H(t_f)``, must be positive (a normal extremal along which the
thrust minimises ``H``); :func:`solve_optimal` checks it.

Direct cross-check (:func:`solve_direct`): the pitch piecewise linear on 30 segments, SLSQP on
the node pitches and the burn time with the shared RK4 core, started from the ignition plan.
It agrees with the indirect burn time to well under the 1e-3 s the guidance benchmark
(``experiments/benchmarks/guidance.py``) checks, so the indirect optimum is the reference.

The bilinear tangent law ``tan theta = (a + b t) / (c + d t)`` is optimal only over a flat
Earth (constant gravity, no centrifugal term); :func:`fit_bilinear_tangent` fits it to the
optimum so its distance from the true optimum can be reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve, least_squares, minimize

from ascent_gym.baselines.policy import check_mask, task_of
from ascent_gym.envs.physics.dynamics import PlanarState, propagate_planar
from ascent_gym.envs.task.ignition import plan_ignition, require_ignition_plan
from ascent_gym.envs.task.scenarios import Scenario


@dataclass(frozen=True)
class OptimalSolution:
    """Result of the indirect shooting (SI units, time from the initial state)."""

    initial_pitch_rad: float
    radial_costate: float
    burn_time_s: float
    cost_multiplier: float
    terminal_residual: tuple[float, float, float]
    times_s: np.ndarray
    pitch_rad: np.ndarray
    final_state: tuple[float, float, float, float]

    def pitch_at(self, time_s: float) -> float:
        """The optimal pitch at ``time_s`` (interpolated on the dense solution)."""
        return float(np.interp(time_s, self.times_s, self.pitch_rad))


def _rhs(t: float, y: np.ndarray, thrust: float, mdot: float, m0: float, mu: float) -> list:
    r, vr, vh, lr, lvr, lvh = y
    a = thrust / (m0 - mdot * t)
    norm = math.hypot(lvr, lvh)
    s, c = -lvr / norm, -lvh / norm
    ir = 1.0 / r
    return [
        vr,
        a * s + vh * vh * ir - mu * ir * ir,
        a * c - vr * vh * ir,
        -(lvr * (-vh * vh * ir * ir + 2.0 * mu * ir**3) + lvh * vr * vh * ir * ir),
        -lr + lvh * vh * ir,
        -2.0 * lvr * vh * ir + lvh * vr * ir,
    ]


def _integrate(
    y0: np.ndarray,
    t_f: float,
    thrust: float,
    mdot: float,
    m0: float,
    mu: float,
    dense: bool = False,
):
    return solve_ivp(
        _rhs,
        (0.0, t_f),
        y0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-10,
        args=(thrust, mdot, m0, mu),
        dense_output=dense,
    )


def solve_optimal(
    state: PlanarState,
    thrust_n: float,
    mass_flow_kg_s: float,
    mu_m3_s2: float,
    periapsis_radius_m: float,
    periapsis_speed_m_s: float,
    guess: tuple[float, float, float],
) -> OptimalSolution:
    """Minimum-time steering from ``state`` by indirect shooting.

    Parameters
    ----------
    guess : tuple
        ``(initial pitch [rad], radial costate [1/s], burn time [s])``, e.g. from the mass-law
        guidance's first pitch, pitch rate and burn time (see :func:`guess_from_pitch_rate`).

    Raises
    ------
    RuntimeError
        If the shooting does not meet the terminal conditions (1 mm, 1 um/s scale) or the
        extremal is not a minimum (``lambda_0 <= 0``).
    """
    r0, _, vr0, vh0, m0 = state
    scale = np.array([1.0, 1e-3, 1e-3])

    def final(x: np.ndarray) -> tuple[np.ndarray, object]:
        theta0, lr0, t_f = x
        y0 = np.array([r0, vr0, vh0, lr0, -math.sin(theta0), -math.cos(theta0)])
        return y0, _integrate(y0, t_f, thrust_n, mass_flow_kg_s, m0, mu_m3_s2)

    def residual(x: np.ndarray) -> np.ndarray:
        if x[2] <= 0.0:
            return np.full(3, 1e6)
        _, sol = final(x)
        r, vr, vh = sol.y[:3, -1]
        return np.array([r - periapsis_radius_m, vr, vh - periapsis_speed_m_s]) * scale

    x, _, ier, msg = fsolve(residual, np.asarray(guess, float), full_output=True, xtol=1e-13)
    res = residual(x) / scale
    if ier != 1 and not (abs(res[0]) < 1e-3 and abs(res[1]) < 1e-6 and abs(res[2]) < 1e-6):
        raise RuntimeError(
            f"optimal shooting did not converge ({msg.strip()}); residuals "
            f"r {res[0]:.3g} m, v_r {res[1]:.3g} m/s, v_h {res[2]:.3g} m/s"
        )
    y0, sol = final(x)
    dense = _integrate(y0, x[2], thrust_n, mass_flow_kg_s, m0, mu_m3_s2, dense=True)
    times = np.linspace(0.0, x[2], 2001)
    ys = dense.sol(times)
    pitch = np.arctan2(-ys[4], -ys[5])
    # lambda_0 = -H(t_f): H with the thrust along the primer (a |p| replaces the angle terms).
    r, vr, vh, lr, lvr, lvh = sol.y[:, -1]
    a = thrust_n / (m0 - mass_flow_kg_s * x[2])
    hamiltonian = (
        lr * vr
        + lvr * (vh * vh / r - mu_m3_s2 / r**2)
        + lvh * (-vr * vh / r)
        - a * math.hypot(lvr, lvh)
    )
    multiplier = -hamiltonian
    if not multiplier > 0.0:
        raise RuntimeError(f"the extremal is not a minimum: lambda_0 = {multiplier:.3g} <= 0")
    return OptimalSolution(
        initial_pitch_rad=float(x[0]),
        radial_costate=float(x[1]),
        burn_time_s=float(x[2]),
        cost_multiplier=float(multiplier),
        terminal_residual=tuple(float(v) for v in res),
        times_s=times,
        pitch_rad=pitch,
        final_state=(float(r), float(vr), float(vh), float(m0 - mass_flow_kg_s * x[2])),
    )


def guess_from_pitch_rate(
    pitch_rad: float, pitch_rate_rad_s: float, burn_time_s: float, state: PlanarState
) -> tuple[float, float, float]:
    """Shooting guess from a pitch, its rate and a burn time (e.g. the open-loop plan).

    Near ``t = 0`` the primer turns at ``theta_dot ~ (lambda_r + cos(theta) v_h/r) cos(theta)``
    for ``|p| = 1``, which gives ``lambda_r``.
    """
    r, _, _, vh, _ = state
    c = math.cos(pitch_rad)
    return pitch_rad, pitch_rate_rad_s / c - c * vh / r, burn_time_s


def fit_bilinear_tangent(solution: OptimalSolution) -> tuple[np.ndarray, float]:
    """Fit ``tan theta = (a + b t) / (1 + d t)`` (c = 1 fixes the scale) to the optimum.

    Returns
    -------
    tuple
        ``(a, b, d)`` and the largest pitch difference from the optimum, rad.
    """
    t, theta = solution.times_s, solution.pitch_rad

    def resid(p: np.ndarray) -> np.ndarray:
        return np.arctan2(p[0] + p[1] * t, 1.0 + p[2] * t) - theta

    fit = least_squares(resid, np.array([math.tan(theta[0]), 0.0, 0.0]))
    return fit.x, float(np.max(np.abs(resid(fit.x))))


def optimal_from_plan(scenario: Scenario, state: PlanarState | None = None) -> OptimalSolution:
    """The optimum from ``state`` (default: the nominal ignition state) of an ascent scenario.

    The shooting starts from the ignition plan's pitch, turn rate and burn time, and from a few
    scaled variants of it if that fails (the long, low-thrust Centaur-like burn needs one).

    Raises
    ------
    RuntimeError
        If no starting guess converges to a minimum.
    """
    plan = plan_ignition(scenario)
    start = plan.ignition_state if state is None else state
    engine = scenario.vehicle.engine
    body, target = scenario.body, scenario.target
    base = guess_from_pitch_rate(
        plan.initial_pitch_rad, plan.pitch_rate_rad_s, plan.burn_time_s, start
    )
    errors = []
    for f_pitch, f_costate in ((1.0, 1.0), (1.0, 0.5), (0.8, 1.0), (1.2, 1.0), (1.0, 2.0)):
        guess = (base[0] * f_pitch, base[1] * f_costate, base[2])
        try:
            return solve_optimal(
                start,
                engine.thrust_n,
                engine.mass_flow_kg_s,
                body.mu_m3_s2,
                target.periapsis_radius_m(body),
                target.periapsis_speed_m_s(body),
                guess,
            )
        except RuntimeError as err:
            errors.append(str(err))
    raise RuntimeError(f"no optimal solution for {scenario.name!r}: {errors[-1]}")


class OptimalPlayback:
    """The nominal optimum's pitch program played back open loop, by time since ignition.

    The shooting starts from the ignition plan, so a scenario without one (the targeter fell
    back to igniting at staging) is refused with
    :class:`~ascent_gym.envs.task.ignition.NoIgnitionPlanError`, one line naming the scenario.
    """

    def __init__(self, task: Any, *, batched: bool = False) -> None:
        task = task_of(task)
        require_ignition_plan(task.scenario, "the optimal-open-loop policy")
        self.batched = batched
        self.codec = task.codec
        self.solution = optimal_from_plan(task.scenario)
        self.pitch_limit_rad = task.config.pitch_limit_rad
        self.control_interval_s = task.control_interval_s

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Nothing to forget: the program depends on time only (the mask is still checked)."""
        check_mask(mask)

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The optimal pitch at the interval's mid-point, as an action."""
        t = self.codec.decode(np.atleast_2d(observation)).time_since_ignition_s
        mid = t + 0.5 * self.control_interval_s
        pitch = np.interp(mid, self.solution.times_s, self.solution.pitch_rad)
        action = np.clip(pitch / self.pitch_limit_rad, -1.0, 1.0).astype(np.float32)
        return action.reshape(-1, 1) if self.batched else action.reshape(1)


def solve_direct(
    scenario: Scenario,
    nodes: int = 30,
    chunks: int = 256,
    max_iterations: int = 60,
) -> tuple[float, np.ndarray, np.ndarray]:
    """Direct cross-check of the optimum from the nominal ignition state.

    The pitch is piecewise linear in time on ``nodes`` equal segments of the burn; SLSQP varies
    the node pitches and the burn time to minimise the burn time subject to the three terminal
    conditions, integrating with the shared RK4 core (``chunks`` equal steps, the pitch held at
    each step's mid-point). It starts from the ignition plan, not from the indirect solution.

    Returns
    -------
    tuple
        ``(burn time [s], node times [s], node pitches [rad])``.

    Raises
    ------
    RuntimeError
        If the terminal conditions are not met to 1 mm and 1 mm/s.
    """
    plan = plan_ignition(scenario)
    start = plan.ignition_state
    engine, mu = scenario.vehicle.engine, scenario.body.mu_m3_s2
    rp = scenario.target.periapsis_radius_m(scenario.body)
    vp = scenario.target.periapsis_speed_m_s(scenario.body)
    t_guess = plan.burn_time_s
    tau = np.linspace(0.0, 1.0, nodes + 1)
    mid = (np.arange(chunks) + 0.5) / chunks

    def integrate(x: np.ndarray) -> PlanarState:
        h = x[-1] * t_guess / chunks
        state = start
        for theta in np.interp(mid, tau, x[:-1]):
            state = propagate_planar(
                state,
                h,
                thrust_n=engine.thrust_n,
                mass_flow_kg_s=engine.mass_flow_kg_s,
                dry_mass_kg=0.0,
                cos_pitch=math.cos(theta),
                sin_pitch=math.sin(theta),
                mu_m3_s2=mu,
                substeps=1,
            ).state
        return state

    def terminal(x: np.ndarray) -> np.ndarray:
        s = integrate(x)
        return np.array(
            [
                (s.radius_m - rp) / 1e3,
                s.radial_speed_m_s / 10.0,
                (s.horizontal_speed_m_s - vp) / 10.0,
            ]
        )

    rate = start.horizontal_speed_m_s / start.radius_m
    guess = [plan.open_loop_pitch_rad(t * t_guess, t * t_guess * rate) for t in tau]
    x0 = np.concatenate([guess, [1.0]])
    gradient = np.zeros_like(x0)
    gradient[-1] = 1.0
    # SLSQP tends to stop at its iteration limit with the solution already converged; the
    # terminal conditions decide acceptance.
    result = minimize(
        lambda x: x[-1],
        x0,
        jac=lambda x: gradient,
        method="SLSQP",
        constraints=[{"type": "eq", "fun": terminal}],
        options={"maxiter": max_iterations, "ftol": 1e-13},
    )
    residual = terminal(result.x) * np.array([1e3, 10.0, 10.0])
    if np.max(np.abs(residual)) > 1e-3:
        raise RuntimeError(f"direct method did not meet the terminal conditions: {residual}")
    t_f = float(result.x[-1] * t_guess)
    return t_f, tau * t_f, result.x[:-1]
