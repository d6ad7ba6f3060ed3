"""Finite-burn targeting by the method of Barbieri & Wyatt, NASA TM-X-66180 (1972).

Given a coast trajectory, an engine and a set of terminal constraints on the orbit after the
burn, find the ignition time ``t0`` on the coast and the thrust direction, held fixed in inertial
space for the whole burn, that minimise the weighted squared distance between the achieved and
the desired constraint values. The equations of motion are the report's nonlinear point-mass
equations, integrated through the burn by the shared dynamics core (fixed-step RK4,
:func:`ascent_gym.envs.physics.dynamics.propagate_cartesian`) or, selectable, by scipy's DOP853 with
tight tolerances (the report's variable-step option). The coast to ignition is the exact Kepler
solution (:func:`ascent_gym.envs.physics.orbits.kepler_propagate`), which the report's integrator
approximates.

Control parameters
------------------
``y = (t0, pitch, yaw)``. The report iterates on the three direction cosines ``E1, E2, E3``
and ``t0``; we keep the unit norm by construction, with the two angles of the report's
Figure II measured in the coast orbit's frame at ignition: pitch from the velocity vector to the
projection of the thrust vector on the orbit plane, positive towards the outward in-plane normal
of the velocity (``v_hat x h_hat``, "up"); yaw from that projection to the thrust vector, positive
towards the orbit normal ``h_hat``. Pitch +-180 deg is retrograde. A subset of the three may be
held fixed (``free=``), e.g. yaw for a planar ascent.

Constraints
-----------
Any subset of :data:`CONSTRAINT_NAMES` (the report's list), each with a target, a tolerance (the
size of a residual that counts as met) and a weight; the weighting matrix is
``W_a = diag(weight / tolerance^2)`` so residuals enter in units of their tolerance. The special
name ``"min_eccentricity"`` asks for the eccentricity to be as small as the burn allows (target 0,
no tolerance), as in the report's example. It enters the least-squares problem as the two
in-plane components of the eccentricity vector at burnout (:func:`eccentricity_components`),
whose squares sum to ``e^2``: minimising the same quantity, but through smooth residuals. A
literal residual ``0 - e`` has a cone-shaped minimum at ``e = 0`` where Gauss-Newton steps
zig-zag (tried: the 20 s case then needs 40+ iterations).

Iteration (MINMAX)
------------------
The Jacobian ``G = dTheta/dy`` is formed by central differences (step
``cbrt(eps) * max(|y_k|, typical_k)``, scaling with the parameter) and the damped step is
``dy = (G^T W_a G + lambda W_b)^-1 G^T W_a (Theta_D - Theta)`` with ``W_b = diag(1 /
step_scale_k^2)``, ``lambda`` first raised until the step bound ``dy^T W_b dy <= S0`` holds. A step
is accepted only if the performance index ``J = (Theta_D - Theta)^T W_a (Theta_D - Theta)``
decreases; then ``lambda`` is divided by 10, otherwise multiplied by 10 and the step retried.

Two additions to the report's scheme, both measured on Table I
(``experiments/benchmarks/targeting_solvers.py``):

* Between central-difference Jacobians, ``G`` is updated by Broyden's rank-one formula from each
  accepted step (``MinmaxSettings.jacobian_update="broyden"``, the default; ``"none"`` is the
  plain scheme). A fresh central-difference Jacobian is formed when a step with an updated one
  fails, and always to confirm convergence. Integrations per Table I row: 25/25/28/36 instead
  of 28/35/42/70 for 5/20/60/900 s.
* Convergence: every constraint with a tolerance is met and the decrease of ``J`` that the
  linear model promises within the step bound (at the least damping) is below
  ``max(stationary_rtol J, stationary_atol)``; without an objective, meeting the tolerances is
  enough. Judging it at the current ``lambda`` instead stopped the 900 s row 7 % above its
  minimum.
"""

from __future__ import annotations

import math
from collections.abc import Callable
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
from ascent_gym.envs.physics.orbits import time_since_periapsis as _time_since_periapsis
from ascent_gym.envs.physics.validation import require_range

CONTROL_NAMES = ("ignition_time", "pitch", "yaw", "pitch_rate")
INTEGRATORS = ("rk4", "dop853")

