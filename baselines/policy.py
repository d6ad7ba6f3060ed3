"""The one policy interface every baseline, agent and submitted policy implements.

A policy is built from the task it flies (:class:`~ascent_gym.envs.task.task.AscentTask`: its
codec, scenario, control interval and pitch limit), never from an env's internals, by a factory
``factory(task, batched=...)``. It is a callable from observation to action: ``batched``
policies take ``(N, 8)`` observations and return ``(N, 1)`` actions, the others one ``(8,)``
observation and a ``(1,)`` action. Memory between calls is per row, and ``reset(mask)`` forgets
the rows that start a new episode (``None``: every row); the caller who starts episodes (the
evaluation loop, the training env) calls it, so no policy infers a new episode from the clock.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from ascent_gym.envs.task.task import AscentTask
from ascent_gym.envs.task.task3d import Ascent3DTask


@runtime_checkable
class Policy(Protocol):
    """Observation in, action out, with per-row memory that :meth:`reset` clears."""

    batched: bool

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Forget the rows in ``mask`` (a bool array over the batch), or every row for None."""

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The action for ``observation``."""


#: The task cores a policy can be built from (the planar and the 3-D ascent).
TASK_TYPES = (AscentTask, Ascent3DTask)


def task_of(source: Any) -> AscentTask | Ascent3DTask:
    """The task a policy is built from: a task, or the task of an ascent env (wrapped or not).

    Raises
    ------
    TypeError
        If ``source`` is neither a task nor an env over one (named by its type: a task's repr
        is pages long).
    """
    if isinstance(source, TASK_TYPES):
        return source
    task = getattr(getattr(source, "unwrapped", source), "task", None)
    if isinstance(task, TASK_TYPES):
        return task
    raise TypeError(
        "policies are built from an AscentTask, an Ascent3DTask or an env over one, "
        f"got a {type(source).__name__}"
    )


def check_mask(mask: np.ndarray | None) -> np.ndarray | None:
    """``mask`` as a bool vector (or None), checked before a policy knows its batch size.

    Raises
    ------
    ValueError
        If ``mask`` is not a one-dimensional bool array.
    """
    if mask is None:
        return None
    m = np.asarray(mask)
    if m.dtype != bool or m.ndim != 1:
        raise ValueError(f"reset mask must be a 1-D bool array, got {m.dtype} of shape {m.shape}")
    return m


def rows_to_reset(mask: np.ndarray | None, n: int) -> np.ndarray | None:
    """The row indices ``mask`` selects in a memory of ``n`` rows (None: forget all).

    Raises
    ------
    ValueError
        If ``mask`` is not a bool vector of ``n`` rows.
    """
    if mask is None:
        return None
    m = np.asarray(mask)
    if m.dtype != bool or m.shape != (n,):
        raise ValueError(f"reset mask must be a bool array of shape ({n},), got {m.dtype}{m.shape}")
    return np.flatnonzero(m)


def attitude_action(
    pitch_rad: np.ndarray,
    yaw_rad: np.ndarray,
    pitch_limit_rad: float,
    yaw_limit_rad: float,
    batched: bool,
) -> np.ndarray:
    """Pitch and yaw (rad) as the 3-D env's action: each over its limit, clipped to [-1, 1].

    ``(N, 2)`` float32 rows for a batched policy, one ``(2,)`` action otherwise.
    """
    action = np.stack(
        [
            np.clip(pitch_rad / pitch_limit_rad, -1.0, 1.0),
            np.clip(yaw_rad / yaw_limit_rad, -1.0, 1.0),
        ],
        axis=-1,
    ).astype(np.float32)
    return action if batched else action.reshape(2)


class AttitudePlayback:
    """A pitch and yaw program of the 3-D task played back by time since ignition.

    Each call plays the program at the interval's mid-point (the env holds the action over the
    interval; past the program's end, its last attitude); a time that is not finite plays the
    program's start. Nothing else of the observation is read, so there are no rows to forget.
    The open-loop targeted burn and the 3-D optimum are such programs.
    """

    def __init__(
        self,
        task: Any,
        times_s: np.ndarray,
        pitch_rad: np.ndarray,
        yaw_rad: np.ndarray,
        *,
        batched: bool = False,
    ) -> None:
        task = task_of(task)
        if not hasattr(task.codec, "target_normal"):
            raise ValueError(f"{type(self).__name__} flies the 3-D task, not the planar one")
        self.batched = batched
        self.codec = task.codec
        self.times_s, self.pitch_rad, self.yaw_rad = times_s, pitch_rad, yaw_rad
        self.pitch_limit_rad = float(task.config.pitch_limit_rad)
        self.yaw_limit_rad = float(task.config.yaw_limit_rad)
        self.control_interval_s = float(task.control_interval_s)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Nothing to forget: the program depends on time only (the mask is still checked)."""
        check_mask(mask)

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The program's pitch and yaw at the interval's mid-point, as an action."""
        t = self.codec.decode(np.atleast_2d(observation))["time_since_ignition_s"]
        mid = np.where(np.isfinite(t), t, 0.0) + 0.5 * self.control_interval_s
        pitch = np.interp(mid, self.times_s, self.pitch_rad)
        yaw = np.interp(mid, self.times_s, self.yaw_rad)
        return attitude_action(pitch, yaw, self.pitch_limit_rad, self.yaw_limit_rad, self.batched)
