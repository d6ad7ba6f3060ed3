"""The Gymnasium spaces of the ascent envs (the task core knows only shapes and bounds)."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from ascent_gym.envs.task.codec import OBSERVATION_BOUND, OBSERVATION_SIZE


def observation_space() -> spaces.Box:
    """The observation space of one environment: the codec's size and bounds, float32."""
    return spaces.Box(-OBSERVATION_BOUND, OBSERVATION_BOUND, (OBSERVATION_SIZE,), np.float32)


def action_space() -> spaces.Box:
    """The action space of one environment: the pitch command over its limit, in [-1, 1]."""
    return spaces.Box(-1.0, 1.0, (1,), np.float32)