#: Extra weight of the transverse eccentricity component in a ``min_eccentricity`` term. The
#: periapsis radius of a near-circular orbit, ``p / (1 + |e|)``, is strongly curved in ``e_t``
#: (curvature ~ r / |e_r|), so a Gauss-Newton model of an RCA constraint is only valid once
#: ``e_t`` is near zero. ``e_t`` (the flight-path angle at burnout) costs almost nothing to
#: null on short burns, so weighting it up leaves their minimiser in place but linearises RCA:
#: on Table I this
#: cut the iterations on the 5/20/60 s rows from 12/21/40 to 5/5/8 (measured,
#: tests/envs/test_targeting.py). Where it does move the minimiser (long burns), :func:`solve`
#: finishes with the unweighted index (see TRANSVERSE_SHARE_LIMIT).
TRANSVERSE_WEIGHT = 100.0
#: Above this share of the weighted index from the extra transverse weight, the two indices
#: disagree at the first-stage solution and :func:`solve` continues with the true one. On
#: Table I the share is 2e-4 / 7e-5 / 1e-3 (5/20/60 s, no second stage needed) and 2e-2 for the
#: 900 s burn, whose second stage moves t0 by 32 s and lowers e from 0.0141 to 0.0120.
TRANSVERSE_SHARE_LIMIT = 1e-2
_LAMBDA_FLOOR = 1e-12

_Value = Callable[["FlownBurn", ClassicalElements, np.ndarray, np.ndarray, float], float]

_CONSTRAINTS: dict[str, tuple[_Value, bool, float]] = {
    # name: (value of the achieved orbit, is an angle, default tolerance in SI units)
    "semi_major_axis_m": (lambda f, el, r, v, mu: el.semi_major_axis_m, False, 10.0),
    "eccentricity": (lambda f, el, r, v, mu: el.eccentricity, False, 1e-5),
    "inclination_rad": (lambda f, el, r, v, mu: el.inclination_rad, True, math.radians(1e-3)),
    "argument_of_periapsis_rad": (
        lambda f, el, r, v, mu: el.argument_of_periapsis_rad,
        True,
        math.radians(1e-2),
    ),
    "raan_rad": (lambda f, el, r, v, mu: el.raan_rad, True, math.radians(1e-3)),
    "true_anomaly_rad": (lambda f, el, r, v, mu: el.true_anomaly_rad, True, math.radians(1e-2)),
    "periapsis_radius_m": (lambda f, el, r, v, mu: el.periapsis_radius_m, False, 10.0),
    "periapsis_speed_m_s": (
        lambda f, el, r, v, mu: math.sqrt(mu * el.semi_latus_rectum_m) / el.periapsis_radius_m,
        False,
        0.01,
    ),
    "c3_m2_s2": (
        lambda f, el, r, v, mu: float(v @ v) - 2.0 * mu / float(np.linalg.norm(r)),
        False,
        100.0,
    ),
    "energy_j_kg": (
        lambda f, el, r, v, mu: 0.5 * float(v @ v) - mu / float(np.linalg.norm(r)),
        False,
        50.0,
    ),
    "angular_momentum_m2_s": (
        lambda f, el, r, v, mu: float(np.linalg.norm(np.cross(r, v))),
        False,
        1e4,
    ),
    "time_from_periapsis_s": (lambda f, el, r, v, mu: _time_since_periapsis(el, mu), False, 0.1),
    # Additions to the report's list: the burnout state itself. r = r_p with v_r = 0 puts
    # the burnout at periapsis and is smooth where r_p = a (1 - |e|) is not (circular targets).
    "radius_m": (lambda f, el, r, v, mu: float(np.linalg.norm(r)), False, 10.0),
    "radial_speed_m_s": (
        lambda f, el, r, v, mu: float(r @ v) / float(np.linalg.norm(r)),
        False,
        0.01,
    ),
    "min_eccentricity": (lambda f, el, r, v, mu: el.eccentricity, False, 1e-3),
    "min_burn_duration": (lambda f, el, r, v, mu: f.burn_duration_s, False, 100.0),
}

#: Names a constraint may have: the report's list; the burnout ``radius_m`` and
#: ``radial_speed_m_s`` (insertion at periapsis, smooth for circular targets); and two
#: objectives ("make it as small as the other constraints allow"): ``min_eccentricity`` (the
#: report's example) and ``min_burn_duration`` (least propellant for a cutoff-rule burn).
CONSTRAINT_NAMES = tuple(_CONSTRAINTS)
OBJECTIVE_NAMES = ("min_eccentricity", "min_burn_duration")


