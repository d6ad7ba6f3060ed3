"""Reward of ``AscentEnv``: named terms, paid once at the end of the episode.

Terms (unweighted values):

* ``insertion``, at cutoff only: ``max(0, 1 - log10(1 + err / 10 m) / 5)`` with ``err`` the
  insertion error (RMS of the periapsis and apoapsis height errors). 1 for a perfect insertion,
  0.79 at 0.1 km, 0.58 at 1 km, 0 from 1000 km. Logarithmic so that 0.1 km and 0.01 km still
  differ by far more than learning noise (a linear term does not).
* ``failure``: -1 when the episode ends in propellant exhaustion or re-entry.
* ``propellant``: minus the fraction of the propellant load used.

The return is the weighted sum. Weights are validated so that every failure scores below every
cutoff (``failure > propellant``): no policy can prefer crashing to a poor insertion.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

REWARD_TERMS = ("insertion", "failure", "propellant")
DEFAULT_REWARD_WEIGHTS: Mapping[str, float] = {"insertion": 1.0, "failure": 1.0, "propellant": 0.05}
INSERTION_ERROR_SCALE_KM = 0.01
INSERTION_DECADES = 5.0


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
    if merged["failure"] <= merged["propellant"]:
        raise ValueError(
            "reward_weights: 'failure' must exceed 'propellant' so every failure scores below "
            f"every cutoff, got failure={merged['failure']}, propellant={merged['propellant']}"
        )
    return merged


def insertion_score(insertion_error_km: float) -> float:
    """The ``insertion`` term for an error in km (see the module docstring)."""
    if not math.isfinite(insertion_error_km):
        return 0.0
    decades = math.log10(1.0 + insertion_error_km / INSERTION_ERROR_SCALE_KM)
    return max(0.0, 1.0 - decades / INSERTION_DECADES)


def terminal_terms(
    termination: str, insertion_error_km: float, propellant_fraction_used: float
) -> dict[str, float]:
    """Unweighted reward terms of an episode that ended with ``termination``."""
    cutoff = termination == "cutoff"
    return {
        "insertion": insertion_score(insertion_error_km) if cutoff else 0.0,
        "failure": 0.0 if cutoff else -1.0,
        "propellant": -propellant_fraction_used,
    }


def weighted_sum(terms: Mapping[str, float], weights: Mapping[str, float]) -> float:
    """The reward: ``sum(weights[k] * terms[k])``."""
    return sum(weights[k] * terms[k] for k in REWARD_TERMS)
