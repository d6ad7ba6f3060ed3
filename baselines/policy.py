"""The one policy interface every baseline and agent implements.

A policy is a callable from an observation to an action, with a ``reset``. ``batched`` policies
take ``(N, 8)`` observations from the vector environment and return ``(N, 1)`` actions; the
others take one ``(8,)`` observation and return a ``(1,)`` action. Policies that need physical
units decode observations through the environment's codec (``env.unwrapped.codec``).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    """Observation in, action out."""

    batched: bool

    def reset(self, seed: int | None = None) -> None:
        """Forget the previous episode (called at every environment reset)."""

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The action for ``observation``."""
