"""What a finite-burn targeting problem is: the burn, the controls, the settings, the outcome.

The control parameters are ``y = (t0, pitch, yaw, pitch rate)`` (:data:`CONTROL_NAMES`). NASA
TM-X-66180 iterates on the three direction cosines ``E1, E2, E3`` and ``t0``; we keep the unit
norm by construction, with the two angles of the report's Figure II measured in the coast orbit's
frame at ignition (:mod:`ascent_gym.envs.targeting.attitude`). A subset may be held fixed
(``TargetingProblem.free``), e.g. yaw for a planar ascent. The burn is integrated by fixed-step
RK4 or by DOP853 (:data:`INTEGRATORS`, :mod:`ascent_gym.envs.targeting.flight`); the MINMAX
iteration that solves the problem is :mod:`ascent_gym.envs.targeting.solver`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from ascent_gym.envs.physics.dynamics import CartesianState, Cutoff
from ascent_gym.envs.physics.validation import require_positive_int, require_range
from ascent_gym.envs.targeting.constraints import Constraint

if TYPE_CHECKING:
    from ascent_gym.envs.targeting.flight import IntegratedBurn

CONTROL_NAMES = ("ignition_time", "pitch", "yaw", "pitch_rate")
INTEGRATORS = ("rk4", "dop853")


class TargetingError(RuntimeError):
    """The targeter did not converge; the message names the residuals."""

    def __init__(self, message: str, result: TargetingResult) -> None:
        super().__init__(message)
        self.result = result


@dataclass(frozen=True)
class Burn:
    """The engine firing of the maneuver.

    Parameters
    ----------
    thrust_n, mass_flow_kg_s : float
        Constant thrust and mass flow.
    duration_s : float, optional
        Known burn duration (engine sized, as in the report). Give either this or ``cutoff``.
    cutoff : Cutoff, optional
        Burn until this rule is met (ascent use), at most until ``max_duration_s``.
    max_duration_s : float
        Longest burn allowed with a cutoff rule (the propellant available), s.
    """

    thrust_n: float
    mass_flow_kg_s: float
    duration_s: float | None = None
    cutoff: Cutoff | None = None
    max_duration_s: float = math.inf

    def __post_init__(self) -> None:
        require_range("Burn", "thrust_n", self.thrust_n, 0.0, low_inclusive=False)
        require_range("Burn", "mass_flow_kg_s", self.mass_flow_kg_s, 0.0, low_inclusive=False)
        if (self.duration_s is None) == (self.cutoff is None):
            raise ValueError("Burn needs exactly one of duration_s and cutoff")
        if self.duration_s is not None:
            require_range("Burn", "duration_s", self.duration_s, 0.0, 1e6, low_inclusive=False)
        if self.cutoff is not None and not (self.max_duration_s > 0.0):
            raise ValueError(f"Burn.max_duration_s = {self.max_duration_s!r} must be > 0")


#: Jacobian refresh between finite-difference evaluations: a Broyden rank-one update, or none.
JACOBIAN_UPDATES = ("broyden", "none")


@dataclass(frozen=True)
class MinmaxSettings:
    """Knobs of the MINMAX iteration (see :mod:`ascent_gym.envs.targeting.solver`).

    ``step_scales`` are the ``W_b`` scales of (ignition time [s], pitch [rad], yaw [rad],
    pitch rate [rad/s]); ``bound`` is ``S0``: with ``S0 = 1`` no step moves a parameter by more
    than its scale. (i, RCA, e) observe the ignition time only weakly, and the 60 s Table I row
    has a second minimum 18 s earlier (RCA off by 370 m): a 20 s scale lets the first steps
    fall into it, 1 s crawls; 10 s is the default, between the two.
    """

    step_scales: tuple[float, float, float, float] = (10.0, 0.1, 0.1, 1e-3)
    bound: float = 1.0
    initial_lambda: float = 1e-3
    lambda_up: float = 10.0
    lambda_down: float = 0.1
    max_iterations: int = 40
    max_function_evaluations: int = 400
    jacobian_update: str = "broyden"
    stationary_rtol: float = 1e-3
    stationary_atol: float = 1e-4
    jacobian_typical: tuple[float, float, float, float] = (100.0, 1.0, 1.0, 1e-3)

    def __post_init__(self) -> None:
        """Refuse settings the iteration cannot use (one value per free variable, positive)."""
        for name in ("step_scales", "jacobian_typical"):
            values = getattr(self, name)
            if isinstance(values, str | bytes) or not hasattr(values, "__len__"):
                raise ValueError(f"MinmaxSettings.{name} must be 4 numbers, got {values!r}")
            if len(values) != 4:
                raise ValueError(
                    f"MinmaxSettings.{name} needs 4 values (ignition time, pitch, yaw, pitch "
                    f"rate), got {len(values)}"
                )
            checked = tuple(
                require_range("MinmaxSettings", f"{name}[{i}]", v, 0.0, low_inclusive=False)
                for i, v in enumerate(values)
            )
            object.__setattr__(self, name, checked)
        require_range("MinmaxSettings", "bound", self.bound, 0.0, low_inclusive=False)
        require_range(
            "MinmaxSettings", "initial_lambda", self.initial_lambda, 0.0, low_inclusive=False
        )
        require_range("MinmaxSettings", "lambda_up", self.lambda_up, 1.0, low_inclusive=False)
        require_range(
            "MinmaxSettings",
            "lambda_down",
            self.lambda_down,
            0.0,
            1.0,
            low_inclusive=False,
            high_inclusive=False,
        )
        for name in ("max_iterations", "max_function_evaluations"):
            require_positive_int(f"MinmaxSettings.{name}", getattr(self, name))
        if self.jacobian_update not in JACOBIAN_UPDATES:
            raise ValueError(
                f"MinmaxSettings.jacobian_update = {self.jacobian_update!r} is not one of "
                f"{JACOBIAN_UPDATES}"
            )
        require_range("MinmaxSettings", "stationary_rtol", self.stationary_rtol, 0.0)
        require_range("MinmaxSettings", "stationary_atol", self.stationary_atol, 0.0)


@dataclass(frozen=True)
class TargetingProblem:
    """A complete finite-burn targeting problem.

    Parameters
    ----------
    mu_m3_s2 : float
        Gravitational parameter of the central body.
    coast_state : CartesianState
        State at time 0 on the coast trajectory (position, velocity, mass).
    burn : Burn
        The engine firing.
    constraints : tuple of Constraint
        Terminal conditions.
    ignition_guess_s, pitch_guess_rad, yaw_guess_rad, pitch_rate_guess_rad_s : float
        Initial guess of the controls. A pitch rate turns the thrust vector at a constant rate
        about the ignition orbit's normal (the report's option (iv)); 0 is its fixed attitude.
    free : tuple of str
        Which of :data:`CONTROL_NAMES` the iteration varies; the others stay at the guess.
    ignition_bounds_s : tuple of float
        Allowed ignition times (e.g. not before staging); steps are projected onto them.
    integrator : str
        ``"rk4"`` (shared core) or ``"dop853"`` (scipy, rtol 1e-12).
    rk4_step_s : float
        Longest RK4 step through the burn; the burn is split in equal steps.
    min_radius_m : float
        A trajectory that dips below this radius (the surface) is rejected as infeasible.
    """

    mu_m3_s2: float
    coast_state: CartesianState
    burn: Burn
    constraints: tuple[Constraint, ...]
    ignition_guess_s: float
    pitch_guess_rad: float
    yaw_guess_rad: float = 0.0
    pitch_rate_guess_rad_s: float = 0.0
    free: tuple[str, ...] = ("ignition_time", "pitch", "yaw")
    ignition_bounds_s: tuple[float, float] = (-math.inf, math.inf)
    integrator: str = "rk4"
    rk4_step_s: float = 1.0
    min_radius_m: float = 0.0

    def __post_init__(self) -> None:
        if not self.constraints:
            raise ValueError("TargetingProblem needs at least one constraint")
        unknown = [f for f in self.free if f not in CONTROL_NAMES]
        if unknown or not self.free or len(set(self.free)) != len(self.free):
            raise ValueError(f"TargetingProblem.free = {self.free!r}: choose from {CONTROL_NAMES}")
        if self.integrator not in INTEGRATORS:
            raise ValueError(
                f"TargetingProblem.integrator = {self.integrator!r}: one of {INTEGRATORS}"
            )
        require_range(
            "TargetingProblem", "rk4_step_s", self.rk4_step_s, 0.0, 100.0, low_inclusive=False
        )
        lo, hi = self.ignition_bounds_s
        if not lo <= self.ignition_guess_s <= hi:
            raise ValueError(
                f"TargetingProblem.ignition_guess_s = {self.ignition_guess_s!r} is "
                f"outside ignition_bounds_s = {self.ignition_bounds_s!r}"
            )
        longest = (
            self.burn.duration_s if self.burn.duration_s is not None else self.burn.max_duration_s
        )
        mass = self.coast_state[6]
        if math.isfinite(longest) and self.burn.mass_flow_kg_s * longest >= mass:
            raise ValueError(
                "Burn uses more mass than the vehicle has: "
                f"{self.burn.mass_flow_kg_s * longest} kg >= {mass} kg"
            )

    @property
    def guess(self) -> np.ndarray:
        """Full control vector (t0, pitch, yaw, pitch rate) of the initial guess."""
        return np.array(
            [
                self.ignition_guess_s,
                self.pitch_guess_rad,
                self.yaw_guess_rad,
                self.pitch_rate_guess_rad_s,
            ]
        )


@dataclass(frozen=True)
class TargetingResult:
    """Outcome of :func:`solve`.

    Attributes
    ----------
    ignition_time_s, pitch_rad, yaw_rad, pitch_rate_rad_s : float
        The solution (or the best point reached).
    direction : numpy.ndarray
        Inertial unit thrust vector at ignition, shape (3,).
    integrated : IntegratedBurn
        The trajectory of the solution.
    achieved : dict
        Achieved value of every constraint quantity.
    residuals : dict
        ``target - achieved`` per constraint.
    iterations : int
        Accepted MINMAX steps (Jacobian evaluations).
    function_evaluations : int
        Trajectory integrations, Jacobians included.
    converged : bool
        Whether the stopping rule was met.
    reason : str
        Why the iteration stopped.
    performance_index : float
        Final ``J``.
    history : tuple
        ``(t0, pitch, yaw, pitch rate, J)`` after each accepted step, the guess first.
    """

    ignition_time_s: float
    pitch_rad: float
    yaw_rad: float
    pitch_rate_rad_s: float
    direction: np.ndarray = field(compare=False)
    integrated: IntegratedBurn
    achieved: dict[str, float]
    residuals: dict[str, float]
    iterations: int
    function_evaluations: int
    converged: bool
    reason: str
    performance_index: float
    history: tuple[tuple[float, ...], ...] = field(default=())

    def require_converged(self) -> TargetingResult:
        """Return ``self`` if converged, else raise :class:`TargetingError` naming residuals."""
        if not self.converged:
            raise TargetingError(
                f"targeting did not converge ({self.reason}); residuals: "
                + ", ".join(f"{k} = {v:.6g}" for k, v in self.residuals.items()),
                self,
            )
        return self


def with_integrator(problem: TargetingProblem, integrator: str) -> TargetingProblem:
    """The same problem integrated by ``integrator``."""
    return replace(problem, integrator=integrator)
