"""Decisions at a coarser interval than the env's: the plain agent holds its action ``k`` steps.

The env commands pitch every control interval (1 s by default) and pays its reward once, at the
end of a ~360-step burn. PPO's credit assignment over that many decisions is what held plain
PPO at tens of km (measured here: a 10-40 km plateau from which training drifted away).
Deciding every ``k`` intervals (frame skip, as in the Atari benchmarks) divides the horizon by
``k``; the pitch program of an ascent is smooth, so little is lost by holding it a few seconds.

:class:`HoldActionEnv` (training) and :class:`DecisionClock` (evaluation, inside
:class:`ascent_gym.agents.ppo.PPOAgent`) implement one rule: a decision at ignition and then
whenever the time since ignition reaches the next multiple of ``decision_interval_s``; the env
itself still steps (and can cut off) at its own control interval.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

#: Slack on the decision instants (the observation carries time in float32).
_TIME_SLACK_S = 1e-3


class HoldActionEnv(gym.Wrapper):
    """One env stepped with each action held for ``decision_interval_s``; rewards summed."""

    def __init__(self, env: gym.Env, decision_interval_s: float) -> None:
        super().__init__(env)
        interval = env.unwrapped.config.scenario.control_interval_s
        steps = decision_interval_s / interval
        if not decision_interval_s > 0 or abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise ValueError(
                f"decision_interval_s = {decision_interval_s!r} must be a positive multiple "
                f"of the control interval ({interval} s)"
            )
        self.hold_steps = round(steps)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Up to ``hold_steps`` env steps with ``action``; the episode may end in between."""
        total = 0.0
        for _ in range(self.hold_steps):
            obs, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            if terminated or truncated:
                break
        return obs, total, terminated, truncated, info


class DecisionClock:
    """Per-row decision instants for a batch of episodes (see the module docstring)."""

    def __init__(self, decision_interval_s: float) -> None:
        self.interval = float(decision_interval_s)
        self._next: np.ndarray | None = None
        self._last_t: np.ndarray | None = None

    def reset(self) -> None:
        """Forget every row."""
        self._next = self._last_t = None

    def due(self, time_since_ignition_s: np.ndarray) -> np.ndarray:
        """Which rows decide now (and advance their next decision instant)."""
        t = np.asarray(time_since_ignition_s, dtype=float)
        if self._next is None or self._next.shape != t.shape or self._last_t is None:
            self._next = np.zeros_like(t)
            self._last_t = np.full_like(t, np.inf)
        restarted = t < self._last_t - _TIME_SLACK_S  # a new episode in this row
        self._next = np.where(restarted, 0.0, self._next)
        due = t >= self._next - _TIME_SLACK_S
        self._next = np.where(
            due, (np.floor((t + _TIME_SLACK_S) / self.interval) + 1.0) * self.interval, self._next
        )
        self._last_t = t
        return due
