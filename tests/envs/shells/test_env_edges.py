"""Env edges: actions that are not real numbers, stepping before reset, numpy seeds."""

import gymnasium as gym
import numpy as np
import pytest

import ascent_gym.envs  # noqa: F401


@pytest.fixture(scope="module")
def single():
    env = gym.make("AscentEnv-v0").unwrapped
    yield env
    env.close()


@pytest.fixture(scope="module")
def vector():
    env = gym.make_vec("AscentEnv-v0", num_envs=3, vectorization_mode="vector_entry_point")
    yield env
    env.close()


BAD_KIND = [
    np.array([0.5 + 0.5j]),  # complex: was silently cut to its real part
    np.array([0.5 + 0j]),  # even with no imaginary part: the dtype is wrong
    np.array(["0.5"]),
    np.array([None]),
    np.array([object()]),
    "0.5",
    np.array([True]),
]


@pytest.mark.parametrize("action", BAD_KIND, ids=lambda a: type(a).__name__ + repr(a)[:20])
def test_single_env_refuses_actions_that_are_not_real_numbers(single, action):
    single.reset(seed=1)
    before = single._episode.state
    with pytest.raises(TypeError, match="action must hold real numbers"):
        single.step(action)
    assert single._episode.state == before and single._episode.time_s == 0.0  # nothing flew


@pytest.mark.parametrize("action", BAD_KIND, ids=lambda a: type(a).__name__ + repr(a)[:20])
def test_vector_env_refuses_actions_that_are_not_real_numbers(vector, action):
    vector.reset(seed=1)
    batch = np.repeat(np.asarray(action).reshape(1, -1), 3, axis=0)
    with pytest.raises(TypeError, match="action must hold real numbers"):
        vector.step(batch)


def test_integer_and_list_actions_still_fly_as_their_float_value(single):
    single.reset(seed=2)
    a = single.step([0])[0]
    single.reset(seed=2)
    b = single.step(np.array([0.0], dtype=np.float32))[0]
    assert np.array_equal(a, b)


@pytest.mark.filterwarnings("ignore:invalid value encountered")  # the never-reset row
def test_stepping_the_vector_env_before_reset_raises():
    env = gym.make_vec("AscentEnv-v0", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(RuntimeError, match=r"never reset: call reset\(\)"):
        env.step(np.zeros((2, 1)))
    # a partial reset is not enough either: sub-environment 1 has no state
    env.reset(seed=[0, 1], options={"reset_mask": np.array([True, False])})
    with pytest.raises(RuntimeError, match=r"sub-environment\(s\) \[1\] never reset"):
        env.step(np.zeros((2, 1)))
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros((2, 1)))
    assert np.all(np.isfinite(obs))


def test_numpy_integer_seeds_give_the_python_int_episode(vector, single):
    a, _ = vector.reset(seed=np.int64(7))
    b, _ = vector.reset(seed=7)
    assert np.array_equal(a, b)
    c, _ = vector.reset(seed=[np.int64(7), np.uint32(8), np.int32(9)])
    d, _ = single.reset(seed=np.int64(8))
    assert np.array_equal(d, c[1])


def test_an_integer_seed_seeds_row_i_with_the_projects_one_scheme(vector, single):
    """reset(seed=s): row i flies episode i of the suite seeded s (and Monte Carlo sample i)."""
    from ascent_gym.envs.targeting.dispersions import episode_seed

    rows, _ = vector.reset(seed=11)
    for i in range(len(rows)):
        alone, _ = single.reset(seed=episode_seed(11, i))
        assert np.array_equal(rows[i], alone)


@pytest.mark.parametrize("seed", ["7", 7.0, [1, 2, "x"], True, -3])
def test_bad_seeds_are_refused_with_one_line(vector, seed):
    with pytest.raises((TypeError, ValueError), match="seed") as err:
        vector.reset(seed=seed)
    assert "\n" not in str(err.value)
