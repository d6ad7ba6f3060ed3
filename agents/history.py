"""An agent's memory of its last decisions' observations: the observation history.

A fault the guidance does not know (a lagging actuator, an exhaust velocity off its nominal
value) does not show in one observation of the state; it shows in how the state moved between
decisions. A feed-forward policy given its last ``frames`` observations can see that, at the
cost of a ``frames`` times larger input (issue 17 asks for a recurrent policy *or* a history;
the history keeps the shipped format a plain MLP, loaded and checked as every other agent).

Training stacks with stable-baselines3's ``VecFrameStack`` over the training env (before
``VecNormalize``, so the statistics are those of the stacked input). :class:`ObservationHistory`
is its rule written for evaluation, row by row: at an episode's start the history is zeros and
the first observation fills the newest slot; each later decision shifts the history by one
observation and appends the new one, newest last. At evaluation it is updated at exactly the
instants SB3 saw an observation in training: every decision instant of a holding agent, every
step of a residual agent inside its window (:class:`~ascent_gym.agents.ppo.PPOAgent`).
"""

from __future__ import annotations

import numpy as np

from ascent_gym.baselines.policy import check_mask

#: The most observations a history may hold (a bound on the input size an agent file may ask for).
MAX_FRAMES = 64


def check_frames(frames: object, where: str) -> int:
    """``frames`` as an int in ``[1, MAX_FRAMES]`` (1: no history), or a one-line ValueError."""
    if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= MAX_FRAMES:
        raise ValueError(
            f"{where}: observation_history = {frames!r} must be an integer in [1, {MAX_FRAMES}]"
        )
    return frames


class ObservationHistory:
    """The last ``frames`` decision observations of each row, flattened oldest first.

    Parameters
    ----------
    frames : int
        Observations kept (at least 1; 1 is the observation itself).
    size : int
        Length of one observation.
    """

    def __init__(self, frames: int, size: int) -> None:
        self.frames = check_frames(frames, "ObservationHistory")
        self.size = int(size)
        self._stack: np.ndarray | None = None
        self._fresh: np.ndarray | None = None  # rows whose episode has seen no decision yet

    def _ensure(self, rows: int) -> None:
        if self._stack is None or self._stack.shape[0] != rows:
            self._stack = np.zeros((rows, self.frames * self.size), dtype=np.float32)
            self._fresh = np.ones(rows, dtype=bool)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Start the rows in ``mask`` (every row for None) afresh: zeros, as ``VecFrameStack``."""
        mask = check_mask(mask)
        if self._stack is None or (mask is not None and mask.shape[0] != self._stack.shape[0]):
            self._stack = None  # a new batch: allocated afresh by the next push
            return
        rows = slice(None) if mask is None else mask
        self._stack[rows] = 0.0
        self._fresh[rows] = True

    def push(self, observation: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """Append each row's ``observation`` where ``rows`` (every row for None); the stacks.

        A row's first push of an episode leaves zeros before the observation, as
        ``VecFrameStack`` does at a reset; a later one drops the oldest observation.
        """
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float32))
        self._ensure(obs.shape[0])
        take = np.ones(obs.shape[0], dtype=bool) if rows is None else np.asarray(rows, dtype=bool)
        shifted = np.roll(self._stack, -self.size, axis=1)
        shifted[self._fresh] = 0.0
        shifted[:, -self.size :] = obs
        self._stack = np.where(take[:, None], shifted, self._stack)
        self._fresh = self._fresh & ~take
        return self._stack

    @property
    def stacked(self) -> np.ndarray:
        """The current histories, one row each (zeros before any push)."""
        if self._stack is None:
            raise RuntimeError("ObservationHistory.stacked before any observation was pushed")
        return self._stack
