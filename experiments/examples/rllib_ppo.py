"""AscentEnv-v0 under RLlib's PPO: a documented example, not part of the package's dependencies.

RLlib is not a dependency of ascent-gym (its releases pin an older gymnasium exactly, which
would fight the version this project needs), so run this in its own environment::

    python3 -m venv rllib-venv
    rllib-venv/bin/pip install torch==2.13.0 "ray[rllib]"
    rllib-venv/bin/pip install --no-deps -e .      # ascent-gym, without upgrading gymnasium
    rllib-venv/bin/pip install stable-baselines3 pyyaml scipy matplotlib
    rllib-venv/bin/python experiments/examples/rllib_ppo.py

The env is registered with Ray's registry by a creator function (RLlib builds one env per
env runner in its own process). Evaluate what it learns through this project's protocol by
wrapping the trained RLModule as a policy (``python:module:attr``, a factory
``attr(task, batched=...)`` returning an object with ``reset(mask=None)`` and ``__call__(obs)``).
"""

from __future__ import annotations


def env_creator(config: dict) -> object:
    """One AscentEnv-v0 (RLlib passes the ``env_config`` dict as keyword options)."""
    import gymnasium as gym

    import ascent_gym.envs  # noqa: F401  (registers AscentEnv-v0)

    return gym.make("AscentEnv-v0", **dict(config))


def main() -> None:
    """Train RLlib PPO for a few iterations and print the mean episode return."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.tune.registry import register_env

    register_env("AscentEnv-v0", env_creator)
    config = (
        PPOConfig()
        .environment("AscentEnv-v0", env_config={"scenario": "falcon9-leo200"})
        .env_runners(num_env_runners=1, num_envs_per_env_runner=8)
        .training(gamma=0.999, lr=1e-4, train_batch_size_per_learner=8192)
    )
    algo = config.build_algo()
    for i in range(5):
        result = algo.train()
        episode_return = result["env_runners"]["episode_return_mean"]
        print(f"iteration {i}: mean episode return {episode_return:.3f}")
    algo.stop()


if __name__ == "__main__":
    main()
