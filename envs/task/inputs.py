"""Checks of what a caller hands the task: reset seeds and actions (one-line errors, no clip)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ascent_gym.envs.physics.validation import brief as _brief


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
