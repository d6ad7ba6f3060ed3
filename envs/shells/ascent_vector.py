"""``AscentVectorEnv``: ``num_envs`` ascent environments stepped as one batch on the shared core.

``gym.make_vec("AscentEnv-v0", num_envs=N, vectorization_mode="vector_entry_point")``. The
physics of all sub-environments is one
:func:`~ascent_gym.envs.physics.dynamics.propagate_planar_batch`
call per step (no Python loop over the physics); only the sub-environments that end or reset in
a step go through the per-episode functions of :mod:`ascent_gym.envs.task.episode`, the same ones
``AscentEnv`` uses, so sub-environment ``i`` reproduces ``AscentEnv`` with the same seed and
actions bit for bit.

Semantics (Gymnasium 1.x): autoreset mode ``NEXT_STEP`` (the step after an episode ends resets
that sub-environment, ignores its action and returns reward 0); ``info`` in the vector-dict
convention (``info[key]`` an array, ``info["_" + key]`` the mask of sub-environments that report
it); ``reset(seed=[s0, s1, ...])`` seeds sub-environment ``i`` with ``s_i`` and
``reset(seed=s)`` with ``s + i``, as ``SyncVectorEnv`` does; truncation after
``max_episode_steps`` (the registration's 1500; a limit that can cut a burn short, as at
control intervals below 1 s, warns at construction with the limit that covers every burn).
Rendering is not supported in the batch.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ascent_gym.envs.physics.dynamics import PlanarState, propagate_planar_batch
from ascent_gym.envs.shells.spaces import observation_space
from ascent_gym.envs.task.codec import OBSERVATION_SIZE, ObservationCodec
from ascent_gym.envs.task.config import AscentConfig, make_config
from ascent_gym.envs.task.episode import (
    cos_sin_batch,
    end_of_episode,
    initial_command,
    reset_info,
    start_episode,
    step_limit_warning,
    termination_of,
)
from ascent_gym.envs.task.ignition import EpisodeStart, plan_ignition
from ascent_gym.envs.task.inputs import require_actions, require_seed

_STEP_KEYS = (
    "time_s",
    "altitude_m",
    "downrange_rad",
    "radial_speed_m_s",
    "horizontal_speed_m_s",
    "mass_kg",
    "pitch_rad",
)


def _add(info: dict[str, Any], key: str, index: int, value: Any, n: int) -> None:
    """Put ``value`` of sub-environment ``index`` into the vector-dict ``info``."""
    if isinstance(value, dict):
        sub = info.setdefault(key, {})
        for k, v in value.items():
            _add(sub, k, index, v, n)
    else:
        if key not in info:
            if isinstance(value, str):
                info[key] = np.full(n, None, dtype=object)
            else:
                info[key] = np.zeros(n, dtype=np.float64)
        info[key][index] = value
    mask = info.setdefault("_" + key, np.zeros(n, dtype=bool))
    mask[index] = True


class AscentVectorEnv(VectorEnv):
    """A batch of :class:`~ascent_gym.envs.shells.ascent.AscentEnv` (see the module docstring).

    Spaces, rewards and ``info`` keys are the single env's, batched: the reward of each
    sub-environment is the weighted sum of its (unweighted) ``info["reward_terms"]``, paid at
    the end of its episode (see ``AscentEnv``'s Rewards section); ``info["reward_terms"]`` is a
    dict of arrays, masked like every other key.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": [],
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        **options: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"option num_envs = {num_envs!r} must be a positive integer")
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, int)
            or max_episode_steps < 1
        ):
            raise ValueError(
                f"option max_episode_steps = {max_episode_steps!r} must be a positive integer"
            )
        if render_mode is not None:
            raise ValueError("option render_mode: the vector env does not render; use AscentEnv")
        self.render_mode = None
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        self.config: AscentConfig = make_config(options)
        sc = self.config.scenario
        self.plan = plan_ignition(sc)
        message = step_limit_warning(self.config, max_episode_steps, self.plan.burn_time_s)
        if message:
            gym.logger.warn("%s", message)  # the message is not a format string
        self.codec = ObservationCodec.for_scenario(
            sc, self.config.pitch_limit_rad, self.plan.burn_time_s
        )
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.single_observation_space = observation_space()
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._cutoff = sc.cutoff_rule
        n = num_envs
        self._states = np.zeros((n, 5))
        self._time = np.zeros(n)
        self._steps = np.zeros(n, dtype=np.int64)
        self._command = np.zeros(n)
        self._thrust = np.zeros(n)
        self._mdot = np.zeros(n)
        self._pointing = np.zeros(n)
        self._engine_on = np.ones(n, dtype=bool)
        self._autoreset = np.zeros(n, dtype=bool)
        self._started = np.zeros(n, dtype=bool)  # stepping before reset is an error
        self._rngs: list[np.random.Generator] = [np.random.default_rng() for _ in range(n)]

    # --------------------------------------------------------------------------------------
    def _start(self, i: int, options: dict[str, Any] | None, info: dict[str, Any]) -> None:
        start: EpisodeStart = start_episode(self.config, self._rngs[i], options)
        self._states[i] = start.state
        self._time[i] = 0.0
        self._steps[i] = 0
        self._command[i] = initial_command(self.config, start)
        self._thrust[i] = start.thrust_n
        self._mdot[i] = start.mass_flow_kg_s
        self._pointing[i] = start.pointing_error_rad
        self._engine_on[i] = True
        for key, value in reset_info(start).items():
            _add(info, key, i, value, self.num_envs)

    def _observe(self) -> np.ndarray:
        s = self._states
        accel = np.where(self._engine_on, self._thrust / s[:, 4], 0.0)
        obs = self.codec.encode_batch(
            s[:, 0], s[:, 2], s[:, 3], s[:, 4], accel, self._command, self._time
        )
        sigma = self.config.observation_noise
        if sigma > 0.0:
            noise = np.stack([rng.normal(0.0, sigma, OBSERVATION_SIZE) for rng in self._rngs])
            obs = (obs + noise).astype(np.float32)
        return obs

    def _step_info(self, info: dict[str, Any], pitch: np.ndarray) -> None:
        s = self._states
        values = (
            self._time,
            s[:, 0] - self.config.scenario.body.radius_m,
            s[:, 1],
            s[:, 2],
            s[:, 3],
            s[:, 4],
            pitch,
        )
        for key, value in zip(_STEP_KEYS, values, strict=True):
            info[key] = np.array(value, dtype=np.float64)
            info["_" + key] = np.ones(self.num_envs, dtype=bool)

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-environment (or those in ``options["reset_mask"]``)."""
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool | np.bool_):
            first = require_seed(seed)
            assert first is not None
            seeds = [first + i for i in range(n)]
        else:
            try:
                seeds = [require_seed(s) for s in seed]
            except TypeError as err:  # not a sequence, or an entry that is not an integer
                raise TypeError(
                    f"reset seed must be an integer or a list of {n} integers, got {seed!r} ({err})"
                ) from None
            if len(seeds) != n:
                raise ValueError(f"reset seed list has {len(seeds)} entries for {n} envs")
        mask = np.ones(n, dtype=bool)
        if options and "reset_mask" in options:
            options = dict(options)
            mask = np.asarray(options.pop("reset_mask"), dtype=bool)
            if mask.shape != (n,):
                raise ValueError(f"reset_mask must have shape ({n},), got {mask.shape}")
        info: dict[str, Any] = {}
        for i in np.flatnonzero(mask):
            if seeds[i] is not None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
            self._start(int(i), options, info)
            self._autoreset[i] = False
            self._started[i] = True
        pitch = self._command + self._pointing
        self._step_info(info, pitch)
        return self._observe(), info

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-environment one control interval (autoreset on the next step)."""
        n = self.num_envs
        if not self._started.all():
            raise RuntimeError(
                f"sub-environment(s) {np.flatnonzero(~self._started).tolist()} never reset: "
                "call reset() before step()"
            )
        a = require_actions(actions, (n, 1))
        info: dict[str, Any] = {}
        rewards = np.zeros(n)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        resetting = self._autoreset.copy()
        active = ~resetting
        idx = np.flatnonzero(active)
        limit = self.config.pitch_limit_rad
        self._command[idx] = np.clip(a[idx, 0], -1.0, 1.0) * limit
        pitch = self._command + self._pointing
        if idx.size:
            cos_p, sin_p = cos_sin_batch(pitch[idx])
            res = propagate_planar_batch(
                self._states[idx],
                self.config.scenario.control_interval_s,
                thrust_n=self._thrust[idx],
                mass_flow_kg_s=self._mdot[idx],
                dry_mass_kg=self.config.scenario.vehicle.dry_mass_kg,
                cos_pitch=cos_p,
                sin_pitch=sin_p,
                mu_m3_s2=self.config.scenario.body.mu_m3_s2,
                substeps=self.config.substeps,
                cutoff=self._cutoff,
            )
            self._states[idx] = res.states
            self._time[idx] += res.elapsed_s
            self._steps[idx] += 1
            # The same expression as episode.termination_of, so both envs round alike.
            altitude = res.states[:, 0] - self.config.scenario.body.radius_m
            ended = (res.events != 0) | (altitude < self.config.altitude_floor_m)
            for j in np.flatnonzero(ended):
                i = int(idx[j])
                termination = termination_of(self.config, int(res.events[j]), res.states[j, 0])
                assert termination is not None
                terminated[i] = True
                self._engine_on[i] = False
                reward, end = end_of_episode(
                    self.config, PlanarState(*self._states[i]), float(self._time[i]), termination
                )
                rewards[i] = reward
                for key, value in end.items():
                    _add(info, key, i, value, n)
            if self.max_episode_steps is not None:
                # As TimeLimit: a step that ends the episode on the limit step is both.
                truncated[idx] = self._steps[idx] >= self.max_episode_steps
        for i in np.flatnonzero(resetting):
            self._start(int(i), None, info)  # as SyncVectorEnv: autoreset without options
        pitch = self._command + self._pointing
        self._step_info(info, pitch)
        obs = self._observe()
        self._autoreset = terminated | truncated
        return obs, rewards, terminated, truncated, info
