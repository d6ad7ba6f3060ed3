"""The vector residual env flies what DummyVecEnv over ResidualWindowEnv flies, row for row."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

import ascent_gym.envs  # noqa: F401  (registers the envs)
from ascent_gym.agents.residual import ResidualWindowEnv
from ascent_gym.agents.residual_vec import ResidualSB3VecEnv

#: A large residual, so that a wrong base action or a wrong row would show in the flight.
SCALE = 1.0


def _pair(env_id, n, base, window_s=20.0, **options):
    def single():
        return ResidualWindowEnv(gym.make(env_id, **options), SCALE, window_s, base)

    venv = gym.make_vec(env_id, num_envs=2 * n, vectorization_mode="vector_entry_point", **options)
    fast = ResidualSB3VecEnv(venv, SCALE, window_s, base)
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


@pytest.mark.parametrize("base", ["mass-law", "upfg"])
def test_vector_residual_gives_the_transitions_of_dummy_vec_env_over_the_window_env(base):
    fast, slow = _pair("AscentEnv-v0", 3, base, window_s=12.0)
    ends = _fly_both(fast, slow, 60, 1)
    assert all(e >= 2 for e in ends)  # across several episode ends of every row
