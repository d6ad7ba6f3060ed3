"""stable-baselines3 ``VecEnv`` over the native ``AscentVectorEnv`` (or ``Ascent3DVectorEnv``).

SB3 expects same-step autoreset (the observation returned for a finished sub-environment is the
first of its next episode, the last one is in ``info["terminal_observation"]``); the native env
uses Gymnasium 1.x next-step autoreset. The adapter resets finished sub-environments at once
(``reset_mask``), continuing each sub-environment's generator, and reports
``TimeLimit.truncated`` as SB3 does.

With a decision schedule (``hold``) one SB3 step is one decision of every sub-environment:
each row holds its action for its own hold length (:func:`~ascent_gym.agents.action_hold.
hold_steps`, the rule of :class:`~ascent_gym.agents.action_hold.HoldActionEnv`), the batch
stepping only the rows still holding, and gets the sum of the rewards over its held steps; so
row ``i`` flies what ``DummyVecEnv`` over ``HoldActionEnv`` flies in its ``i``-th env, at the
native batch's speed. ``yaw_authority_rad`` maps a 3-D agent's yaw output as
:class:`~ascent_gym.agents.action_hold.YawAuthorityEnv` does. (The residual agent trains on
:class:`ascent_gym.agents.residual.ResidualWindowEnv` instead.)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from ascent_gym.agents.action_hold import (
    HoldSchedule,
    check_hold,
    hold_steps,
    yaw_authority_action,
)


class NativeBatchVecEnv(VecEnv):
    """The SB3 ``VecEnv`` plumbing shared by the adapters over one native batch ``self.env``.

    The batch is one object, not ``num_envs`` Gymnasium envs: attributes and methods are the
    batch's, and no sub-environment carries a wrapper.
    """

    env: Any

    def close(self) -> None:
        """Nothing to release."""

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """The native env's attribute, once per selected sub-environment."""
        return [getattr(self.env, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        """Set an attribute on the native env."""
        setattr(self.env, attr_name, value)

    def env_method(
        self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any
    ) -> list[Any]:
        """Call a method of the native env."""
        return [getattr(self.env, method_name)(*args, **kwargs)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        """Sub-environments carry no Gymnasium wrappers."""
        return [False] * len(self._indices(indices))

    def _indices(self, indices: Any) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return list(indices)


class AscentSB3VecEnv(NativeBatchVecEnv):
    """SB3 view of an ``AscentVectorEnv`` (see the module docstring).

    Parameters
    ----------
    env : AscentVectorEnv
        The native batch.
    hold : HoldSchedule, optional
        The decision schedule (None: one decision per env step).
    yaw_authority_rad : float, optional
        The yaw a 3-D agent's full yaw output commands (None: the env's yaw limit).
    """

    def __init__(
        self,
        env: Any,
        hold: HoldSchedule | None = None,
        yaw_authority_rad: float | None = None,
    ) -> None:
        self.env = env
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self.hold = hold
        self.control_interval_s = float(env.task.control_interval_s)
        if hold is not None:
            check_hold(hold, self.control_interval_s)
        self.yaw_limit_rad = getattr(env.task.config, "yaw_limit_rad", None)
        if yaw_authority_rad is not None and not (
            self.yaw_limit_rad is not None and 0 < yaw_authority_rad <= self.yaw_limit_rad
        ):
            raise ValueError(
                f"yaw_authority_rad = {yaw_authority_rad!r} must lie in (0, the env's yaw "
                f"limit {self.yaw_limit_rad!r}] on a 3-D env"
            )
        self.yaw_authority_rad = yaw_authority_rad
        self._actions: np.ndarray | None = None
        self._obs: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        """Reset every sub-environment (with the seeds given to :meth:`seed`, if any)."""
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        obs, _ = self.env.reset(seed=seeds)
        self._reset_seeds()
        self._obs = obs
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Store the agent's actions."""
        self._actions = np.asarray(actions, dtype=np.float32).reshape(
            self.num_envs, *self.action_space.shape
        )

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """One decision of every row (held per the schedule); reset finished rows at once."""
        assert self._actions is not None and self._obs is not None
        n = self.num_envs
        actions = self._actions
        if self.yaw_authority_rad is not None:
            actions = yaw_authority_action(actions, self.yaw_authority_rad, self.yaw_limit_rad)
        if self.hold is None:
            steps = np.ones(n, dtype=np.int64)
        else:
            steps = hold_steps(self.hold, self.env.task.codec, self._obs, self.control_interval_s)
        rewards = np.zeros(n)
        done = np.zeros(n, dtype=bool)
        infos: list[dict[str, Any]] = [{} for _ in range(n)]
        active = steps > 0
        obs = self._obs
        taken = 0
        while active.any():
            obs_k, reward, terminated, truncated, info = self.env.step(actions, rows=active)
            obs = np.where(active[:, None], obs_k, obs)
            rewards += reward
            ended = active & (terminated | truncated)
            for i in np.flatnonzero(ended):
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                for key in ("insertion_error_km", "termination"):
                    if key in info and info.get("_" + key, np.zeros(0, bool))[i]:
                        infos[i][key] = info[key][i]
            done |= ended
            taken += 1
            active &= ~ended & (taken < steps)
        if done.any():
            fresh, _ = self.env.reset(options={"reset_mask": done})
            obs = np.where(done[:, None], fresh, obs)
        self._obs = obs
        return obs, rewards.astype(np.float32), done, infos
