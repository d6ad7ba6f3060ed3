"""The one episode loop: a policy flies episodes of a task, alone or as a batch.

Every flight of the project goes through :func:`fly_episode` (one episode, the task's float
path) or :func:`fly_batch` (rows of an :class:`~ascent_gym.envs.task.task.EpisodeBatch`, the
array path), of the planar task or the 3-D one (each task checks its own actions): the
evaluation protocol and its trajectory traces, the quick-start demo, the residual agent's
training env (the guidance's flight up to the agent's window) and the tests.
The caller starts the episodes and calls ``policy.reset`` for them (the loops never restart an
episode); both check every action as the envs do, so a policy flown here meets exactly what it
meets in ``AscentEnv`` / ``AscentVectorEnv``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ascent_gym.envs.task.task import AscentTask, Episode, EpisodeBatch
from ascent_gym.envs.task.task3d import Ascent3DTask, Episode3D, EpisodeBatch3D


@dataclass
class EpisodeFlight:
    """How one episode's flight ended: the last observation and action, and why.

    ``termination`` is None when the flight stopped early (``stop`` or the step limit;
    ``truncated`` says which). ``decision_s`` is the time spent inside the policy.
    """

    observation: np.ndarray
    action: np.ndarray | None
    termination: str | None
    truncated: bool
    steps: int
    decision_s: float
    trace: list[dict[str, Any]] | None = None


def fly_episode(
    task: AscentTask | Ascent3DTask,
    episode: Episode | Episode3D,
    policy: Callable[[np.ndarray], np.ndarray],
    rng: np.random.Generator,
    *,
    observation: np.ndarray | None = None,
    max_steps: int | None = None,
    stop: Callable[[], bool] | None = None,
    trace: bool = False,
) -> EpisodeFlight:
    """Fly ``episode`` with an unbatched policy until it ends, ``stop()`` or ``max_steps``.

    ``observation`` is the episode's current observation (None: observe it now, drawing its
    noise from ``rng``, as a reset does). ``stop`` is asked after each action is chosen and
    before it is flown (the residual env stops there, at its window, and keeps the action).
    With ``trace``, every step's ``info`` is kept (the first is the reset ``info``).
    """
    obs = task.observe(episode, rng) if observation is None else observation
    steps_info = [task.reset_info(episode)] if trace else None
    spent, steps = 0.0, 0
    while True:
        t0 = time.perf_counter()
        action = policy(obs)
        spent += time.perf_counter() - t0
        if stop is not None and stop():
            return EpisodeFlight(obs, action, None, False, steps, spent, steps_info)
        obs, termination, info = task.advance(
            episode, task.action_value(action), rng, info=steps_info is not None
        )
        steps += 1
        if steps_info is not None and info is not None:
            if termination is not None:
                info.update(task.outcome(episode, termination)[1])
            steps_info.append(info)
        if termination is not None:
            return EpisodeFlight(obs, action, termination, False, steps, spent, steps_info)
        if max_steps is not None and episode.steps >= max_steps:
            return EpisodeFlight(obs, action, None, True, steps, spent, steps_info)


@dataclass
class BatchFlight:
    """How a batch's flight ended: each row's termination (None: cut by the step limit)."""

    terminations: list[str | None]
    steps: int
    decision_s: float
    ended_at: list[int] = field(default_factory=list)


def fly_batch(
    task: AscentTask | Ascent3DTask,
    batch: EpisodeBatch | EpisodeBatch3D,
    policy: Callable[[np.ndarray], np.ndarray],
    rngs: Sequence[np.random.Generator],
    *,
    max_steps: int | None = None,
) -> BatchFlight:
    """Fly every row of ``batch`` with a batched policy until each ends or hits ``max_steps``.

    A row that ends is not restarted: it stays frozen (its observation is still passed to the
    policy, so row ``i`` of the policy's memory stays episode ``i``) and is no longer stepped.
    """
    n = batch.n
    terminations: list[str | None] = [None] * n
    active = np.ones(n, dtype=bool)
    obs = task.observe_rows(batch, rngs)
    spent, steps = 0.0, 0
    while active.any():
        t0 = time.perf_counter()
        actions = policy(obs)
        spent += time.perf_counter() - t0
        steps += 1
        report = task.step_rows(batch, task.action_rows(actions, n), np.flatnonzero(active))
        for i, termination in zip(report.ended.tolist(), report.terminations, strict=True):
            terminations[i] = termination
            active[i] = False
        if max_steps is not None:
            active &= batch.steps < max_steps
        obs = task.observe_rows(batch, rngs)
    return BatchFlight(terminations, steps, spent)
