"""Benchmark: PPO training throughput on AscentEnv-v0 against CartPole-v1, in the same run.

Runs stable-baselines3 PPO with the shipped agents' settings (``agents/hyperparams/ppo.yml``:
n_envs, n_steps, batch size, epochs, network, observation/return normalisation) for a few
rollouts on each environment set-up and prints env-steps per second during ``model.learn``
(environment stepping, policy inference and the PPO updates together), each as a ratio to
CartPole-v1 under the same settings. CartPole's actions are discrete, so it runs without gSDE
(gSDE is for continuous actions); everything else is the same.

Set-ups: the plain agent as trained (SB3 ``DummyVecEnv`` of single envs with the 5 s decision
hold; a decision is 5 env steps), the same on ``SubprocVecEnv`` (2 processes), the native
vector env through the SB3 adapter (one decision per env step), and the residual agent as
trained (``DummyVecEnv`` of ``ResidualWindowEnv``; each of its decisions also carries the
guidance-only flight up to the window). Env-steps count every ``env.step`` of AscentEnv.

Run: ``python -m ascent_gym.experiments.benchmarks.training_rate [--rollouts R]``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import torch

import ascent_gym.envs  # noqa: F401  (registers AscentEnv-v0)
from ascent_gym.experiments.training.train import hold_schedule, hyperparameters


class _StepCounter(gym.Wrapper):
    """Counts env.step calls of the wrapped env in a class-level counter (per process)."""

    count = 0

    def step(self, action: Any) -> Any:
        _StepCounter.count += 1
        return self.env.step(action)


def _ppo(env: Any, hp: dict[str, Any], sde: bool) -> Any:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    norm = VecNormalize(env, gamma=float(hp["gamma"]))
    kwargs = {
        k: hp[k] for k in ("n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "ent_coef")
    }
    policy_kwargs = dict(hp["policy_kwargs"])
    if not sde:
        policy_kwargs.pop("log_std_init", None)
    return PPO(
        "MlpPolicy",
        norm,
        seed=0,
        learning_rate=1e-4,
        use_sde=sde and bool(hp.get("use_sde", False)),
        sde_sample_freq=int(hp.get("sde_sample_freq", -1)),
        policy_kwargs=policy_kwargs,
        **kwargs,
    )


def measure(make_env: Callable[[], Any], hp: dict[str, Any], rollouts: int, sde: bool) -> tuple:
    """(SB3 steps/s, env steps/s) over ``rollouts`` rollouts after one warm-up rollout."""
    env = make_env()
    model = _ppo(env, hp, sde)
    per_rollout = hp["n_steps"] * env.num_envs
    model.learn(per_rollout)  # warm-up: first rollout, caches, plan_ignition
    _StepCounter.count = 0
    t0 = time.perf_counter()
    model.learn(per_rollout * rollouts, reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    env.close()
    return per_rollout * rollouts / wall, _StepCounter.count / wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rollouts", type=int, default=4)
    args = parser.parse_args()
    torch.set_num_threads(1)
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from ascent_gym.agents.action_hold import HoldActionEnv
    from ascent_gym.agents.residual import ResidualWindowEnv
    from ascent_gym.agents.sb3_vec import AscentSB3VecEnv

    hp = hyperparameters("ppo")
    n = int(hp["n_envs"])
    schedule = hold_schedule(hp["env_wrapper"])
    hold = schedule["decision_interval_s"]
    res = hyperparameters("ppo-residual")

    def held() -> gym.Env:
        return HoldActionEnv(_StepCounter(gym.make("AscentEnv-v0")), **schedule)

    def native() -> Any:
        class Counted(AscentSB3VecEnv):
            def step_wait(self) -> Any:
                _StepCounter.count += self.num_envs
                return super().step_wait()

        return Counted(
            gym.make_vec("AscentEnv-v0", num_envs=n, vectorization_mode="vector_entry_point")
        )

    def residual() -> gym.Env:
        return ResidualWindowEnv(
            _StepCounter(gym.make("AscentEnv-v0")),
            float(res["residual_scale"]),
            float(res["residual_window_s"]),
        )

    cartpole_steps, _ = measure(
        lambda: DummyVecEnv([lambda: gym.make("CartPole-v1")] * n), hp, args.rollouts, sde=False
    )
    rows = [
        ("plain agent, DummyVecEnv + 5 s hold", lambda: DummyVecEnv([held] * n), hp, True),
        ("native vector env adapter, 1 s", native, hp, True),
        ("residual agent, DummyVecEnv + window", lambda: DummyVecEnv([residual] * 16), res, True),
    ]
    print(
        f"PPO ({n} envs, n_steps {hp['n_steps']}, batch {hp['batch_size']}, "
        f"{hp['n_epochs']} epochs, net {hp['policy_kwargs']['net_arch']}); torch 1 thread"
    )
    print(f"CartPole-v1 (DummyVecEnv, discrete, no gSDE): {cartpole_steps:,.0f} steps/s")
    for label, make, params, sde in rows:
        decisions, steps = measure(make, params, args.rollouts, sde)
        print(
            f"{label:<42} {decisions:>9,.0f} decisions/s  {steps:>9,.0f} env-steps/s  "
            f"{steps / cartpole_steps:5.2f}x CartPole"
        )
    # SubprocVecEnv: step counts live in the workers, so count decisions x hold steps.
    decisions, _ = measure(lambda: SubprocVecEnv([held] * n), hp, args.rollouts, sde=True)
    approx = decisions * round(hold)
    print(
        f"{'plain agent, SubprocVecEnv (2 cores)':<42} {decisions:>9,.0f} decisions/s "
        f"~{approx:>8,.0f} env-steps/s  {approx / cartpole_steps:5.2f}x CartPole (upper bound)"
    )


if __name__ == "__main__":
    main()
