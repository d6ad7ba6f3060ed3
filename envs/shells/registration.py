"""Registration of the ascent environments with Gymnasium (the shell layer's only side effect)."""

from __future__ import annotations

import gymnasium

from ascent_gym.envs import ENV_ID, MAX_EPISODE_STEPS
from ascent_gym.envs.task.scenarios import DEFAULT_SCENARIO


def register_envs() -> None:
    """Register ``AscentEnv-v0`` (single env and native vector env), once."""
    if ENV_ID in gymnasium.registry:
        return
    gymnasium.register(
        id=ENV_ID,
        entry_point="ascent_gym.envs.shells.ascent:AscentEnv",
        vector_entry_point="ascent_gym.envs.shells.ascent_vector:AscentVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
        kwargs={"scenario": DEFAULT_SCENARIO},
    )
