"""A targeted linear pitch program: the simplest steering that reaches the target orbit.

``theta(t) = theta_0 + theta_dot t`` (pitch above the local horizontal), held over each control
interval at the interval's mid-point, flown until the scenario's cutoff rule. The two parameters
are found by Newton shooting (``scipy.optimize.fsolve``) on the two conditions the mass-law document
imposes at burn end besides the cutoff speed: ``r = R + h_pe`` and ``v_r = 0``. It is the nominal
reference of the foundation (feasibility of every preset, the quick-start demo) until the
mass-law guidance and the finite-burn targeter take over.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import fsolve

from ascent_gym.envs.physics.dynamics import (
    DEFAULT_SUBSTEPS,
    EVENT_NAMES,
    EVENT_NONE,
    PlanarState,
    propagate_planar,
)
from ascent_gym.envs.task.scenarios import Scenario

_MAX_FLIGHT_S = 20_000.0


@dataclass(frozen=True)
class LinearPitchProgram:
    """Pitch ``theta_0 + theta_dot t`` above the local horizontal, t from ignition."""

    initial_pitch_rad: float
    pitch_rate_rad_s: float

    def pitch_rad(self, time_s: float) -> float:
        """Commanded pitch at ``time_s`` after ignition, rad."""
        return self.initial_pitch_rad + self.pitch_rate_rad_s * time_s


@dataclass(frozen=True)
class Flight:
    """Result of flying a pitch program from ignition to the end of the burn.

    ``samples`` holds ``(t, state, pitch)`` at every control-interval boundary (the last one at
    the event), so it is empty unless recording was asked for.
    """

    final_state: PlanarState
    burn_time_s: float
    termination: str
    samples: tuple[tuple[float, PlanarState, float], ...]


def fly_pitch_program(
    scenario: Scenario,
    program: LinearPitchProgram,
    *,
    record: bool = False,
    substeps: int = DEFAULT_SUBSTEPS,
) -> Flight:
    """Fly ``program`` on the planar core from the scenario's initial state, igniting at once.

    The flight ends at the cutoff, at propellant exhaustion, or when the vehicle falls below
    the surface (``"reentry"``).
    """
    body, vehicle = scenario.body, scenario.vehicle
    engine = vehicle.engine
    cutoff = scenario.cutoff_rule
    dt = scenario.control_interval_s
    state = scenario.initial_planar_state()
    t = 0.0
    samples: list[tuple[float, PlanarState, float]] = []
    while t < _MAX_FLIGHT_S:
        pitch = program.pitch_rad(t + 0.5 * dt)
        if record:
            samples.append((t, state, pitch))
        res = propagate_planar(
            state,
            dt,
            thrust_n=engine.thrust_n,
            mass_flow_kg_s=engine.mass_flow_kg_s,
            dry_mass_kg=vehicle.dry_mass_kg,
            cos_pitch=math.cos(pitch),
            sin_pitch=math.sin(pitch),
            mu_m3_s2=body.mu_m3_s2,
            substeps=substeps,
            cutoff=cutoff,
        )
        state, t = res.state, t + res.elapsed_s
        if res.event != EVENT_NONE or state.radius_m < body.radius_m:
            termination = EVENT_NAMES[res.event] if res.event != EVENT_NONE else "reentry"
            if record:
                samples.append((t, state, pitch))
            return Flight(state, t, termination, tuple(samples))
    raise RuntimeError(f"flight did not end within {_MAX_FLIGHT_S} s")


def target_linear_pitch(
    scenario: Scenario, initial_guess: tuple[float, float] | None = None
) -> LinearPitchProgram:
    """Solve the two pitch-program parameters that insert at the target periapsis.

    Raises
    ------
    RuntimeError
        If no starting guess converges to a cutoff with ``|r - r_p| < 1 m`` and
        ``|v_r| < 1 mm/s``; the message gives the best residuals.
    """
    rp = scenario.target.periapsis_radius_m(scenario.body)
    scales = np.array([1e3, 10.0])

    def residuals(p: np.ndarray) -> np.ndarray:
        flight = fly_pitch_program(scenario, LinearPitchProgram(p[0], p[1] * 1e-3))
        s = flight.final_state
        penalty = 0.0 if flight.termination == "cutoff" else 1e3
        return np.array([s.radius_m - rp, s.radial_speed_m_s]) / scales + penalty

    guesses = [initial_guess] if initial_guess else []
    guesses += [(a, b) for a in (0.3, 0.6, 0.0, 0.9) for b in (-1.0, -0.3, 0.0, -2.0)]
    best: tuple[float, np.ndarray] | None = None
    for guess in guesses:
        sol, _, _, _ = fsolve(residuals, np.asarray(guess, float), full_output=True, xtol=1e-12)
        res = residuals(sol) * scales
        if abs(res[0]) < 1.0 and abs(res[1]) < 1e-3:
            return LinearPitchProgram(float(sol[0]), float(sol[1]) * 1e-3)
        norm = float(np.hypot(*(res / scales)))
        if best is None or norm < best[0]:
            best = (norm, res)
    assert best is not None
    raise RuntimeError(
        f"linear pitch program for {scenario.name!r} did not converge: best residuals "
        f"r - r_p = {best[1][0]:.3g} m, v_r = {best[1][1]:.3g} m/s"
    )
