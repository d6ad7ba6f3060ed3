"""What both shells show of their task: its options, codec and ignition plan, read-only."""

from __future__ import annotations

from ascent_gym.envs.task.codec import ObservationCodec
from ascent_gym.envs.task.config import AscentConfig
from ascent_gym.envs.task.ignition import IgnitionPlan
from ascent_gym.envs.task.task import AscentTask


class TaskViews:
    """``config``, ``codec`` and ``plan`` of the shell's ``task`` (one definition for both)."""

    task: AscentTask

    @property
    def config(self) -> AscentConfig:
        """The task's resolved options."""
        return self.task.config

    @property
    def codec(self) -> ObservationCodec:
        """The task's observation codec."""
        return self.task.codec

    @property
    def plan(self) -> IgnitionPlan:
        """The task's ignition plan."""
        return self.task.plan
