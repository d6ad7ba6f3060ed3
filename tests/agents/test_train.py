import json

import pytest

from ascent_gym.experiments.protocol import Suite, evaluate
from ascent_gym.experiments.train import TrainConfig, hyperparameters, train


def _run(tmp_path, name, agent="ppo"):
    config = TrainConfig(
        agent=agent,
        timesteps=256,
        seed=3,
        n_envs=4,
        eval_every=128,
        eval_episodes=3,
        out=str(tmp_path / name),
    )
    return train(config)


def test_same_seed_same_training_curve(tmp_path):
    a = _run(tmp_path, "a")
    b = _run(tmp_path, "b")
    strip = lambda c: [{k: v for k, v in p.items() if k != "wall_s"} for p in c]  # noqa: E731
    assert strip(a["curve"]) == strip(b["curve"])
    # one PPO rollout is n_steps (256) x 4 envs = 1024 steps: evaluated every 128, then at the end
    assert [p["timesteps"] for p in a["curve"]] == [*range(128, 1025, 128), 1024]
    assert a["timesteps"] == 1024
    assert json.loads((tmp_path / "a" / "curve.json").read_text())[0]["timesteps"] == 128
    run = json.loads((tmp_path / "a" / "run.json").read_text())
    assert {"package_version", "git_commit"} <= set(run["provenance"])
    # the best agent is an ordinary, safely loadable policy for the protocol
    res = evaluate(f"ppo:{tmp_path / 'a' / 'best'}", Suite(episodes=2, seed=9), batched=True)
    assert len(res.episodes) == 2


def test_residual_agent_starts_from_the_mass_law(tmp_path):
    record = _run(tmp_path, "r", agent="ppo-residual")
    # a residual of at most 0.02 pitch limits (1.8 deg) around the mass-law cannot be far off
    assert record["curve"][0]["insertion_error_median_km"] < 20.0


def test_hyperparameters_are_plain_rl_zoo_data():
    hp = hyperparameters("ppo")
    assert hp["policy"] == "MlpPolicy" and hp["n_timesteps"] == 2e6
    assert hp["policy_kwargs"]["net_arch"] == [64, 64]
    with pytest.raises(ValueError, match="unknown agent"):
        hyperparameters("dqn")
