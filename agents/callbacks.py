"""Training callbacks named in ``agents/hyperparams/ppo.yml`` (RL Zoo ``callback:`` format).

RL Zoo instantiates ``callback: [{ascent_gym.agents.callbacks.ExplorationSchedule: {...}}]``
itself; ``experiments/training/train.py`` does the same, but only for classes of this module.
"""

from __future__ import annotations

import torch
from stable_baselines3.common.callbacks import BaseCallback


class ExplorationSchedule(BaseCallback):
    """Anneal PPO's exploration noise: ``log_std`` linear from its initial to ``final_log_std``.

    The policy's ``log_std`` stops being a learned parameter (PPO's own gradient on it is what
    left the prototype's noise at ~9 deg after 2.4 M steps); it is set at the start of each
    rollout from the fraction of the budget done, so a resumed run continues the same schedule.

    Parameters
    ----------
    final_log_std : float
        ``log`` of the action standard deviation at the end of the schedule (action units;
        with gSDE, of the noise weights).
    end_fraction : float
        Fraction of the training budget over which it anneals; held at the final value after.
    """

    def __init__(self, final_log_std: float, end_fraction: float = 1.0, verbose: int = 0) -> None:
        super().__init__(verbose)
        if not 0.0 < end_fraction <= 1.0:
            raise ValueError(f"end_fraction = {end_fraction!r} must be in (0, 1]")
        self.final_log_std = float(final_log_std)
        self.end_fraction = float(end_fraction)
        self.initial_log_std: float | None = None

    def _on_training_start(self) -> None:
        policy = self.model.policy
        policy.log_std.requires_grad_(False)
        if self.initial_log_std is None:
            self.initial_log_std = float(self.model.policy_kwargs.get("log_std_init", 0.0))
        self._apply()

    def _on_rollout_start(self) -> None:
        self._apply()

    def _on_step(self) -> bool:
        return True

    def _apply(self) -> None:
        assert self.initial_log_std is not None
        done = min(1.0, (1.0 - float(self.model._current_progress_remaining)) / self.end_fraction)
        value = self.initial_log_std + (self.final_log_std - self.initial_log_std) * done
        with torch.no_grad():
            self.model.policy.log_std.fill_(value)


class ZeroInitialAction(BaseCallback):
    """Zero the action head at the start of training, so the initial mean action is exactly 0.

    For a residual agent this starts training from the base guidance itself (SB3's orthogonal
    initialisation leaves the mean at ~0.01 |features|, a bias the residual would first have to
    unlearn). Resumed runs keep their weights.
    """

    def _on_training_start(self) -> None:
        if self.model.num_timesteps == 0:
            with torch.no_grad():
                self.model.policy.action_net.weight.zero_()
                self.model.policy.action_net.bias.zero_()

    def _on_step(self) -> bool:
        return True


class FreezeNormalization(BaseCallback):
    """Stop updating ``VecNormalize``'s running statistics after ``at_fraction`` of training.

    Once the policy is consistent its states concentrate and the running observation variance
    keeps shrinking, which rescales the network's inputs under it; frozen statistics give the
    policy fixed inputs to refine against. Rewards are still normalised (with frozen scale).
    """

    def __init__(self, at_fraction: float = 0.5, verbose: int = 0) -> None:
        super().__init__(verbose)
        if not 0.0 <= at_fraction <= 1.0:
            raise ValueError(f"at_fraction = {at_fraction!r} must be in [0, 1]")
        self.at_fraction = float(at_fraction)

    def _on_rollout_start(self) -> None:
        done = 1.0 - float(self.model._current_progress_remaining)
        env = self.model.get_env()
        if done >= self.at_fraction and hasattr(env, "training"):
            env.training = False

    def _on_step(self) -> bool:
        return True
