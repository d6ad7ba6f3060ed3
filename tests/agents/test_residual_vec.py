"""The vector residual env flies what DummyVecEnv over ResidualWindowEnv flies, row for row."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

import ascent_gym.envs  # noqa: F401  (registers the envs)
from ascent_gym.agents.residual import ResidualWindowEnv
from ascent_gym.agents.residual_vec import SLOTS, ResidualSB3VecEnv
from ascent_gym.experiments.training.train import TrainConfig, train

#: A large residual, so that a wrong base action or a wrong row would show in the flight.
SCALE = 1.0


def _pair(env_id, n, base, window_s=20.0, slots=SLOTS, **options):
    def single():
        return ResidualWindowEnv(gym.make(env_id, **options), SCALE, window_s, base)

    venv = gym.make_vec(
        env_id, num_envs=slots * n, vectorization_mode="vector_entry_point", **options
    )
    fast = ResidualSB3VecEnv(venv, SCALE, window_s, base, slots)
    slow = DummyVecEnv([single] * n)
    for env in (fast, slow):
        env.seed(5)
    return fast, slow


def _fly_both(fast, slow, decisions, action_size, seed=0):
    rng = np.random.default_rng(seed)
    assert np.array_equal(fast.reset(), slow.reset())
    n = fast.num_envs
    ends = [0] * n
    for _ in range(decisions):
        actions = rng.uniform(-1.0, 1.0, (n, action_size)).astype(np.float32)
        a = fast.step(actions)
        b = slow.step(actions)
        assert np.array_equal(a[0], b[0])  # observations (the next episode's, after an end)
        assert np.array_equal(a[1], b[1])  # rewards
        assert np.array_equal(a[2], b[2])  # dones
        for i in np.flatnonzero(a[2]):
            ends[i] += 1
            fi, si = a[3][i], b[3][i]
            assert np.array_equal(fi["terminal_observation"], si["terminal_observation"])
            assert fi["TimeLimit.truncated"] == si["TimeLimit.truncated"]
            for key in ("insertion_error_km", "termination"):
                assert fi.get(key) == si.get(key)
    return ends


@pytest.mark.parametrize(("base", "slots"), [("mass-law", SLOTS), ("mass-law", 2), ("upfg", SLOTS)])
def test_vector_residual_gives_the_transitions_of_dummy_vec_env_over_the_window_env(base, slots):
    # the mass-law's time to go freezes under its 10 s terminal switch: a window above it
    n, window_s = (3, 12.0) if base == "mass-law" else (2, 8.0)
    fast, slow = _pair("AscentEnv-v0", n, base, window_s, slots)
    ends = _fly_both(fast, slow, 50 if base == "mass-law" else 40, 1)
    assert all(e >= 2 for e in ends)  # across several episode ends of every row


@pytest.mark.slow
def test_vector_residual_on_the_3d_task_over_upfg():
    fast, slow = _pair("Ascent3DEnv-v0", 2, "upfg", window_s=8.0)
    ends = _fly_both(fast, slow, 14, 2)
    assert all(e >= 1 for e in ends)


def test_a_reset_without_seeds_goes_on_to_each_env_s_next_episode():
    fast, slow = _pair("AscentEnv-v0", 2, "mass-law", window_s=12.0)
    _fly_both(fast, slow, 5, 1)
    _fly_both(fast, slow, 5, 1, seed=1)  # the second reset: unseeded, mid-episode


def test_vector_residual_refuses_noise_and_a_batch_not_a_multiple_of_its_slots():
    noisy = gym.make_vec(
        "AscentEnv-v0", num_envs=4, vectorization_mode="vector_entry_point", observation_noise=0.01
    )
    with pytest.raises(ValueError, match="no observation noise"):
        ResidualSB3VecEnv(noisy, 0.1, slots=2)
    odd = gym.make_vec("AscentEnv-v0", num_envs=3, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="rows per env"):
        ResidualSB3VecEnv(odd, 0.1, slots=2)
    with pytest.raises(ValueError, match="rows per env"):
        ResidualSB3VecEnv(odd, 0.1, slots=1)


@pytest.mark.slow
def test_the_residual_agent_trains_the_same_curve_on_either_path(tmp_path):
    def run(name, **overrides):
        config = TrainConfig(
            agent="ppo-residual",
            timesteps=128,
            seed=3,
            n_envs=2,
            eval_every=128,
            eval_episodes=1,
            out=str(tmp_path / name),
            overrides={"n_steps": 64, "batch_size": 64, "n_epochs": 2, **overrides},
        )
        return train(config)

    strip = lambda c: [{k: v for k, v in p.items() if k != "wall_s"} for p in c]  # noqa: E731
    fast, slow = run("native"), run("dummy", vec_env="dummy")
    assert strip(fast["curve"]) == strip(slow["curve"])


@pytest.mark.slow
def test_episodes_that_end_before_their_window_are_drawn_again_in_the_single_env_s_order():
    # at this pitch limit the mass-law loses about every other episode before its window: the
    # episodes drawn ahead of time behind it are taken back and drawn again after it
    fast, slow = _pair("AscentEnv-v0", 2, "mass-law", 12.0, pitch_limit_rad=0.13)
    redraws = [0]
    redraw = fast._redraw

    def counted(ended):
        redraws[0] += ended.size
        redraw(ended)

    fast._redraw = counted
    ends = _fly_both(fast, slow, 15, 1)
    assert redraws[0] >= 3 and all(e >= 1 for e in ends)