class TargetingError(RuntimeError):
    """The targeter did not converge; the message names the residuals."""

    def __init__(self, message: str, result: TargetingResult) -> None:
        super().__init__(message)
        self.result = result


@dataclass(frozen=True)
class Constraint:
    """One terminal condition on the orbit after the burn.

    Parameters
    ----------
    name : str
        One of :data:`CONSTRAINT_NAMES`.
    target : float
        Desired value, SI units (radians for angles). Must be 0 for ``"min_eccentricity"``.
    tolerance : float, optional
        Residual below which the constraint counts as met; also its scale in ``W_a``. Defaults
        per name (e.g. 10 m for radii, 1e-3 deg for inclination). ``min_eccentricity`` uses it
        only as a scale: it has no "met" threshold.
    weight : float
        Extra relative weight in ``W_a``.
    """

    name: str
    target: float = 0.0
    tolerance: float | None = None
    weight: float = 1.0

    def __post_init__(self) -> None:
        if self.name not in _CONSTRAINTS:
            raise ValueError(
                f"unknown constraint {self.name!r}; valid constraints: {list(CONSTRAINT_NAMES)}"
            )
        require_range("Constraint", "target", self.target)
        if self.is_objective and self.target != 0.0:
            raise ValueError(f"Constraint {self.name!r} is an objective: its target is 0")
        if self.tolerance is not None:
            require_range("Constraint", "tolerance", self.tolerance, 0.0, low_inclusive=False)
        require_range("Constraint", "weight", self.weight, 0.0, low_inclusive=False)

    @property
    def scale(self) -> float:
        """The tolerance in use (given or default)."""
        return self.tolerance if self.tolerance is not None else _CONSTRAINTS[self.name][2]

    @property
    def is_objective(self) -> bool:
        """Whether this is a "make it as small as possible" term rather than an equality."""
        return self.name in OBJECTIVE_NAMES

    @property
    def rows(self) -> int:
        """Rows this term occupies in the residual vector (two for ``min_eccentricity``)."""
        return 2 if self.name == "min_eccentricity" else 1

    def value(self, flown: FlownBurn, r: np.ndarray, v: np.ndarray, mu: float) -> float:
        """Achieved value of this quantity on a flown burn."""
        assert flown.elements is not None
        return float(_CONSTRAINTS[self.name][0](flown, flown.elements, r, v, mu))

    def residual(self, achieved: float) -> float:
        """``target - achieved``, wrapped to (-pi, pi] for angles."""
        d = self.target - achieved
        if _CONSTRAINTS[self.name][1]:
            d = math.remainder(d, 2.0 * math.pi)
            if d <= -math.pi:  # remainder gives -pi for an odd multiple; keep (-pi, pi]
                d += 2.0 * math.pi
        return d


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
    """Knobs of the MINMAX iteration (see the module docstring).

    ``step_scales`` are the ``W_b`` scales of (ignition time [s], pitch [rad], yaw [rad],
    pitch rate [rad/s]); ``bound`` is ``S0``: with ``S0 = 1`` no step moves a parameter by more
    than its scale. (i, RCA, e) observe the ignition time only weakly, and the 60 s Table I row
    has a second minimum 18 s earlier (RCA off by 370 m): a 20 s scale lets the first steps
    fall into it, 1 s crawls (the 900 s row needs 168 integrations); 3-10 s work on every row
    (measured), and 10 s is the default.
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
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"MinmaxSettings.{name} must be a positive integer, got {value!r}")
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
class FlownBurn:
    """One trajectory integration: coast to ``t0``, burn, achieved orbit."""

    ignition_state: CartesianState
    direction: np.ndarray = field(compare=False)
    pitch_rate_rad_s: float
    final_state: CartesianState
    burn_duration_s: float
    elements: ClassicalElements | None
    feasible: bool
    reason: str = ""


@dataclass(frozen=True)
class TargetingResult:
    """Outcome of :func:`solve`.

    Attributes
    ----------
    ignition_time_s, pitch_rad, yaw_rad, pitch_rate_rad_s : float
        The solution (or the best point reached).
    direction : numpy.ndarray
        Inertial unit thrust vector at ignition, shape (3,).
    flown : FlownBurn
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
    flown: FlownBurn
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


# --------------------------------------------------------------------------------------------


