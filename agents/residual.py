"""The residual agents' environment: PPO corrects a guidance law in its terminal window.

The planar agent corrects the mass-law guidance; the 3-D agent corrects UPFG, in pitch and
yaw (:data:`RESIDUAL_BASES`). What follows is said of the mass-law; UPFG's terminal phase
(velocity feedback under 6 s to go, :mod:`ascent_gym.baselines.upfg`) is where its error
comes from in the same way.

``action = mass-law pitch + residual_scale * a`` (action units, 1 = the pitch limit), with the
agent acting only while the guidance's time to go (its last inner-loop ``t_b``) is below
``window_s``; before that the guidance flies alone (``a = 0``).

Why a window. The mass-law's inner loop re-targets every second, so a correction made early
in the burn is undone by the next update; what the guidance cannot correct is the end: when
``t_b < 10 s`` it holds its mean pitch open-loop to cutoff, and a pointing bias or thrust error
over the hold is the dominant insertion error (measured on falcon9-leo200, 300 dispersed
episodes: median 0.140 km with the document's 10 s hold, 0.022 km if the guidance kept updating to
2 s). A residual acting over the whole burn gives PPO one informative decision in ~35 and its
corrections drift at random (measured: 2 M steps left it no better than the guidance); acting
only in the window, every decision matters. The same rule applies at evaluation
(:class:`ascent_gym.agents.ppo.PPOAgent`), so the agent is evaluated as trained.

:class:`ResidualWindowEnv` wraps one ``AscentEnv``: ``reset`` flies the guidance alone up to
the window and returns the first observation in it, so SB3 sees only the agent's decisions
(an episode that ends before its window, which the guidance's nominal flights never do, is
flown again from the env's generator). That pre-window flight is the project's one episode
loop, :func:`~ascent_gym.envs.task.flight.fly_episode`, on the env's own task, episode and
generator, so the env stays in step with it. Its steps bypass the ``TimeLimit`` wrapper's
counter (the step limit counts the agent's decisions), which never matters at the default
control interval: the whole burn is far shorter than the limit.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ascent_gym.envs.task.flight import fly_episode
from ascent_gym.envs.task.inputs import require_actions

#: Default window: the mass-law document's 10 s hold and 10 s of closed-loop flight before it.
DEFAULT_WINDOW_S = 20.0
#: The guidance laws a residual agent may correct (the metadata's ``residual_base``).
RESIDUAL_BASES = ("mass-law", "upfg")


def residual_base(name: str, task: Any, batched: bool) -> Any:
    """The guidance ``name`` (one of :data:`RESIDUAL_BASES`) a residual corrects, on ``task``.

    Raises
    ------
    ValueError
        For any other name.
    """
    if name == "mass-law":
        from ascent_gym.baselines.mass_law import MassLawGuidance

        return MassLawGuidance(task, batched=batched)
    if name == "upfg":
        from ascent_gym.baselines.upfg import UpfgGuidance

        return UpfgGuidance(task, batched=batched)
    raise ValueError(f"residual base {name!r} is not one of {RESIDUAL_BASES}")


def residual_action(base_action: np.ndarray, a: np.ndarray, scale: float) -> np.ndarray:
    """``clip(base + scale * clip(a, -1, 1), -1, 1)`` as float32."""
    return np.clip(base_action + scale * np.clip(a, -1.0, 1.0), -1.0, 1.0).astype(np.float32)


class ResidualWindowEnv(gym.Wrapper):
    """One ``AscentEnv`` (or ``Ascent3DEnv``) seen by the residual agent (module docstring).

    ``base`` names the guidance corrected (:data:`RESIDUAL_BASES`); the residual has the
    env's action shape (pitch, and on the 3-D task yaw), each component scaled alike.
    """

    def __init__(
        self,
        env: gym.Env,
        residual_scale: float,
        window_s: float = DEFAULT_WINDOW_S,
        base: str = "mass-law",
    ):
        super().__init__(env)
        if not (0.0 < residual_scale <= 1.0) or not window_s > 0.0:
            raise ValueError(f"residual_scale = {residual_scale!r} must be in (0, 1], window_s > 0")
        self.residual_scale = float(residual_scale)
        self.window_s = float(window_s)
        self.base = residual_base(base, env.unwrapped.task, batched=False)
        self._action_shape = tuple(env.action_space.shape)
        self._base_action: np.ndarray | None = None

    def _in_window(self) -> bool:
        return bool(self.base.time_to_go_s[0] < self.window_s)

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """Fly the guidance alone to the window; the first observation inside it."""
        shell = self.env.unwrapped
        while True:
            obs, info = self.env.reset(**kwargs)
            kwargs.pop("seed", None)  # a re-flown episode draws from the env's generator
            self.base.reset()
            flight = fly_episode(
                shell.task,
                shell.episode,
                self.base,
                shell.np_random,
                observation=obs,
                stop=self._in_window,
            )
            if flight.termination is None:
                self._base_action = flight.action
                if flight.steps:
                    info = shell.task.step_info(shell.episode)
                return flight.observation, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Step with the guidance's action plus the scaled residual.

        The residual is checked as the environment checks its actions
        (:func:`~ascent_gym.envs.physics.validation.require_actions`): a complex one would
        otherwise lose
        its imaginary part in the float32 cast and fly.

        Raises
        ------
        TypeError
            If ``action`` does not hold real numbers (complex, string, bool, object).
        ValueError
            If its shape is not the env's action shape or it is NaN or infinite.
        """
        assert self._base_action is not None
        a = require_actions(action, self._action_shape).astype(np.float32)
        obs, reward, terminated, truncated, info = self.env.step(
            residual_action(self._base_action, a, self.residual_scale)
        )
        if not (terminated or truncated):
            self._base_action = self.base(obs)
        return obs, reward, terminated, truncated, info
