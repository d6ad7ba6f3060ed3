"""The flight of one burn: exact Kepler coast to ignition, then the integrated burn.

The equations of motion are NASA TM-X-66180's nonlinear point-mass equations, integrated through
the burn by the shared dynamics core (fixed-step RK4,
:func:`ascent_gym.envs.physics.dynamics.propagate_cartesian`) or, selectable, by scipy's DOP853
with tight tolerances (the report's variable-step option). The coast to ignition is the exact
Kepler solution (:func:`ascent_gym.envs.physics.orbits.kepler_propagate`), which the report's
integrator approximates. The thrust direction is fixed in inertial space for the whole burn, or
turns at a constant pitch rate about the ignition orbit's normal (the report's option (iv)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.integrate import solve_ivp

from ascent_gym.envs.physics.dynamics import (
    EVENT_CUTOFF,
    EVENT_NONE,
    CartesianState,
    Cutoff,
    cartesian_derivative,
    propagate_cartesian,
)
from ascent_gym.envs.physics.orbits import ClassicalElements, kepler_propagate, state_to_elements
from ascent_gym.envs.targeting.attitude import attitude_frame, direction_in_frame
from ascent_gym.envs.targeting.problem import TargetingProblem


@dataclass(frozen=True)
class IntegratedBurn:
    """One trajectory integration: coast to ``t0``, burn, achieved orbit."""

    ignition_state: CartesianState
    direction: np.ndarray = field(compare=False)
    pitch_rate_rad_s: float
    final_state: CartesianState
    burn_duration_s: float
    elements: ClassicalElements | None
    feasible: bool
    reason: str = ""


def _burn_chunks(problem: TargetingProblem) -> tuple[float, int]:
    """Step length and count of a fixed-duration burn."""
    duration = problem.burn.duration_s
    assert duration is not None
    n = max(1, math.ceil(duration / problem.rk4_step_s))
    return duration / n, n


def _propagate_burn(
    problem: TargetingProblem,
    start: CartesianState,
    frame: tuple[np.ndarray, ...],
    pitch: float,
    yaw: float,
    pitch_rate: float,
) -> tuple[CartesianState, float, str]:
    """Integrate the burn; return final state, burn duration and '' or a failure reason.

    With a pitch rate the direction is held over each step at its mid-step value (the zero-order
    hold the environment applies to its actions); without one it is constant, as in the report.
    """
    burn, mu = problem.burn, problem.mu_m3_s2

    def direction_at(t: float) -> np.ndarray:
        return direction_in_frame(frame, pitch + pitch_rate * t, yaw)

    if burn.duration_s is not None:
        h, n = _burn_chunks(problem)
        if pitch_rate == 0.0:
            return (
                _burn_segment(problem, start, burn.duration_s, n, direction_at(0.0)),
                burn.duration_s,
                "",
            )
        state = start
        for k in range(n):
            state = _burn_segment(problem, state, h, 1, direction_at((k + 0.5) * h))
        return state, burn.duration_s, ""
    state, elapsed = start, 0.0
    dt = problem.rk4_step_s
    common = dict(
        thrust_n=burn.thrust_n,
        mass_flow_kg_s=burn.mass_flow_kg_s,
        dry_mass_kg=0.0,
        local_frame=False,
        mu_m3_s2=mu,
        substeps=1,
        cutoff=burn.cutoff,
    )
    # The vehicle's whole mass bounds any burn: never integrate to (or past) zero mass.
    limit = min(burn.max_duration_s, 0.999 * start[6] / burn.mass_flow_kg_s)
    while elapsed < limit:
        step = min(dt, limit - elapsed)
        d = direction_at(elapsed + 0.5 * step)
        if problem.integrator == "dop853":
            seg = _dop853_segment(problem, state, step, d, burn.cutoff)
            state, used, hit = seg
        else:
            res = propagate_cartesian(
                state, step, direction=(float(d[0]), float(d[1]), float(d[2])), **common
            )
            state, used, hit = res.state, res.elapsed_s, res.event == EVENT_CUTOFF
            assert hit or res.event == EVENT_NONE
        elapsed += used
        if hit:
            return state, elapsed, ""
        if math.hypot(*state[:3]) < problem.min_radius_m:
            return state, elapsed, "trajectory falls below the surface"
    return state, elapsed, "cutoff rule not met within the available propellant"


def _burn_segment(
    problem: TargetingProblem, state: CartesianState, duration: float, n: int, direction: np.ndarray
) -> CartesianState:
    """Fixed-direction burn of ``duration`` in ``n`` RK4 steps (or one DOP853 solve)."""
    if problem.integrator == "dop853":
        return _dop853_segment(problem, state, duration, direction, None)[0]
    burn = problem.burn
    res = propagate_cartesian(
        state,
        duration,
        thrust_n=burn.thrust_n,
        mass_flow_kg_s=burn.mass_flow_kg_s,
        dry_mass_kg=0.0,
        direction=(float(direction[0]), float(direction[1]), float(direction[2])),
        local_frame=False,
        mu_m3_s2=problem.mu_m3_s2,
        substeps=n,
    )
    return res.state


def _dop853_segment(
    problem: TargetingProblem,
    state: CartesianState,
    duration: float,
    direction: np.ndarray,
    cutoff: Cutoff | None,
) -> tuple[CartesianState, float, bool]:
    """DOP853 (rtol 1e-12) over one fixed-direction segment, stopping at ``cutoff`` if given."""
    burn, mu = problem.burn, problem.mu_m3_s2
    events = None
    if cutoff is not None:

        def hit(t: float, y: np.ndarray, *a: object) -> float:
            return cutoff.cartesian_value(*y[:6], mu, math.sqrt)

        hit.terminal = True  # type: ignore[attr-defined]
        hit.direction = 1.0  # type: ignore[attr-defined]
        events = [hit]
    sol = solve_ivp(
        cartesian_derivative,
        (0.0, duration),
        np.asarray(state, float),
        method="DOP853",
        rtol=1e-12,
        atol=1e-9,
        events=events,
        args=(burn.thrust_n, burn.mass_flow_kg_s, direction, mu),
    )
    if not sol.success:
        raise RuntimeError(f"DOP853 failed: {sol.message}")
    if cutoff is not None and sol.t_events[0].size:
        return CartesianState(*sol.y_events[0][0]), float(sol.t_events[0][0]), True
    return CartesianState(*sol.y[:, -1]), float(sol.t[-1]), False


def integrate_burn(
    problem: TargetingProblem,
    controls: np.ndarray,
    *,
    coast_state: CartesianState | None = None,
    frame: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    thrust_factor: float = 1.0,
    pointing_error_rad: tuple[float, float] = (0.0, 0.0),
) -> IntegratedBurn:
    """Coast to ``t0`` (exact Kepler), burn with the planned attitude, return the outcome.

    The trajectory fails where it passes below ``problem.min_radius_m`` (the surface): the
    targeter plans one burn, so it needs only a physical bound, not the episode's re-entry rule
    (:func:`ascent_gym.envs.task.episode.ends`, the altitude floor), which ends an episode a
    policy flies. The keyword arguments integrate a dispersed sample with a nominal plan (Monte
    Carlo mode): another coast state; the attitude frame of the *nominal* ignition state, so the
    commanded inertial direction is the plan's and not re-derived from the dispersed state; a thrust
    factor (mass flow scales with it); and pitch/yaw pointing errors added to the commanded angles.
    """
    t0, pitch, yaw, pitch_rate = (float(c) for c in controls)
    s0 = problem.coast_state if coast_state is None else coast_state
    r, v = kepler_propagate(np.array(s0[:3]), np.array(s0[3:6]), t0, problem.mu_m3_s2)
    ignition = CartesianState(*r, *v, s0[6])
    if frame is None:
        frame = attitude_frame(r, v)
    pitch += pointing_error_rad[0]
    yaw += pointing_error_rad[1]
    direction = direction_in_frame(frame, pitch, yaw)
    if thrust_factor != 1.0:
        burn = problem.burn
        problem = replace(
            problem,
            burn=replace(
                burn,
                thrust_n=burn.thrust_n * thrust_factor,
                mass_flow_kg_s=burn.mass_flow_kg_s * thrust_factor,
                # The propellant load, not the nominal burn time, limits a cutoff-rule burn.
                max_duration_s=burn.max_duration_s / thrust_factor,
            ),
        )
    try:
        final, duration, reason = _propagate_burn(problem, ignition, frame, pitch, yaw, pitch_rate)
    except (RuntimeError, ValueError, ArithmeticError) as err:
        final, duration, reason = ignition, 0.0, f"integration failed: {err}"
    rf, vf = np.array(final[:3]), np.array(final[3:6])
    if not reason and float(np.linalg.norm(rf)) < problem.min_radius_m:
        reason = "trajectory ends below the surface"
    elements = None
    if not reason:
        try:
            elements = state_to_elements(rf, vf, problem.mu_m3_s2)
        except ValueError as err:
            reason = f"final state has no orbit elements: {err}"
    return IntegratedBurn(
        ignition, direction, pitch_rate, final, duration, elements, not reason, reason
    )