def attitude_frame(position_m: np.ndarray, velocity_m_s: np.ndarray) -> tuple[np.ndarray, ...]:
    """Unit vectors (velocity, up in-plane normal ``v_hat x h_hat``, orbit normal) of a state."""
    v_hat = velocity_m_s / np.linalg.norm(velocity_m_s)
    h = np.cross(position_m, velocity_m_s)
    h_hat = h / np.linalg.norm(h)
    up = np.cross(v_hat, h_hat)
    return v_hat, up, h_hat


def _direction(frame: tuple[np.ndarray, ...], pitch: float, yaw: float) -> np.ndarray:
    v_hat, up, h_hat = frame
    cy = math.cos(yaw)
    return cy * (math.cos(pitch) * v_hat + math.sin(pitch) * up) + math.sin(yaw) * h_hat


def thrust_direction(
    position_m: np.ndarray, velocity_m_s: np.ndarray, pitch_rad: float, yaw_rad: float
) -> np.ndarray:
    """Inertial unit thrust vector for pitch/yaw measured in the state's orbit frame."""
    return _direction(attitude_frame(position_m, velocity_m_s), pitch_rad, yaw_rad)


def pitch_yaw_of(
    position_m: np.ndarray, velocity_m_s: np.ndarray, direction: np.ndarray
) -> tuple[float, float]:
    """Inverse of :func:`thrust_direction`: pitch and yaw (rad) of a unit vector."""
    v_hat, up, h_hat = attitude_frame(position_m, velocity_m_s)
    yaw = math.asin(max(-1.0, min(1.0, float(direction @ h_hat))))
    pitch = math.atan2(float(direction @ up), float(direction @ v_hat))
    return pitch, yaw


def _burn_chunks(problem: TargetingProblem) -> tuple[float, int]:
    """Step length and count of a fixed-duration burn."""
    duration = problem.burn.duration_s
    assert duration is not None
    n = max(1, math.ceil(duration / problem.rk4_step_s))
    return duration / n, n


