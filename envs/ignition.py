"""Initial conditions of an ascent episode: where the burn starts, and what is dispersed.

For an ascent scenario the vehicle coasts from its staging state before the upper-stage
ignition. :func:`plan_ignition` asks the finite-burn targeter (:mod:`ascent_gym.envs.targeting`)
for the ignition time on that coast arc and the initial thrust attitude of an open-loop burn to
the target orbit, cut off by the scenario's rule, with the least burn time. It is computed once
per scenario and cached.

A burn at a fixed inertial attitude (the report's option (iii)) cannot reach the target from
the Falcon-9- and Centaur-like staging states: their steering loss exceeds the propellant margin
(measured: the iteration ends far from the orbit from every guess). The plan therefore uses the
report's option (iv), an attitude that turns at a constant rate about the orbit normal; the
S-IVB-like case solves with either.

:func:`episode_start` is what an environment's ``reset`` calls: scenario and generator in, the
state at ignition, the engine of this episode and the plan out. With a generator it draws one
sample of the scenario's dispersions (:mod:`ascent_gym.envs.dispersions`): the staging state
error, then the coast to the planned ignition time, and the thrust and pointing errors.

The ascent is planar: the dispersed 3-D ignition state is reduced to ``(r, v_r, v_h = |h|/r)``
(cross-track errors only tilt the plane), and a yaw pointing error leaves the in-plane thrust
``F cos(yaw)`` with the full mass flow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ascent_gym.envs.dispersions import (
    DispersionSample,
    EngineErrors,
    apply_state_offset,
    draw,
)
from ascent_gym.envs.dynamics import PlanarState
from ascent_gym.envs.orbits import kepler_propagate
from ascent_gym.envs.scenarios import Scenario
from ascent_gym.envs.targeting import (
    Burn,
    Constraint,
    MinmaxSettings,
    TargetingProblem,
    TargetingResult,
    solve,
)

#: Latest ignition considered after the staging state, s.
MAX_COAST_S = 600.0
#: Step scales of the ascent iteration: t0 may move tens of seconds per step here.
ASCENT_SETTINGS = MinmaxSettings(step_scales=(20.0, 0.1, 0.1, 1e-3), max_function_evaluations=150)
# Starting guesses (pitch from the velocity vector [rad], inertial pitch rate [rad/s]), tried in
# order; the first three converge on the presets (measured), the rest widen the net for user
# scenarios. A failing guess costs at most ASCENT_SETTINGS.max_function_evaluations.
_GUESSES = (
    (0.2, -1.5e-3),
    (0.4, -1.5e-3),
    (0.6, -2e-3),
    *((p, q) for p in (0.0, 0.3, 0.5, 0.8, -0.1) for q in (-1e-3, -2e-3, -3e-3, -5e-4)),
)


@dataclass(frozen=True)
class IgnitionPlan:
    """The targeted open-loop burn of an ascent scenario.

    Attributes
    ----------
    ignition_time_s : float
        Coast time from the staging state to ignition.
    ignition_state : PlanarState
        Nominal planar state at ignition (downrange 0).
    initial_pitch_rad : float
        Thrust pitch above the local horizontal at ignition.
    pitch_rate_rad_s : float
        Inertial turn rate of the thrust vector (positive pitches up).
    burn_time_s : float
        Nominal burn duration to cutoff.
    problem : TargetingProblem
        The problem solved (3-D).
    result : TargetingResult
        The converged targeter output.
    """

    ignition_time_s: float
    ignition_state: PlanarState
    initial_pitch_rad: float
    pitch_rate_rad_s: float
    burn_time_s: float
    problem: TargetingProblem
    result: TargetingResult

    def open_loop_pitch_rad(self, time_since_ignition_s: float, downrange_rad: float) -> float:
        """Pitch above the local horizontal of the planned attitude.

        The planned thrust vector turns at ``pitch_rate`` in inertial space; measured from the
        local horizontal it also gains the downrange angle travelled since ignition.
        """
        return (
            self.initial_pitch_rad + self.pitch_rate_rad_s * time_since_ignition_s + downrange_rad
        )


@dataclass(frozen=True)
class EpisodeStart:
    """Everything an episode needs at ignition (SI units)."""

    state: PlanarState
    thrust_n: float
    mass_flow_kg_s: float
    exhaust_velocity_m_s: float
    pointing_error_rad: float
    yaw_error_rad: float
    ignition_time_s: float
    plan: IgnitionPlan
    sample: DispersionSample | None


def _planar(r: np.ndarray, v: np.ndarray, mass: float) -> PlanarState:
    rn = float(np.linalg.norm(r))
    return PlanarState(rn, 0.0, float(r @ v) / rn, float(np.linalg.norm(np.cross(r, v))) / rn, mass)


def ascent_problem(scenario: Scenario, pitch_guess: float, rate_guess: float) -> TargetingProblem:
    """The targeting problem behind :func:`plan_ignition`."""
    body, vehicle, target = scenario.body, scenario.vehicle, scenario.target
    rp = target.periapsis_radius_m(body)
    return TargetingProblem(
        mu_m3_s2=body.mu_m3_s2,
        coast_state=scenario.initial_cartesian_state(),
        burn=Burn(
            vehicle.engine.thrust_n,
            vehicle.engine.mass_flow_kg_s,
            cutoff=scenario.cutoff_rule,
            max_duration_s=vehicle.burn_time_s,
        ),
        # Burnout at r_p with v_r = 0: with any of the cutoff rules (which fix v_h, the energy
        # or the angular momentum at the target's) this is insertion into the target orbit,
        # and unlike (r_p, a) it stays smooth for circular targets, where r_p = a (1 - |e|)
        # has a kink at e = 0 that stalls the energy and angular-momentum rules.
        constraints=(
            Constraint("radius_m", rp),
            Constraint("radial_speed_m_s", 0.0),
            Constraint("min_burn_duration"),
        ),
        ignition_guess_s=0.0,
        pitch_guess_rad=pitch_guess,
        pitch_rate_guess_rad_s=rate_guess,
        free=("ignition_time", "pitch", "pitch_rate"),
        ignition_bounds_s=(0.0, MAX_COAST_S),
        rk4_step_s=scenario.control_interval_s,
        min_radius_m=body.radius_m,
    )


def is_ascent(scenario: Scenario) -> bool:
    """Whether the burn accelerates the vehicle to the target (as the cutoff rules assume)."""
    return scenario.target.periapsis_speed_m_s(scenario.body) > scenario.initial_state.speed_m_s


@lru_cache(maxsize=64)
def plan_ignition(scenario: Scenario) -> IgnitionPlan:
    """Target the open-loop burn of ``scenario`` (cached per scenario).

    Raises
    ------
    ValueError
        If the scenario is not an ascent (e.g. the lunar insertion preset).
    RuntimeError
        If no starting guess converges (the message names the best residuals).
    """
    if not is_ascent(scenario):
        raise ValueError(
            f"scenario {scenario.name!r} is not an ascent (its target speed is below its "
            "initial speed); it is a targeting example, not an episode start"
        )
    best: TargetingResult | None = None
    for pitch_guess, rate_guess in _GUESSES:
        problem = ascent_problem(scenario, pitch_guess, rate_guess)
        result = solve(problem, ASCENT_SETTINGS)
        if result.converged:
            ign = result.flown.ignition_state
            r, v = np.array(ign[:3]), np.array(ign[3:6])
            state = _planar(r, v, ign[6])
            gamma = math.atan2(state.radial_speed_m_s, state.horizontal_speed_m_s)
            return IgnitionPlan(
                ignition_time_s=result.ignition_time_s,
                ignition_state=state,
                initial_pitch_rad=gamma + result.pitch_rad,
                pitch_rate_rad_s=result.pitch_rate_rad_s,
                burn_time_s=result.flown.burn_duration_s,
                problem=problem,
                result=result,
            )
        if best is None or result.performance_index < best.performance_index:
            best = result
    assert best is not None
    best.require_converged()
    raise AssertionError("unreachable")  # pragma: no cover


def episode_start(scenario: Scenario, rng: np.random.Generator | None = None) -> EpisodeStart:
    """Initial state at ignition, engine and plan of one episode.

    ``rng=None`` gives the nominal (undispersed) start; otherwise one dispersion sample is drawn
    from ``rng`` (nine standard normals, see :func:`ascent_gym.envs.dispersions.draw`).
    """
    plan = plan_ignition(scenario)
    engine = scenario.vehicle.engine
    if rng is None:
        sample = None
        errors = EngineErrors()
        state = plan.ignition_state
    else:
        sample = draw(scenario.dispersions, rng)
        errors = sample.engine
        coast = apply_state_offset(scenario.initial_cartesian_state(), sample.state_offset)
        r, v = kepler_propagate(
            np.array(coast[:3]), np.array(coast[3:6]), plan.ignition_time_s, scenario.body.mu_m3_s2
        )
        state = _planar(r, v, coast[6])
    thrust = engine.thrust_n * errors.thrust_factor
    mdot = engine.mass_flow_kg_s * errors.thrust_factor
    return EpisodeStart(
        state=state,
        thrust_n=thrust * math.cos(errors.yaw_error_rad),
        mass_flow_kg_s=mdot,
        exhaust_velocity_m_s=thrust / mdot,
        pointing_error_rad=errors.pitch_error_rad,
        yaw_error_rad=errors.yaw_error_rad,
        ignition_time_s=plan.ignition_time_s,
        plan=plan,
        sample=sample,
    )
