"""The residual agent's training env on the native vector env: ``ResidualWindowEnv``, batched.

:class:`ResidualSB3VecEnv` is an SB3 ``VecEnv`` of ``n`` sub-environments whose row ``i``
flies what ``DummyVecEnv`` over :class:`~ascent_gym.agents.residual.ResidualWindowEnv` flies in
its ``i``-th env: the guidance alone up to the window (an episode that ends before it is flown
again), then one agent decision per SB3 step, ``residual_action(base, a, scale)``, with
same-step autoreset as :class:`~ascent_gym.agents.sb3_vec.AscentSB3VecEnv`.

Why several rows per sub-environment. The guidance-only flight to the window is ~17 of every
18 steps flown, and episodes end at different SB3 steps, so flying each new episode alone when
its row ends would step the batch a few rows at a time, slower than single envs. Instead the
native batch has ``SLOTS * n`` rows: sub-environment ``i`` owns rows ``i, n + i, 2 n + i, ...``,
one flying its current episode in the window, the others its next episodes, in order; each is
drawn as soon as its row is free and flown towards its window in the same batch steps as every
other env's next episodes, so a batch step flies many rows and an env seldom waits for one.
The rows of an env share one generator and draw in episode order, so the episodes are the single
env's: when one ends before its window, the generator goes back to where it was before the
next draw, that episode draws again and the later ones are drawn again after it. This needs a
generator that nothing but an episode's start draws from, so the env refuses observation noise
and navigation errors (their draws in the current episode would come after the next one's
start).

The guidance's memory is per row and advances with every call; the policy interface has no row
mask, so a call on some rows swaps in a memory of those rows only (:func:`call_rows`): the
guidance then computes on exactly the rows a single env would, one row on its float path.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ascent_gym.agents.residual import DEFAULT_WINDOW_S, residual_action, residual_base
from ascent_gym.agents.sb3_vec import NativeBatchVecEnv
from ascent_gym.envs.task.inputs import require_actions

#: Rows per env of the native batch: the current episode and the next ones, flown to their
#: windows together. The batch steps of the flight per decision fall as 1 / (SLOTS - 1);
#: measured on 16 envs (env alone, 2 cores): 6,300 decisions/s at 4, 10,900 at 8, 12,200 at 12.
SLOTS = 8


def call_rows(policy: Any, observations: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """The batched ``policy``'s actions on ``observations[rows]``, advancing only those rows.

    ``policy`` keeps its rows in a dataclass of arrays ``_memory`` (the mass-law's and UPFG's):
    the rows' memory is taken out, the policy called on them alone, and written back.
    """
    full = policy._memory
    if full is None:
        raise RuntimeError("call_rows needs the policy's memory: call it once on every row")
    fields = vars(full)
    policy._memory = type(full)(**{name: value[rows] for name, value in fields.items()})
    try:
        actions = policy(observations[rows])
        for name, value in vars(policy._memory).items():
            fields[name][rows] = value
    finally:
        policy._memory = full
    return actions


def draws_only_at_starts(task: Any) -> bool:
    """Whether ``task``'s episodes draw from their generator only at their start.

    No observation noise and no navigation error: the condition of the episode order of
    :class:`ResidualSB3VecEnv`.
    """
    config = task.config
    return not config.observation_noise > 0.0 and config.scenario.navigation is None


class ResidualSB3VecEnv(NativeBatchVecEnv):
    """``DummyVecEnv`` over ``ResidualWindowEnv``, on the native batch (module docstring).

    Parameters
    ----------
    env : AscentVectorEnv or Ascent3DVectorEnv
        The native batch, of ``slots * n`` rows for ``n`` sub-environments.
    residual_scale, window_s, base
        As :class:`~ascent_gym.agents.residual.ResidualWindowEnv`'s.
    slots : int
        Rows per sub-environment: its current episode and the ``slots - 1`` next ones.

    Notes
    -----
    The batch's step limit (``max_episode_steps``) counts every step flown, the single env's
    ``TimeLimit`` only the decisions (its flight to the window bypasses it), and a flight cut
    by the limit is flown again here: the same while a burn is shorter than the limit (the
    registration's 1500 steps against a ~360-step burn at the default 1 s interval).

    Raises
    ------
    ValueError
        For fewer than 2 slots or a batch that is not a multiple of them, a scale or window
        out of range, observation noise or a navigation error.
    """

    def __init__(
        self,
        env: Any,
        residual_scale: float,
        window_s: float = DEFAULT_WINDOW_S,
        base: str = "mass-law",
        slots: int = SLOTS,
    ) -> None:
        if slots < 2 or env.num_envs % slots:
            raise ValueError(
                f"the native batch needs {slots} (>= 2) rows per env, got {env.num_envs}"
            )
        if not (0.0 < residual_scale <= 1.0) or not window_s > 0.0:
            raise ValueError(f"residual_scale = {residual_scale!r} must be in (0, 1], window_s > 0")
        if not draws_only_at_starts(env.task):
            raise ValueError(
                "the vector residual env needs a generator drawn only at episode starts: "
                "no observation noise or navigation error (use DummyVecEnv)"
            )
        n = env.num_envs // slots
        self.env = env
        super().__init__(n, env.single_observation_space, env.single_action_space)
        self.residual_scale = float(residual_scale)
        self.window_s = float(window_s)
        self.slots = slots
        self.base = residual_base(base, env.task, batched=True)
        rows = env.num_envs
        self._action_shape = tuple(env.single_action_space.shape)
        #: Each env's rows in episode order: the current episode's first.
        self._order = np.arange(rows).reshape(slots, n).T.copy()
        self._flying = np.zeros(rows, dtype=bool)  # flown by the guidance, not yet in the window
        self._pending = np.zeros(rows, dtype=bool)  # waiting to draw an episode
        #: The generator's state before each row's draw (to draw again from there).
        self._drawn_from: list[Any] = [None] * rows
        self._obs = np.zeros((rows, *env.single_observation_space.shape), dtype=np.float32)
        self._base_action = np.zeros((rows, *self._action_shape), dtype=np.float32)
        self._actions: np.ndarray | None = None

    # ---- rows ------------------------------------------------------------------------------
    def _share_generators(self) -> None:
        """Every row of env ``i`` draws from row ``i``'s generator (one generator per env)."""
        rngs = self.env._rngs
        for row in range(self.num_envs, self.env.num_envs):
            rngs[row] = rngs[row % self.num_envs]

    def _mask(self, rows: np.ndarray) -> np.ndarray:
        mask = np.zeros(self.env.num_envs, dtype=bool)
        mask[rows] = True
        return mask

    def _start(self, rows: np.ndarray) -> None:
        """Start a new episode on ``rows`` (from their generators); its guidance forgets them."""
        mask = self._mask(rows)
        obs, _ = self.env.reset(options={"reset_mask": mask})
        self._obs[mask] = obs[mask]
        self._flying |= mask
        self._pending &= ~mask
        self.base.reset(mask)

    def _draw(self) -> None:
        """Start every pending row, each env's in episode order (one row per env at a time).

        The draw is ahead of time: an episode ahead that ends before its window must draw
        again before the later ones, which :meth:`_redraw` then takes back.
        """
        rngs = self.env._rngs
        while True:
            pending = self._pending[self._order]
            envs = np.flatnonzero(pending.any(axis=1))
            if envs.size == 0:
                return
            rows = self._order[envs, pending[envs].argmax(axis=1)]
            for i, row in zip(envs.tolist(), rows.tolist(), strict=True):
                self._drawn_from[row] = rngs[i].bit_generator.state
            self._start(rows)

    def _redraw(self, ended: np.ndarray) -> None:
        """Episodes ``ended`` before their windows: draw again, and the later ones after them.

        The generator goes back to where it was before the first later draw, so the draws are
        the single env's: each episode, then (if it ended before its window) its second draw.
        """
        rngs = self.env._rngs
        mask = self._mask(ended)[self._order]
        first = mask.argmax(axis=1)
        envs = np.flatnonzero(mask.any(axis=1))
        for i in envs.tolist():
            later = self._order[i, first[i] + 1 :]
            drawn = later[~self._pending[later]]
            if drawn.size:
                rngs[i].bit_generator.state = self._drawn_from[drawn[0]]
            self._flying[later] = False
            self._pending[later] = True
        self._start(self._order[envs, first[envs]])
        self._draw()

    def _fly_to_windows(self, needed: np.ndarray) -> None:
        """Fly the guidance on every flying row until the rows ``needed`` are in their windows.

        Each row is ``ResidualWindowEnv.reset``'s flight: the guidance's action, then the
        window check, then the step; an episode that ends before its window starts again.
        """
        zeros = np.zeros((self.env.num_envs, *self._action_shape), dtype=np.float32)
        while self._flying[needed].any():
            flying = np.flatnonzero(self._flying)
            action = call_rows(self.base, self._obs, flying)
            arrived = self.base.time_to_go_s[flying] < self.window_s
            self._base_action[flying[arrived]] = action[arrived]
            self._flying[flying[arrived]] = False
            step = flying[~arrived]
            if step.size == 0:
                continue
            actions = zeros.copy()
            actions[step] = action[~arrived]
            obs, _, terminated, truncated, _ = self.env.step(actions, rows=self._mask(step))
            self._obs[step] = obs[step]
            ended = step[(terminated | truncated)[step]]
            if ended.size:
                self._redraw(ended)

    def _switch(self, envs: np.ndarray) -> None:
        """Envs ``envs`` go on to their next episode; the row freed waits to draw a later one."""
        freed = self._order[envs, 0]
        self._order[envs] = np.roll(self._order[envs], -1, axis=1)
        self._pending[freed] = True
        self._draw()
        self._fly_to_windows(self._order[envs, 0])

    # ---- VecEnv ----------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        """Reset every env (with the seeds given to :meth:`seed`, if any): first observations.

        Without seeds each env goes on to its next episode, the one its generator draws next.
        """
        n = self.num_envs
        if self.env._started.all() and not any(s is not None for s in self._seeds):
            self._switch(np.arange(n))
        else:
            seeds = list(self._seeds) if any(s is not None for s in self._seeds) else [None] * n
            # every row starts (a step needs them all started); the rows after the first of
            # each env draw their first episode in turn, once the ones ahead are in the window
            obs, _ = self.env.reset(seed=seeds + [None] * (self.env.num_envs - n))
            self._share_generators()
            self._obs[:] = obs
            self._order = np.arange(self.env.num_envs).reshape(self.slots, n).T.copy()
            self._flying[:] = False
            self._flying[:n] = True
            self._pending[:] = True
            self._pending[:n] = False
            if self.base._memory is None:  # one call on every row creates the memory
                self.base(self._obs)
            self.base.reset(np.ones(self.env.num_envs, dtype=bool))
            self._draw()
            self._fly_to_windows(np.arange(n))
        self._reset_seeds()
        return self._obs[self._order[:, 0]].copy()

    def step_async(self, actions: np.ndarray) -> None:
        """Store the agent's residuals (checked as ``ResidualWindowEnv.step`` checks them)."""
        self._actions = require_actions(
            np.asarray(actions).reshape(self.num_envs, *self._action_shape),
            (self.num_envs, *self._action_shape),
        ).astype(np.float32)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """One decision of every env; the envs whose episode ended go on to their next one."""
        assert self._actions is not None
        n = self.num_envs
        cur = self._order[:, 0].copy()
        actions = np.zeros((self.env.num_envs, *self._action_shape), dtype=np.float32)
        actions[cur] = residual_action(self._base_action[cur], self._actions, self.residual_scale)
        obs, reward, terminated, truncated, info = self.env.step(actions, rows=self._mask(cur))
        self._obs[cur] = obs[cur]
        done = (terminated | truncated)[cur]
        infos: list[dict[str, Any]] = [{} for _ in range(n)]
        for i in np.flatnonzero(done):
            r = cur[i]
            infos[i]["terminal_observation"] = obs[r].copy()
            infos[i]["TimeLimit.truncated"] = bool(truncated[r] and not terminated[r])
            for key in ("insertion_error_km", "termination"):
                if key in info and info.get("_" + key, np.zeros(0, bool))[r]:
                    infos[i][key] = info[key][r]
        going = cur[~done]
        if going.size:
            self._base_action[going] = call_rows(self.base, self._obs, going)
        rewards = reward[cur].astype(np.float32)
        if done.any():
            self._switch(np.flatnonzero(done))
        return self._obs[self._order[:, 0]].copy(), rewards, done, infos