def _integrate_burn(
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
        return _direction(frame, pitch + pitch_rate * t, yaw)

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


def fly(
    problem: TargetingProblem,
    controls: np.ndarray,
    *,
    coast_state: CartesianState | None = None,
    frame: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    thrust_factor: float = 1.0,
    pointing_error_rad: tuple[float, float] = (0.0, 0.0),
) -> FlownBurn:
    """Coast to ``t0`` (exact Kepler), burn with the planned attitude, return the outcome.

    The keyword arguments fly a dispersed sample with a nominal plan (Monte Carlo mode): another
    coast state; the attitude frame of the *nominal* ignition state, so the commanded inertial
    direction is the plan's and not re-derived from the dispersed state; a thrust factor (mass
    flow scales with it); and pitch/yaw pointing errors added to the commanded angles.
    """
    t0, pitch, yaw, pitch_rate = (float(c) for c in controls)
    s0 = problem.coast_state if coast_state is None else coast_state
    r, v = kepler_propagate(np.array(s0[:3]), np.array(s0[3:6]), t0, problem.mu_m3_s2)
    ignition = CartesianState(*r, *v, s0[6])
    if frame is None:
        frame = attitude_frame(r, v)
    pitch += pointing_error_rad[0]
    yaw += pointing_error_rad[1]
    direction = _direction(frame, pitch, yaw)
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
        final, duration, reason = _integrate_burn(problem, ignition, frame, pitch, yaw, pitch_rate)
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
    return FlownBurn(ignition, direction, pitch_rate, final, duration, elements, not reason, reason)


def eccentricity_components(r: np.ndarray, v: np.ndarray, mu: float) -> tuple[float, float]:
    """Eccentricity vector along the local radial and transverse (in-plane) directions.

    ``e_r = r v_t^2 / mu - 1`` and ``e_t = -r v_r v_t / mu``: smooth functions of the state whose
    squares sum to ``e^2``, unlike ``e`` itself, which has a cone-shaped minimum at 0.
    """
    rn = float(np.linalg.norm(r))
    v_r = float(r @ v) / rn
    v_t = float(np.linalg.norm(np.cross(r, v))) / rn
    return rn * v_t * v_t / mu - 1.0, -rn * v_r * v_t / mu


def _evaluate(problem: TargetingProblem, flown: FlownBurn) -> tuple[dict[str, float], np.ndarray]:
    """Achieved values and the weighted-problem residual vector (two rows for min e)."""
    assert flown.elements is not None
    r, v = np.array(flown.final_state[:3]), np.array(flown.final_state[3:6])
    mu = problem.mu_m3_s2
    achieved = {c.name: c.value(flown, r, v, mu) for c in problem.constraints}
    rows: list[float] = []
    for c in problem.constraints:
        if c.name == "min_eccentricity":
            e_r, e_t = eccentricity_components(r, v, mu)
            rows += [-e_r, -e_t]
        else:
            rows.append(c.residual(achieved[c.name]))
    return achieved, np.array(rows)


def residual_weights(problem: TargetingProblem, transverse_weight: float = 1.0) -> np.ndarray:
    """Diagonal of ``W_a``, one entry per residual row (``min_eccentricity`` has two).

    With the default ``transverse_weight = 1`` this defines the performance index ``J`` the
    solution minimises; the first stage of :func:`solve` iterates with
    :data:`TRANSVERSE_WEIGHT` instead.
    """
    rows = [c for c in problem.constraints for _ in range(c.rows)]
    w = np.array([c.weight / c.scale**2 for c in rows])
    for k, c in enumerate(rows):
        if c.rows == 2 and k + 1 < len(rows) and rows[k + 1] is c:
            w[k + 1] *= transverse_weight
    return w


def residuals(problem: TargetingProblem, controls: np.ndarray) -> np.ndarray | None:
    """Residual rows ``Theta_D - Theta`` of one trajectory integration, or None if infeasible.

    ``controls`` is the full vector (t0, pitch, yaw, pitch rate). ``sqrt(residual_weights) *
    residuals`` is the vector whose squared norm is the performance index ``J``: the form other
    least-squares solvers take, so they can be compared on exactly this model.
    """
    flown = fly(problem, np.asarray(controls, dtype=float))
    if not flown.feasible:
        return None
    return _evaluate(problem, flown)[1]


def solve(
    problem: TargetingProblem,
    settings: MinmaxSettings | None = None,
    *,
    require_converged: bool = False,
) -> TargetingResult:
    """Run the MINMAX iteration on ``problem``.

    With a ``min_eccentricity`` term it first iterates with the transverse eccentricity
    component weighted by :data:`TRANSVERSE_WEIGHT` (which linearises an RCA constraint
    quickly); if that weight still carries more than :data:`TRANSVERSE_SHARE_LIMIT` of the index
    at the solution, it continues from there with the true, unweighted index, so the solution
    minimises ``e`` itself. Counts and history cover both stages.

    Parameters
    ----------
    problem : TargetingProblem
        What to solve.
    settings : MinmaxSettings, optional
        Iteration knobs; defaults suit both the report's example and ascent burns.
    require_converged : bool
        Raise :class:`TargetingError` (naming the residuals) instead of returning an
        unconverged result.

    Returns
    -------
    TargetingResult
        The solution, or the best point with ``converged=False`` and the reason.
    """
    settings = settings or MinmaxSettings()
    if not any(c.name == "min_eccentricity" for c in problem.constraints):
        result = _iterate(problem, settings, problem.guess, 1.0)
    else:
        first = _iterate(problem, settings, problem.guess, TRANSVERSE_WEIGHT)
        result = first
        if first.converged and _transverse_share(problem, first) > TRANSVERSE_SHARE_LIMIT:
            start = np.array(
                [first.ignition_time_s, first.pitch_rad, first.yaw_rad, first.pitch_rate_rad_s]
            )
            second = _iterate(problem, settings, start, 1.0)
            merged = replace(
                second,
                iterations=first.iterations + second.iterations,
                function_evaluations=first.function_evaluations + second.function_evaluations,
                history=first.history + second.history[1:],
            )
            result = (
                merged
                if second.converged
                else replace(
                    first, reason=f"{first.reason}; the unweighted stage failed: {second.reason}"
                )
            )
    if result.flown.feasible and result.achieved:
        # Report the true (unweighted) index whichever stage ended the iteration.
        rho = _evaluate(problem, result.flown)[1]
        result = replace(result, performance_index=float(rho @ (residual_weights(problem) * rho)))
    return result.require_converged() if require_converged else result


def _transverse_share(problem: TargetingProblem, result: TargetingResult) -> float:
    """Fraction of the weighted ``J`` that the extra transverse weight contributes at ``result``."""
    fs = result.flown.final_state
    _, e_t = eccentricity_components(np.array(fs[:3]), np.array(fs[3:6]), problem.mu_m3_s2)
    scale = next(
        c.scale / math.sqrt(c.weight) for c in problem.constraints if c.name == "min_eccentricity"
    )
    extra = (TRANSVERSE_WEIGHT - 1.0) * (e_t / scale) ** 2
    weighted = result.performance_index  # the first stage's own (weighted) index
    return extra / weighted if weighted > 0 else 0.0


def _iterate(
    problem: TargetingProblem,
    settings: MinmaxSettings,
    start: np.ndarray,
    transverse_weight: float,
) -> TargetingResult:
    """One MINMAX run from ``start`` (full control vector) with the given ``W_a``."""
    free = [CONTROL_NAMES.index(f) for f in problem.free]
    scales = np.array(settings.step_scales)[free]
    w_b = np.diag(1.0 / scales**2)
    row_of = [c for c in problem.constraints for _ in range(c.rows)]
    w_a = np.diag(residual_weights(problem, transverse_weight))
    typical = np.array(settings.jacobian_typical)[free]
    objectives = any(c.is_objective for c in problem.constraints)
    nfev = 0

    def model(y_full: np.ndarray) -> tuple[FlownBurn, dict[str, float] | None, np.ndarray | None]:
        nonlocal nfev
        nfev += 1
        flown = fly(problem, y_full)
        if not flown.feasible:
            return flown, None, None
        achieved, rho = _evaluate(problem, flown)
        return flown, achieved, rho

    def met(rho: np.ndarray) -> bool:
        return all(c.is_objective or abs(r) <= c.scale for c, r in zip(row_of, rho, strict=True))

    y = np.array(start, dtype=float)
    flown, achieved, rho = model(y)
    if rho is None:
        return _result(
            problem,
            y,
            flown,
            {},
            None,
            0,
            nfev,
            False,
            f"initial guess infeasible: {flown.reason}",
            math.inf,
            (),
        )
    psi = float(rho @ w_a @ rho)
    lam = settings.initial_lambda
    history = [(*y, psi)]
    iterations = 0
    reason = "maximum iterations reached"
    converged = False
    if met(rho) and not objectives:
        return _result(
            problem,
            y,
            flown,
            achieved,
            rho,
            0,
            nfev,
            True,
            "constraints met at guess",
            psi,
            tuple(history),
        )
    eps3 = np.finfo(float).eps ** (1.0 / 3.0)

    def jacobian(y: np.ndarray) -> np.ndarray | None:
        """Central differences of Theta (= -rho); None if a probe is infeasible."""
        g = np.empty((len(rho), len(free)))
        for j, k in enumerate(free):
            h = eps3 * max(abs(y[k]), typical[j])
            yp, ym = y.copy(), y.copy()
            yp[k] += h
            ym[k] -= h
            if k == 0:  # one-sided at a bound keeps the difference inside the allowed interval
                yp[0] = min(yp[0], problem.ignition_bounds_s[1])
                ym[0] = max(ym[0], problem.ignition_bounds_s[0])
            _, _, rp = model(yp)
            _, _, rm = model(ym)
            if rp is None or rm is None:
                return None
            g[:, j] = -(rp - rm) / (yp[k] - ym[k])
        return g

    lo, hi = problem.ignition_bounds_s

    def bounded_step(g: np.ndarray, lam: float) -> tuple[np.ndarray, float]:
        """Damped step, with lambda raised until ``dy^T W_b dy <= S0``.

        An ignition time on a bound whose step points outwards is held there (its row and
        column dropped), so neither the step nor the promised decrease counts a move the bound
        would clip away.
        """
        keep = np.ones(len(free), dtype=bool)
        for _ in range(2):
            a = (g.T @ w_a @ g)[np.ix_(keep, keep)]
            b = (g.T @ w_a @ rho)[keep]
            wb = w_b[np.ix_(keep, keep)]

            def solve_damped(
                lam: float, a: np.ndarray = a, b: np.ndarray = b, wb: np.ndarray = wb
            ) -> np.ndarray:
                # lstsq: the minimum-norm step if an undamped system is singular (a control
                # that does not act on any residual, e.g. yaw in a planar problem).
                return np.linalg.lstsq(a + lam * wb, b, rcond=None)[0]

            lam_k = lam
            part = solve_damped(lam_k)
            while float(part @ wb @ part) > settings.bound:
                lam_k = max(lam_k * settings.lambda_up, _LAMBDA_FLOOR)
                part = solve_damped(lam_k)
            dy = np.zeros(len(free))
            dy[keep] = part
            if (
                free[0] == 0
                and keep[0]
                and ((y[0] <= lo and dy[0] < 0.0) or (y[0] >= hi and dy[0] > 0.0))
            ):
                keep[0] = False
                continue
            return dy, lam_k
        return dy, lam_k

    g: np.ndarray | None = None
    fresh = False
    while iterations < settings.max_iterations:
        if g is None:
            g = jacobian(y)
            fresh = True
            if g is None:
                reason = "infeasible trajectory inside the finite-difference step"
                break
        # Stationarity: the best decrease the linear model promises within the step bound
        # (the least damping allowed), not at the current lambda, which may still be large
        # from far-away early steps and would promise too little. A Broyden-updated Jacobian
        # only suggests it; a fresh central-difference one must confirm it.
        dy_best, _ = bounded_step(g, _LAMBDA_FLOOR)
        promised = psi - float((rho - g @ dy_best) @ w_a @ (rho - g @ dy_best))
        if met(rho) and promised <= max(settings.stationary_rtol * psi, settings.stationary_atol):
            if fresh:
                converged = True
                reason = "constraints met" + ("; objective stationary" if objectives else "")
                break
            g = None
            continue
        accepted = False
        while nfev < settings.max_function_evaluations:
            dy, lam = bounded_step(g, lam)
            y_try = y.copy()
            y_try[free] += dy
            y_try[0] = min(
                max(y_try[0], problem.ignition_bounds_s[0]), problem.ignition_bounds_s[1]
            )
            flown_t, achieved_t, rho_t = model(y_try)
            psi_t = float(rho_t @ w_a @ rho_t) if rho_t is not None else math.inf
            if psi_t < psi:
                accepted = True
                break
            if not fresh:
                break  # a stale Jacobian may be why: refresh it before damping harder
            lam *= settings.lambda_up
            if lam > 1e16:
                break
        if not accepted:
            if not fresh and nfev < settings.max_function_evaluations:
                g = None
                continue
            converged = met(rho)
            if converged:
                reason = "constraints met; objective stationary"
            elif nfev >= settings.max_function_evaluations:
                reason = "maximum function evaluations reached"
            else:
                reason = "no step decreases the performance index"
            break
        iterations += 1
        step = (y_try - y)[free]
        if settings.jacobian_update == "broyden" and float(step @ step) > 0.0:
            # Broyden's rank-one update of dTheta/dy from the step just taken (no integration).
            assert rho_t is not None
            g = g - np.outer((rho_t - rho) + g @ step, step) / float(step @ step)
            fresh = False
        else:
            g = None
        y, flown, achieved, rho, psi = y_try, flown_t, achieved_t, rho_t, psi_t
        history.append((*y, psi))
        lam = max(lam * settings.lambda_down, _LAMBDA_FLOOR)
        # Without an objective, meeting every tolerance is the solution. With one, stationarity
        # is judged at the next iteration from the promised decrease: an accepted step's own
        # decrease can be small merely because lambda was still large.
        if met(rho) and not objectives:
            converged = True
            reason = "constraints met"
            break
        if nfev >= settings.max_function_evaluations:
            reason = "maximum function evaluations reached"
            break
    return _result(
        problem, y, flown, achieved, rho, iterations, nfev, converged, reason, psi, tuple(history)
    )


def _result(
    problem: TargetingProblem,
    y: np.ndarray,
    flown: FlownBurn,
    achieved: dict[str, float] | None,
    rho: np.ndarray | None,
    iterations: int,
    nfev: int,
    converged: bool,
    reason: str,
    psi: float,
    history: tuple[tuple[float, ...], ...],
) -> TargetingResult:
    residuals = {
        c.name: (c.target - achieved[c.name] if c.is_objective else c.residual(achieved[c.name]))
        if achieved
        else math.nan
        for c in problem.constraints
    }
    return TargetingResult(
        ignition_time_s=float(y[0]),
        pitch_rad=float(y[1]),
        yaw_rad=float(y[2]),
        pitch_rate_rad_s=float(y[3]),
        direction=flown.direction,
        flown=flown,
        achieved=dict(achieved or {}),
        residuals=residuals,
        iterations=iterations,
        function_evaluations=nfev,
        converged=converged,
        reason=reason,
        performance_index=psi,
        history=history,
    )


def with_integrator(problem: TargetingProblem, integrator: str) -> TargetingProblem:
    """The same problem integrated by ``integrator``."""
    return replace(problem, integrator=integrator)
