"""``ascent import-sb3``: an SB3 zip becomes an agent folder that acts as ``model.predict``."""

import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from flights import fly  # tests/, on sys.path (beside conftest.py)
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import ascent_gym.envs  # noqa: F401
from ascent_gym.agents.ppo import PPOAgent
from ascent_gym.agents.sb3_import import find_vecnormalize, import_sb3
from ascent_gym.experiments.evaluation.protocol import evaluate
from ascent_gym.experiments.evaluation.suite import Suite

torch.set_num_threads(1)


def _model(env, seed=0, **policy_kwargs):
    """An untrained PPO whose weights are perturbed so its actions span [-1, 1]."""
    model = PPO("MlpPolicy", env, n_steps=64, seed=seed, policy_kwargs=policy_kwargs or None)
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.policy.parameters():
            p.add_(0.5 * torch.randn(p.shape, generator=gen))
    return model


def _observations(env, episodes=3):
    """Observations of a few episodes flown with seeded random actions (31 each)."""
    task, rows = env.unwrapped.task, []
    for seed in range(episodes):
        actions = np.random.default_rng(seed)

        def random_action(obs, actions=actions):
            rows.append(obs)
            return actions.uniform(-1.0, 1.0, 1).astype(np.float32)

        rows.append(fly(task, random_action, seed=100 + seed, max_steps=30)[2].observation)
    return np.asarray(rows, np.float32)


@pytest.fixture(scope="module")
def env():
    return gym.make("AscentEnv-v0")


def test_an_imported_model_acts_as_model_predict(env, tmp_path):
    model = _model(env, net_arch=[32, 32])
    model.save(tmp_path / "model.zip")
    done = import_sb3(tmp_path / "model.zip", tmp_path / "agent")
    assert done["vecnormalize"] is None and done["max_action_difference"] <= 1e-5
    meta = json.loads((tmp_path / "agent" / "metadata.json").read_text())
    assert meta["architecture"]["net_arch"] == [32, 32]
    assert meta["record"]["imported_from"]["algorithm"] == "ppo"
    agent = PPOAgent(tmp_path / "agent", env.unwrapped)
    obs = _observations(env)
    expected, _ = model.predict(obs, deterministic=True)
    got = np.array([agent(o) for o in obs])
    assert np.abs(expected).max() > 0.5  # the check covers large actions, not only ~0
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-5)
    # ppo:DIR scores it through the protocol
    res = evaluate(f"ppo:{tmp_path / 'agent'}", Suite(episodes=2, dispersions=False))
    assert len(res.episodes) == 2


def test_vecnormalize_statistics_come_along_rl_zoo_layout(env, tmp_path):
    venv = VecNormalize(DummyVecEnv([lambda: gym.make("AscentEnv-v0")]), clip_obs=5.0, epsilon=1e-4)
    rng = np.random.default_rng(3)
    venv.obs_rms.mean = rng.normal(0.0, 0.5, 8)
    venv.obs_rms.var = rng.uniform(0.01, 4.0, 8)
    model = _model(venv, seed=1)
    run = tmp_path / "logs" / "ppo" / "AscentEnv-v0_1"
    (run / "AscentEnv-v0").mkdir(parents=True)
    model.save(run / "best_model.zip")
    venv.save(run / "AscentEnv-v0" / "vecnormalize.pkl")  # where RL Zoo writes it
    assert find_vecnormalize(run / "best_model.zip") == run / "AscentEnv-v0" / "vecnormalize.pkl"
    done = import_sb3(run / "best_model.zip", tmp_path / "agent")
    assert done["vecnormalize"].name == "vecnormalize.pkl"
    agent = PPOAgent(tmp_path / "agent", env.unwrapped, batched=True)
    obs = _observations(env)
    expected, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    np.testing.assert_allclose(agent(obs), expected, rtol=0, atol=1e-5)
    # without the statistics the same weights act differently (so they were used)
    import_sb3(run / "best_model.zip", tmp_path / "raw", vecnormalize=None)
    raw = PPOAgent(tmp_path / "raw", env.unwrapped, batched=True)
    assert np.abs(raw(obs) - expected).max() > 1e-2


def test_other_spaces_and_non_models_are_refused(tmp_path):
    pendulum = _model(gym.make("Pendulum-v1"))
    pendulum.save(tmp_path / "pendulum.zip")
    with pytest.raises(ValueError, match="observation space"):
        import_sb3(tmp_path / "pendulum.zip", tmp_path / "agent", vecnormalize=None)
    assert not (tmp_path / "agent").exists()  # nothing written
    (tmp_path / "junk.zip").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="cannot be loaded as an SB3 PPO model"):
        import_sb3(tmp_path / "junk.zip", tmp_path / "agent")
    with pytest.raises(ValueError, match="no such model file"):
        import_sb3(tmp_path / "none.zip", tmp_path / "agent")
    with pytest.raises(ValueError, match="unknown algorithm"):
        import_sb3(tmp_path / "pendulum.zip", tmp_path / "agent", algorithm="sac")


def test_the_cli_command_imports_and_says_it_unpickles(env, tmp_path, capsys):
    from ascent_gym.experiments.cli import build_parser, main

    _model(env, seed=2).save(tmp_path / "m.zip")
    assert main(["import-sb3", str(tmp_path / "m.zip"), str(tmp_path / "agent")]) == 0
    out = capsys.readouterr().out
    assert "ppo:" in out and (tmp_path / "agent" / "policy.pt").is_file()
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    help_text = sub.choices["import-sb3"].format_help()
    assert "unpickle" in help_text and "trust" in help_text
    assert main(["import-sb3", str(tmp_path / "missing.zip"), str(tmp_path / "b")]) == 1
