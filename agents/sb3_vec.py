"""stable-baselines3 ``VecEnv`` over the native ``AscentVectorEnv`` (or ``Ascent3DVectorEnv``).

SB3 expects same-step autoreset (the observation returned for a finished sub-environment is the
first of its next episode, the last one is in ``info["terminal_observation"]``); the native env
uses Gymnasium 1.x next-step autoreset. The adapter resets finished sub-environments at once
(``reset_mask``), continuing each sub-environment's generator, and reports
``TimeLimit.truncated`` as SB3 does. (The residual agent trains on
:class:`ascent_gym.agents.residual.ResidualWindowEnv` instead.)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv


class AscentSB3VecEnv(VecEnv):
    """SB3 view of an ``AscentVectorEnv`` (see the module docstring).

    Parameters
    ----------
    env : AscentVectorEnv
        The native batch.
    """

    def __init__(self, env: Any) -> None:
        self.env = env
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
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
        """Step the batch; reset finished sub-environments in the same call."""
        assert self._actions is not None and self._obs is not None
        obs, rewards, terminated, truncated, info = self.env.step(self._actions)
        done = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):
            infos[i]["terminal_observation"] = obs[i].copy()
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            for key in ("insertion_error_km", "termination"):
                if key in info and info.get("_" + key, np.zeros(0, bool))[i]:
                    infos[i][key] = info[key][i]
        if done.any():
            fresh, _ = self.env.reset(options={"reset_mask": done})
            obs = np.where(done[:, None], fresh, obs)
        self._obs = obs
        return obs, rewards.astype(np.float32), done, infos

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
