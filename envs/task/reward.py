"""Reward of ``AscentEnv``: named terms, paid once at the end of the episode.

Terms (unweighted values):

* ``insertion``, at cutoff only: ``max(0, 1 - log10(1 + err / 10 m) / 5)`` with ``err`` the
  insertion error (RMS of the periapsis and apoapsis height errors). 1 for a perfect insertion,
  0.79 at 0.1 km, 0.60 at 1 km, 0 from 1000 km. Logarithmic so that 0.1 km and 0.01 km still
  differ by far more than learning noise (a linear term does not).
* ``failure``: when the episode ends in propellant exhaustion or re-entry,
  ``-(1 - FAILURE_CREDIT * progress)`` with ``progress = 1 - |E - E_t| / (E_t - E_s)``
  clipped to [0, 1]: the specific orbital energy ``E`` reached, 1 on the target orbit's
  (``E_t = -mu/(r_p + r_a)``), 0 at rest on the surface (``E_s = -mu/R``) or as far above the
  target (an escape scores near 0, not as a success). So -1 to -0.5; 0 at cutoff. Graded so
  that among failures the gradient points at the thrust direction that adds energy, towards a
  cutoff (a flat -1 let the propellant term make the earliest crash the best).
* ``propellant``: minus the fraction of the propellant load used.

The return is the weighted sum. Weights are validated so that every failure scores below every
cutoff (``(1 - FAILURE_CREDIT) * failure > propellant``): no policy can prefer crashing to a
poor insertion.

``REWARD_REVISION`` numbers this definition; each shipped agent's metadata records the one it
was trained on (the revisions are listed in ``docs/changelog.md``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

REWARD_TERMS = ("insertion", "failure", "propellant")
DEFAULT_REWARD_WEIGHTS: Mapping[str, float] = {"insertion": 1.0, "failure": 1.0, "propellant": 0.05}
INSERTION_ERROR_SCALE_KM = 0.01
INSERTION_DECADES = 5.0
FAILURE_CREDIT = 0.5
#: The reward definition's revision (2: failures graded by energy; see ``docs/changelog.md``).
REWARD_REVISION = 2


def validate_weights(weights: Mapping[str, float] | None) -> dict[str, float]:
    """Complete ``weights`` with the defaults and check them.

    Raises
    ------
    ValueError
        On an unknown term, a non-finite or negative weight, a zero insertion weight, or a
        failure weight not above the propellant weight.
    """
    merged = dict(DEFAULT_REWARD_WEIGHTS)
    for key, value in (weights or {}).items():
        if key not in REWARD_TERMS:
            raise ValueError(f"reward_weights: unknown term {key!r}; terms: {list(REWARD_TERMS)}")
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
            or value < 0
        ):
            raise ValueError(f"reward_weights[{key!r}] = {value!r} must be a finite number >= 0")
        merged[key] = float(value)
    if merged["insertion"] <= 0:
        raise ValueError("reward_weights['insertion'] must be > 0")
    if (1.0 - FAILURE_CREDIT) * merged["failure"] <= merged["propellant"]:
        raise ValueError(
            f"reward_weights: {1.0 - FAILURE_CREDIT:g} x 'failure' must exceed 'propellant' so "
            "every failure scores below every cutoff, got "
            f"failure={merged['failure']}, propellant={merged['propellant']}"
        )
    return merged


def insertion_score(insertion_error_km: float) -> float:
    """The ``insertion`` term for an error in km (see the module docstring)."""
    if not math.isfinite(insertion_error_km):
        return 0.0
    decades = math.log10(1.0 + insertion_error_km / INSERTION_ERROR_SCALE_KM)
    return max(0.0, 1.0 - decades / INSERTION_DECADES)


def energy_progress(
    specific_energy_j_kg: float, body_radius_m: float, mu_m3_s2: float, target_sma_m: float
) -> float:
    """``1 - |E - E_t| / (E_t - E_s)`` clipped to [0, 1] (see the module docstring)."""
    surface = -mu_m3_s2 / body_radius_m
    target = -mu_m3_s2 / (2.0 * target_sma_m)
    progress = 1.0 - abs(specific_energy_j_kg - target) / (target - surface)
    if not math.isfinite(progress):
        return 0.0
    return min(max(progress, 0.0), 1.0)


def terminal_terms(
    termination: str,
    insertion_error_km: float,
    propellant_fraction_used: float,
    progress: float = 0.0,
) -> dict[str, float]:
    """Unweighted reward terms of an episode that ended with ``termination``.

    ``progress`` (:func:`energy_progress`) grades a failure; it is unused at cutoff.
    """
    cutoff = termination == "cutoff"
    return {
        "insertion": insertion_score(insertion_error_km) if cutoff else 0.0,
        "failure": 0.0 if cutoff else -(1.0 - FAILURE_CREDIT * progress),
        "propellant": -propellant_fraction_used,
    }


def weighted_sum(terms: Mapping[str, float], weights: Mapping[str, float]) -> float:
    """The reward: ``sum(weights[k] * terms[k])``."""
    return sum(weights[k] * terms[k] for k in REWARD_TERMS)
