"""Field checks shared by the frozen configuration dataclasses.

Every message names the owner, the field, the offending value and the allowed range, so a
mistyped scenario file or keyword points at itself.
"""

from __future__ import annotations

import math
import numbers
from typing import Any


def require_finite(owner: str, field: str, value: Any) -> float:
    """Return ``value`` as a float, or raise if it is not a finite real number.

    Parameters
    ----------
    owner, field : str
        Names used in the error message, e.g. ``"Vehicle"`` and ``"thrust_n"``.
    value : Any
        The value to check.

    Returns
    -------
    float
        The value converted to ``float``.

    Raises
    ------
    ValueError
        If ``value`` is not a real number or is NaN or infinite.
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{owner}.{field} must be a real number, got {value!r}")
    try:
        value = float(value)
    except OverflowError:  # an int beyond 1.8e308
        raise ValueError(f"{owner}.{field} must be finite: integer too large for a float") from None
    if not math.isfinite(value):
        raise ValueError(f"{owner}.{field} must be finite, got {value!r}")
    return value


def require_range(
    owner: str,
    field: str,
    value: Any,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_inclusive: bool = True,
    high_inclusive: bool = True,
) -> float:
    """Return ``value`` as a float, or raise if it is non-finite or outside ``[low, high]``.

    Parameters
    ----------
    owner, field : str
        Names used in the error message.
    value : Any
        The value to check.
    low, high : float
        Bounds of the allowed range.
    low_inclusive, high_inclusive : bool
        Whether each bound itself is allowed.

    Returns
    -------
    float
        The value converted to ``float``.

    Raises
    ------
    ValueError
        If the value is not finite or lies outside the range; the message states the range.
    """
    value = require_finite(owner, field, value)
    below = value < low if low_inclusive else value <= low
    above = value > high if high_inclusive else value >= high
    if below or above:
        left = "[" if low_inclusive else "("
        right = "]" if high_inclusive else ")"
        raise ValueError(
            f"{owner}.{field} = {value!r} is outside the allowed range "
            f"{left}{low:g}, {high:g}{right}"
        )
    return value


def brief(value: Any, limit: int = 80) -> str:
    """``repr(value)`` on one line, cut to ``limit`` characters (messages stay one line)."""
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def require_positive_int(name: str, value: Any) -> int:
    """``value`` as a Python ``int`` if it is a positive integer (numpy integers too).

    The one check of counts (episodes, envs, workers, samples, substeps, step limits): a bool, a
    float such as ``2.0`` or a string is refused rather than converted. It lives in the lowest
    layer so that physics and targeting use it too.

    Raises
    ------
    ValueError
        ``"{name} = {value!r} must be a positive integer"``.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} = {value!r} must be a positive integer")
    return int(value)
