"""The open-loop targeted burn: the finite-burn targeter's plan played back as steering.

The plan (:func:`ascent_gym.envs.task.ignition.plan_ignition`) holds the thrust vector at an
attitude
that turns at a constant rate in inertial space (NASA TM-X-66180's options (iii)/(iv)), chosen
once from the nominal state. Played back, it ignores everything the vehicle senses except where
it is: measured from the local horizontal, the planned inertial direction gains the downrange
angle travelled. Under dispersions it shows what closed-loop guidance buys. The environment's
steering law in physical units (:class:`OpenLoopBurn`) and the policy on the environment's
observations (:class:`OpenLoopPolicy`; :class:`OpenLoop3DPolicy` on the 3-D task, zero
yaw). A scenario without a plan (the targeter fell back to igniting at the staging state) has
nothing to play back: all three refuse it with
:class:`~ascent_gym.envs.task.ignition.NoIgnitionPlanError`, one line naming the scenario.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ascent_gym.baselines.policy import check_mask, rows_to_reset, task_of
from ascent_gym.envs.task.ignition import IgnitionPlan, require_ignition_plan
from ascent_gym.envs.task.scenarios import Scenario


class OpenLoopBurn:
    """Pitch command of the planned open-loop burn of a scenario.

    Parameters
    ----------
    scenario : Scenario
        An ascent scenario; its plan is targeted once (cached).

    Raises
    ------
    NoIgnitionPlanError
        If the scenario has no converged plan.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.plan: IgnitionPlan = require_ignition_plan(scenario, "the open-loop policy")

    def pitch_rad(
        self,
        time_since_ignition_s: float,
        downrange_since_ignition_rad: float,
        angular_rate_rad_s: float,
        interval_s: float,
    ) -> float:
        """Pitch above the local horizontal to hold over the interval starting now.

        The planned direction is evaluated at the interval's mid-point, the zero-order hold the
        targeter itself integrated: the downrange angle there is extrapolated with the current
        angular rate ``v_h / r``.
        """
        mid = 0.5 * interval_s
        return self.plan.open_loop_pitch_rad(
            time_since_ignition_s + mid, downrange_since_ignition_rad + angular_rate_rad_s * mid
        )


class OpenLoopPolicy:
    """The open-loop targeted burn as a policy on ``AscentEnv`` observations.

    The planned attitude is fixed in inertial space (turning at the planned rate), so its pitch
    above the local horizontal needs the downrange angle travelled; the observation does not
    carry it, so the policy integrates ``v_h / r`` (decoded) over the control intervals
    (trapezoidal rule), as a strapdown navigator would; a row's integral starts at its reset.
    """

    def __init__(self, task: Any, *, batched: bool = False) -> None:
        task = task_of(task)
        self.batched = batched
        self.codec = task.codec
        self.steering = OpenLoopBurn(task.scenario)
        self.pitch_limit_rad = task.config.pitch_limit_rad
        self.control_interval_s = task.control_interval_s
        self._downrange: np.ndarray | None = None
        self._rate: np.ndarray | None = None
        self._time: np.ndarray | None = None
        self._fresh: np.ndarray | None = None  # rows whose next call is their episode's first

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Start the rows in ``mask`` (every row for None) at zero downrange."""
        if self._downrange is None:
            check_mask(mask)
            return
        rows = rows_to_reset(mask, self._downrange.shape[0])
        if rows is None:
            self._downrange = self._rate = self._time = self._fresh = None
        else:
            assert self._fresh is not None
            self._fresh[rows] = True

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The planned pitch for the coming interval, as an action."""
        phys = self.codec.decode(np.atleast_2d(observation))
        t = phys.time_since_ignition_s
        rate = phys.horizontal_speed_m_s / phys.radius_m
        if self._downrange is None or self._downrange.shape != t.shape:
            self._downrange, self._rate, self._time = np.zeros_like(t), rate, t.copy()
            self._fresh = np.zeros(t.shape, dtype=bool)
        assert self._fresh is not None and self._rate is not None and self._time is not None
        restarted = self._fresh
        step = np.where(restarted, 0.0, t - self._time)
        self._downrange = np.where(
            restarted, 0.0, self._downrange + 0.5 * (rate + self._rate) * step
        )
        self._fresh = np.zeros(t.shape, dtype=bool)
        self._rate, self._time = rate, t.copy()
        mid = 0.5 * self.control_interval_s
        pitch = self.steering.plan.open_loop_pitch_rad(t + mid, self._downrange + rate * mid)
        action = np.clip(pitch / self.pitch_limit_rad, -1.0, 1.0).astype(np.float32)
        return action.reshape(-1, 1) if self.batched else action.reshape(1)


class OpenLoop3DPolicy(OpenLoopPolicy):
    """The open-loop targeted burn on the 3-D task: the plan's pitch program, zero yaw.

    The ignition plan is the planar plan of the in-plane problem
    (:class:`~ascent_gym.envs.task.task3d.Ascent3DTask`): it does not target the plane, so
    played back with zero yaw (which keeps the orbit plane exactly) the vehicle stays in its
    staging plane and keeps that plane's error from the target's at cutoff. It reads the
    observation's planar eight components only; actions are ``(pitch, 0)``. A row whose
    observation is not finite (or has no radius) is navigated on its last good one (none yet
    since its reset: the ignition point, all zeros), so no NaN enters the downrange integral
    or the action.
    """

    def __init__(self, task: Any, *, batched: bool = False) -> None:
        task = task_of(task)
        super().__init__(task, batched=batched)
        self.codec = task.codec.planar
        self._last: np.ndarray | None = None

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Start the rows in ``mask`` (every row for None) at zero downrange."""
        super().reset(mask)
        if self._last is not None:
            if mask is None:
                self._last = None
            else:
                self._last[np.asarray(mask)] = 0.0

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The planned pitch for the coming interval and zero yaw, as an action."""
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float64))[:, :8]
        if self._last is None or self._last.shape != obs.shape:
            self._last = np.zeros(obs.shape)
        with np.errstate(all="ignore"):
            phys = self.codec.decode(obs)
            good = np.all(np.isfinite(obs), axis=1) & (phys.radius_m > 0.0)
            good &= np.isfinite(phys.horizontal_speed_m_s / phys.radius_m)
        obs = np.where(good[:, None], obs, self._last)
        self._last = obs.copy()
        with np.errstate(all="ignore"):
            pitch = super().__call__(obs).reshape(-1)
        pitch = np.where(np.isfinite(pitch), pitch, 0.0).astype(np.float32)
        action = np.stack([pitch, np.zeros_like(pitch)], axis=-1)
        return action if self.batched else action.reshape(2)
