"""Physics, scenarios, targeting and the Gymnasium environments of ascent-gym.

Importing this package registers ``AscentEnv-v0`` (single env and native vector env) with
Gymnasium; the physics modules themselves do not import gymnasium.
"""

import gymnasium

from ascent_gym.envs.scenarios import DEFAULT_SCENARIO

ENV_ID = "AscentEnv-v0"
MAX_EPISODE_STEPS = 1500

if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ENV_ID,
        entry_point="ascent_gym.envs.ascent:AscentEnv",
        vector_entry_point="ascent_gym.envs.ascent_vector:AscentVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
        kwargs={"scenario": DEFAULT_SCENARIO},
    )
