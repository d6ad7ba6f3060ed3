import gymnasium as gym
import numpy as np
import pytest

import ascent_gym.envs  # noqa: F401  (registers AscentEnv-v0)
from ascent_gym.agents.action_hold import HoldActionEnv
from ascent_gym.agents.curriculum import (
    JumpStartEnv,
    JumpStartSchedule,
    jump_start_envs,
    jump_start_options,
)
from ascent_gym.agents.registry import build_policy
from ascent_gym.experiments.training.train import TrainConfig, agent_settings, make_env, train


def _env():
    return gym.make("AscentEnv-v0", scenario="falcon9-leo200")


def _fly(env, actions):
    return [env.step(a) for a in actions]


def test_the_guide_flies_to_the_drawn_handover_bit_for_bit():
    wrapped = JumpStartEnv(_env(), max_fraction=0.6, min_fraction=0.3, grid_s=5.0)
    obs, info = wrapped.reset(seed=11)
    handover = wrapped.handover_s
    burn = wrapped.unwrapped.task.codec.planned_burn_time_s
    assert handover % 5.0 == 0.0 and 0.3 * burn - 5.0 <= handover <= 0.6 * burn
    assert info["time_s"] == handover == wrapped.unwrapped.episode.time_s

    # the mass-law alone, on the same episode and generator (the same uniform drawn)
    plain = _env()
    alone, _ = plain.reset(seed=11)
    fraction = plain.unwrapped.np_random.uniform(0.3, 0.6)
    assert np.floor(fraction * burn / 5.0 + 1e-6) * 5.0 == handover
    guide = build_policy("mass-law", plain.unwrapped.task, batched=False)
    guide.reset()
    for _ in range(round(handover / plain.unwrapped.task.control_interval_s)):
        alone, *_ = plain.step(guide(alone))
    assert np.array_equal(obs, alone) and obs.dtype == alone.dtype
    assert plain.unwrapped.episode.state == wrapped.unwrapped.episode.state

    # from the handover on, the agent's actions fly the env itself
    actions = [np.array([0.1 * k], dtype=np.float32) for k in range(-2, 3)]
    for a, b in zip(_fly(wrapped, actions), _fly(plain, actions), strict=True):
        assert np.array_equal(a[0], b[0]) and a[1:4] == b[1:4]


def test_zero_fraction_is_the_plain_env_exactly():
    plain, off, annealed = _env(), JumpStartEnv(_env(), 0.0), JumpStartEnv(_env(), 0.5)
    annealed.scale = 0.0
    actions = [np.array([0.2], dtype=np.float32)] * 40
    reference = plain.reset(seed=5)
    flights = [_fly(plain, actions)]
    for env in (off, annealed):
        got = env.reset(seed=5)
        assert np.array_equal(got[0], reference[0]) and got[1].keys() == reference[1].keys()
        assert env.handover_s == 0.0
        flights.append(_fly(env, actions))
    for a, b, c in zip(*flights, strict=True):
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[0], c[0])
        assert a[1:4] == b[1:4] == c[1:4]
    # the generator is left where the plain env left it: the next episode is the same too
    assert np.array_equal(plain.reset()[0], off.reset()[0])


def test_same_seed_same_jump_starts():
    def episodes(seed):
        env = JumpStartEnv(_env(), max_fraction=0.8, grid_s=5.0)
        first = env.reset(seed=seed)[0]
        rest = [(env.reset()[0], env.handover_s) for _ in range(3)]
        return first, rest

    (a0, a), (b0, b), (c0, _) = episodes(2), episodes(2), episodes(3)
    assert np.array_equal(a0, b0) and not np.array_equal(a0, c0)
    for (obs_a, t_a), (obs_b, t_b) in zip(a, b, strict=True):
        assert np.array_equal(obs_a, obs_b) and t_a == t_b
    assert len({t for _, t in a}) > 1  # the handover is drawn per episode


def test_an_episode_the_guide_ends_early_is_flown_again(monkeypatch):
    from ascent_gym.agents import curriculum

    class Dive:
        batched = False

        def reset(self, mask=None):
            pass

        def __call__(self, observation):
            return np.array([-1.0], dtype=np.float32)

    env = JumpStartEnv(
        _env(), max_fraction=0.9, min_fraction=0.9, guide=lambda task, batched: Dive()
    )
    monkeypatch.setattr(curriculum, "MAX_TRIES", 2)
    with pytest.raises(RuntimeError, match="ended 2 episodes in a row before the handover"):
        env.reset(seed=0)


def test_options_are_checked():
    with pytest.raises(ValueError, match="min_fraction <= max_fraction < 1"):
        JumpStartEnv(_env(), max_fraction=1.0)
    with pytest.raises(ValueError, match="min_fraction <= max_fraction"):
        JumpStartEnv(_env(), max_fraction=0.2, min_fraction=0.3)
    with pytest.raises(ValueError, match="multiple of the control interval"):
        JumpStartEnv(_env(), max_fraction=0.5, grid_s=2.5)
    with pytest.raises(ValueError, match="expected"):
        jump_start_options({"max_fraction": 0.5, "typo": 1})
    assert jump_start_options({"max_fraction": 0.5})["end_fraction"] == 0.5
    with pytest.raises(ValueError, match="end_fraction"):
        JumpStartSchedule(0.0)
    with pytest.raises(ValueError, match="plain agent"):
        agent_settings(
            TrainConfig(agent="ppo-residual", overrides={"jump_start": {"max_fraction": 0.5}})
        )


def test_training_wires_the_wrapper_under_the_hold_and_anneals_it_to_zero(tmp_path):
    jump = {"max_fraction": 0.5, "end_fraction": 0.5}
    config = TrainConfig(
        timesteps=256,
        seed=1,
        n_envs=2,
        eval_every=256,
        eval_episodes=2,
        out=str(tmp_path / "run"),
        overrides={
            "n_steps": 32,
            "batch_size": 64,
            "n_epochs": 1,
            "jump_start": jump,
            "behaviour_cloning": None,  # the jump start is the other way to begin
        },
    )
    env = make_env(config, 1)
    inside = list(jump_start_envs(env))
    assert len(inside) == 2 and all(isinstance(e, HoldActionEnv) for e in env.envs)
    assert all(e.grid_s == 5.0 and e.max_fraction == 0.5 for e in inside)

    scales = []

    class Spy(JumpStartSchedule):
        def _apply(self):
            super()._apply()
            scales.append(self.scale)

    from ascent_gym.experiments.training import train as train_module

    original = train_module.JumpStartSchedule
    train_module.JumpStartSchedule = Spy
    try:
        record = train(config)
    finally:
        train_module.JumpStartSchedule = original
    # 256 decisions in rollouts of 64: the scale at each rollout's start, 0 from half-way
    assert scales[0] == 1.0 and scales[-1] == 0.0 and scales == sorted(scales, reverse=True)
    assert record["timesteps"] == 256 and record["hyperparameters"]["jump_start"] == jump
