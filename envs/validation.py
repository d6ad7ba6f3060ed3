"""Field checks shared by the frozen configuration dataclasses.

Every message names the owner, the field, the offending value and the allowed range, so a
mistyped scenario file or keyword points at itself.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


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


def require_seed(value: Any, owner: str = "reset") -> int | None:
    """Return a reset seed as a Python ``int`` (or ``None``), accepting numpy integers.

    Gymnasium's seeding takes Python ints only; a numpy integer (``np.int64``, what
    ``np.arange`` and ``rng.integers`` hand out) is the same seed, so it is converted rather
    than refused.

    Raises
    ------
    TypeError
        If ``value`` is not an integer (a bool, a float, a string).
    ValueError
        If it is negative.
    """
    if value is None:
        return None
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise TypeError(f"{owner} seed must be a non-negative integer, got {value!r}")
    seed = int(value)
    if seed < 0:
        raise ValueError(f"{owner} seed must be a non-negative integer, got {seed}")
    return seed


#: dtype kinds an action may have: signed/unsigned integers and floats (booleans, complex
#: numbers, strings, bytes, objects, dates are refused rather than converted).
_ACTION_KINDS = "iuf"


def require_actions(actions: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Return ``actions`` as a float64 array of ``shape``, or raise naming what is wrong.

    Why not ``np.asarray(actions, dtype=float)``: it turns a complex action into its real
    part (with only a warning) and a numeric string into a number, so a wrong action would
    silently fly. Here only real numbers pass.

    Raises
    ------
    TypeError
        If the action is not an array of real numbers (complex, string, bool, object).
    ValueError
        If its shape is not ``shape`` or a component is NaN or infinite.
    """
    try:
        array = np.asarray(actions)
    except (TypeError, ValueError):  # ragged nested sequences
        raise ValueError(
            f"action must be an array of shape {shape}, got the ragged {_brief(actions)}"
        ) from None
    if array.dtype.kind not in _ACTION_KINDS:
        raise TypeError(
            f"action must hold real numbers (int or float), got dtype {array.dtype} "
            f"({_brief(actions)})"
        )
    if array.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {array.shape}")
    array = array.astype(np.float64)
    finite = np.isfinite(array)
    if not finite.all():
        if array.ndim > 1:
            rows = np.flatnonzero(~finite.reshape(len(array), -1).all(axis=1))
            where = f" in row(s) {rows[:10].tolist()}"
        else:
            where = ""
        raise ValueError(f"action must be finite, got NaN or inf{where} ({_brief(actions)})")
    return array


def require_action_value(action: Any) -> float:
    """The one real, finite component of a single env's action, as a float.

    The same checks as :func:`require_actions` with shape ``(1,)``, with a fast path for the
    ordinary case (a real array of one finite element) because it runs on every ``env.step``.
    """
    if isinstance(action, np.ndarray) and action.shape == (1,) and action.dtype.kind in "fi":
        value = float(action[0])
        if math.isfinite(value):
            return value
    return float(require_actions(action, (1,))[0])


def read_bounded(path: Any, limit: int) -> bytes:
    """The bytes of ``path`` if it is a regular file of at most ``limit`` bytes.

    The one reader of every file a user hands us (scenario, agent, results files): the size is
    checked before reading and the read stops at ``limit + 1`` bytes whatever the file became
    meanwhile, so a link to ``/dev/zero`` or a growing file never fills memory.

    Raises
    ------
    ValueError
        One line without the path (the caller names the file): not a regular file, too large,
        unreadable, or grown past the limit while being read.
    """
    import stat
    from pathlib import Path

    path = Path(path)
    try:
        info = path.stat()  # follows links: a link to a regular file is fine
        if not stat.S_ISREG(info.st_mode):
            raise ValueError("not a regular file")
        if info.st_size > limit:
            raise ValueError(f"{info.st_size} bytes, more than the {limit} allowed")
        with path.open("rb") as handle:
            data = handle.read(limit + 1)
    except OSError as err:
        raise ValueError(f"cannot read it ({err.strerror or err})") from None
    if len(data) > limit:
        raise ValueError(f"grew past the {limit} bytes allowed while being read")
    return data


def _brief(value: Any, limit: int = 80) -> str:
    """``repr(value)`` on one line, cut to ``limit`` characters (messages stay one line)."""
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."
