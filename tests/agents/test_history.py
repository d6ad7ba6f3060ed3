"""The observation history: SB3's VecFrameStack rule, alike in training and at evaluation."""

import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack, VecNormalize

import ascent_gym.envs  # noqa: F401
from ascent_gym.agents.action_hold import HoldActionEnv
from ascent_gym.agents.history import ObservationHistory
from ascent_gym.agents.ppo import PPOAgent, export_agent
from ascent_gym.agents.residual import ResidualWindowEnv
from ascent_gym.experiments.evaluation.protocol import evaluate
from ascent_gym.experiments.evaluation.suite import Suite
from ascent_gym.experiments.training.train import TrainConfig, agent_settings, make_env

torch.set_num_threads(1)


class _Sequence(gym.Env):
    """Observations 1, 2, 3, ... (times the row's id), an episode ending every ``length`` steps."""

    def __init__(self, row: int, length: int) -> None:
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.action_space = gym.spaces.Box(-1, 1, (1,), np.float32)
        self.row, self.length, self.t, self.n = row, length, 0, 0

    def _obs(self):
        self.n += 1
        return np.array([self.n, -self.row * self.n], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        return self._obs(), 0.0, self.t >= self.length, False, {}


def test_the_history_is_vecframestacks_rule_with_resets_row_by_row():
    lengths = (2, 3, 5)
    stacked = VecFrameStack(
        DummyVecEnv([lambda r=r, n=n: _Sequence(r, n) for r, n in enumerate(lengths)]), 3
    )
    plain = DummyVecEnv([lambda r=r, n=n: _Sequence(r, n) for r, n in enumerate(lengths)])
    history = ObservationHistory(3, 2)
    expected, obs = stacked.reset(), plain.reset()
    history.reset()
    np.testing.assert_array_equal(history.push(obs), expected)
    # zeros before an episode's first observation, newest last
    np.testing.assert_array_equal(expected[0], [0, 0, 0, 0, 1, 0])
    for _ in range(12):
        action = np.zeros((3, 1), np.float32)
        expected, _, dones, _ = stacked.step(action)
        obs, _, done, _ = plain.step(action)
        np.testing.assert_array_equal(done, dones)
        history.reset(done)  # the evaluation loop resets the finished rows ...
        np.testing.assert_array_equal(history.push(obs), expected)  # ... then acts on them
    # a push only where asked leaves the other rows' histories as they were
    before = history.stacked.copy()
    after = history.push(np.full((3, 2), 7.0), np.array([False, True, False]))
    np.testing.assert_array_equal(after[[0, 2]], before[[0, 2]])
    np.testing.assert_array_equal(after[1], np.r_[before[1, 2:], 7.0, 7.0])


@pytest.mark.parametrize("frames", [0, 65, 2.0, True, "3"])
def test_a_bad_history_length_is_refused_in_one_line(frames):
    with pytest.raises(ValueError, match="observation_history"):
        ObservationHistory(frames, 8)
    overrides = {"observation_history": frames}
    config = TrainConfig(agent="ppo-residual", out="unused", overrides=overrides)
    with pytest.raises(ValueError, match="observation_history"):
        agent_settings(config)


def _model(venv, frames):
    norm = VecNormalize(venv, clip_obs=10.0)
    model = PPO(
        "MlpPolicy",
        norm,
        n_steps=8,
        batch_size=16,
        n_epochs=1,
        seed=0,
        policy_kwargs={"net_arch": [16, 16], "log_std_init": -1.0},
    )
    model.learn(16)
    assert model.observation_space.shape == (frames * 8,)
    return model, norm


def _flown(model, agent, venv, seed):
    """One episode of the training env with the SB3 model deciding: its last info.

    Normalised as the exported agent normalises (float32 statistics), as in test_ppo.py. The
    agent's network runs in padded blocks of 64 rows and SB3's on one, which moves the last
    float32 bit of an action; with a residual scale of 0.5 that moves an insertion by up to a
    quarter of a millimetre (the same without a history), while a history advanced at a wrong
    instant feeds the network other observations and moves it by metres: hence 1 cm.
    """
    venv.seed(seed)
    obs = venv.reset()
    while True:
        normed = np.clip((obs - agent.mean) / agent.std, -10, 10).astype(np.float32)
        a, _ = model.predict(normed, deterministic=True)
        obs, _, done, infos = venv.step(np.clip(a, -1, 1))
        if done[0]:
            return infos[0]


def _exported_flies_as_trained(make_env, frames, folder, suite, **settings):
    """Train a tiny model on ``make_env`` stacked, export it, and fly it both ways: equal."""
    model, norm = _model(VecFrameStack(DummyVecEnv([make_env]), frames), frames)
    export_agent(
        model,
        folder,
        obs_mean=norm.obs_rms.mean,
        obs_var=norm.obs_rms.var,
        clip_obs=10.0,
        observation_history=frames,
        **settings,
    )
    assert json.loads((folder / "metadata.json").read_text())["observation_history"] == frames
    evaluated = evaluate(f"ppo:{folder}", suite, executor="serial")
    alone = VecFrameStack(DummyVecEnv([make_env]), frames)
    agent = PPOAgent(folder, gym.make("AscentEnv-v0").unwrapped)
    for k in range(suite.episodes):
        info = _flown(model, agent, alone, suite.episode_seed(k))
        assert info["insertion_error_km"] == pytest.approx(
            evaluated.episodes[k]["insertion_error_km"], abs=1e-5
        )
    return json.loads((folder / "metadata.json").read_text())


def test_a_residual_agent_with_history_evaluates_as_it_trained(tmp_path):
    """The protocol's flight of the exported agent equals the training env's flight."""
    overrides = {"observation_history": 3}
    config = TrainConfig(agent="ppo-residual", out=str(tmp_path), overrides=overrides)
    env = make_env(config, seed=0, settings=agent_settings(config))
    assert isinstance(env, VecFrameStack)
    env.close()

    def residual():
        return ResidualWindowEnv(gym.make("AscentEnv-v0"), residual_scale=0.5, window_s=20.0)

    meta = _exported_flies_as_trained(
        residual, 3, tmp_path, Suite(episodes=2, seed=4), residual_scale=0.5, residual_window_s=20.0
    )
    # the history matters: the same weights fed one observation's worth would not load
    meta.pop("observation_history")
    (tmp_path / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="agent expects 24 observations, the environment gives 8"):
        PPOAgent(tmp_path, gym.make("AscentEnv-v0").unwrapped)


def test_a_holding_agent_with_history_evaluates_as_it_trained(tmp_path):
    """5 s decisions: the history advances once a decision, in training and at evaluation."""

    def held():
        return HoldActionEnv(gym.make("AscentEnv-v0"), decision_interval_s=5.0)

    meta = _exported_flies_as_trained(
        held, 2, tmp_path, Suite(episodes=2, seed=9), residual_scale=None, decision_interval_s=5.0
    )
    meta["observation_history"] = 0
    (tmp_path / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="observation_history = 0"):
        PPOAgent(tmp_path, gym.make("AscentEnv-v0").unwrapped)
