"""The terminal constraints of a finite-burn targeting problem (NASA TM-X-66180's list).

Any subset of :data:`CONSTRAINT_NAMES`, each with a target, a tolerance (the size of a residual
that counts as met) and a weight; the weighting matrix is ``W_a = diag(weight / tolerance^2)``
(:func:`residual_weights`) so residuals enter in units of their tolerance. The special name
``"min_eccentricity"`` asks for the eccentricity to be as small as the burn allows (target 0, no
tolerance), as in the report's example. It enters the least-squares problem as the two in-plane
components of the eccentricity vector at burnout (:func:`eccentricity_components`), whose squares
sum to ``e^2``: minimising the same quantity, but through smooth residuals. A literal residual
``0 - e`` has a cone-shaped minimum at ``e = 0`` where Gauss-Newton steps zig-zag.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ascent_gym.envs.physics.orbits import ClassicalElements
from ascent_gym.envs.physics.orbits import time_since_periapsis as _time_since_periapsis
from ascent_gym.envs.physics.validation import require_range

if TYPE_CHECKING:
    from ascent_gym.envs.targeting.flight import IntegratedBurn
    from ascent_gym.envs.targeting.problem import TargetingProblem

_Value = Callable[["IntegratedBurn", ClassicalElements, np.ndarray, np.ndarray, float], float]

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

    def value(self, integrated: IntegratedBurn, r: np.ndarray, v: np.ndarray, mu: float) -> float:
        """Achieved value of this quantity on an integrated burn."""
        assert integrated.elements is not None
        return float(_CONSTRAINTS[self.name][0](integrated, integrated.elements, r, v, mu))

    def residual(self, achieved: float) -> float:
        """``target - achieved``, wrapped to (-pi, pi] for angles."""
        d = self.target - achieved
        if _CONSTRAINTS[self.name][1]:
            d = math.remainder(d, 2.0 * math.pi)
            if d <= -math.pi:  # remainder gives -pi for an odd multiple; keep (-pi, pi]
                d += 2.0 * math.pi
        return d


def eccentricity_components(r: np.ndarray, v: np.ndarray, mu: float) -> tuple[float, float]:
    """Eccentricity vector along the local radial and transverse (in-plane) directions.

    ``e_r = r v_t^2 / mu - 1`` and ``e_t = -r v_r v_t / mu``: smooth functions of the state whose
    squares sum to ``e^2``, unlike ``e`` itself, which has a cone-shaped minimum at 0.
    """
    rn = float(np.linalg.norm(r))
    v_r = float(r @ v) / rn
    v_t = float(np.linalg.norm(np.cross(r, v))) / rn
    return rn * v_t * v_t / mu - 1.0, -rn * v_r * v_t / mu


def residual_weights(problem: TargetingProblem, transverse_weight: float = 1.0) -> np.ndarray:
    """Diagonal of ``W_a``, one entry per residual row (``min_eccentricity`` has two).

    With the default ``transverse_weight = 1`` this defines the performance index ``J`` the
    solution minimises; the first stage of :func:`ascent_gym.envs.targeting.solver.solve`
    iterates with :data:`ascent_gym.envs.targeting.solver.TRANSVERSE_WEIGHT` instead.
    """
    rows = [c for c in problem.constraints for _ in range(c.rows)]
    w = np.array([c.weight / c.scale**2 for c in rows])
    for k, c in enumerate(rows):
        if c.rows == 2 and k + 1 < len(rows) and rows[k + 1] is c:
            w[k + 1] *= transverse_weight
    return w
