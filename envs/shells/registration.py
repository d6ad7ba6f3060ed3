"""Registration of the ascent environments with Gymnasium (the shell layer's only side effect)."""

from __future__ import annotations

import gymnasium

from ascent_gym.envs import ENV_ID, MAX_EPISODE_STEPS
from ascent_gym.envs.task.scenarios import DEFAULT_SCENARIO, DEFAULT_SCENARIO_3D

#: The 3-D task's id (:class:`~ascent_gym.envs.shells.ascent3d.Ascent3DEnv`).
ENV_ID_3D = "Ascent3DEnv-v0"


def register_envs() -> None:
    """Register ``AscentEnv-v0`` and ``Ascent3DEnv-v0`` (single and native vector env), once."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="ascent_gym.envs.shells.ascent:AscentEnv",
            vector_entry_point="ascent_gym.envs.shells.ascent_vector:AscentVectorEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs={"scenario": DEFAULT_SCENARIO},
        )
    if ENV_ID_3D not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID_3D,
            entry_point="ascent_gym.envs.shells.ascent3d:Ascent3DEnv",
            vector_entry_point="ascent_gym.envs.shells.ascent3d:Ascent3DVectorEnv",
            max_episode_steps=MAX_EPISODE_STEPS,
            kwargs={"scenario": DEFAULT_SCENARIO_3D},
        )
