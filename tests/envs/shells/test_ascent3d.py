"""``Ascent3DEnv`` and ``Ascent3DVectorEnv``: checkers, determinism, rows = single envs, inputs."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ascent_gym.envs  # noqa: F401  (registers the envs)
from ascent_gym.envs.shells.ascent3d import Ascent3DEnv, Ascent3DVectorEnv
from ascent_gym.envs.targeting.dispersions import episode_seed
from ascent_gym.envs.task.codec import OBSERVATION_BOUND
from ascent_gym.envs.task.episode import TERMINATIONS
from ascent_gym.envs.task.reward import DEFAULT_REWARD_WEIGHTS

ENV_ID = "Ascent3DEnv-v0"


def _make_vec(n, **kwargs):
    return gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def _walk_finite(info: dict, where: str = "info") -> None:
    for key, value in info.items():
        if isinstance(value, dict):
            _walk_finite(value, f"{where}[{key!r}]")
        elif isinstance(value, float):
            assert math.isfinite(value) or key in {
                "apoapsis_altitude_m",
                "apoapsis_error_m",
                "insertion_error_km",
                "height_error_km",
            }, (where, key, value)


# --------------------------------------------------------------------------------------------
# Checkers and registration
# --------------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize(
    "kwargs",
    [{}, {"render_mode": "rgb_array", "observation_noise": 0.05, "control_interval_s": 5.0}],
)
def test_gymnasium_and_sb3_env_checkers_pass_without_warnings(kwargs):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make(ENV_ID, **kwargs)
        check_env(env.unwrapped)
        sb3_check_env(env)
        env.close()
    assert [str(w.message) for w in caught] == []


@pytest.mark.slow
def test_make_vec_returns_the_native_vector_env_and_the_module_form_needs_no_import():
    venv = _make_vec(3)
    assert isinstance(venv, Ascent3DVectorEnv)
    assert venv.max_episode_steps == 1500 == gym.spec(ENV_ID).max_episode_steps
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, 11) and obs.dtype == np.float32
    assert venv.single_action_space.shape == (2,)
    code = (
        "import gymnasium as gym; e = gym.make('ascent_gym.envs:Ascent3DEnv-v0'); "
        "o, _ = e.reset(seed=1); print(type(e.unwrapped).__name__, o.shape)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["Ascent3DEnv", "(11,)"]


# --------------------------------------------------------------------------------------------
# Determinism, single and vector
# --------------------------------------------------------------------------------------------


def _record(env, seed, actions):
    obs, info = env.reset(seed=seed)
    rows = [(obs.tobytes(), sorted(info.items()))]
    for a in actions:
        obs, reward, terminated, _, info = env.step(a)
        rows.append((obs.tobytes(), reward, repr(sorted(info.items()))))
        if terminated:
            break
    return rows


def test_same_seed_same_episode_bit_for_bit_different_seeds_differ():
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, 2).astype(np.float32) for _ in range(80)]
    kw = {"control_interval_s": 5.0, "observation_noise": 0.02}
    a = _record(Ascent3DEnv(**kw), 11, actions)
    b = _record(Ascent3DEnv(**kw), 11, actions)
    c = _record(Ascent3DEnv(**kw), 12, actions)
    assert a == b
    assert a[0][0] != c[0][0]


class _Policy:
    """Noisy constant pitch and yaw per episode, changing from one episode to the next."""

    BIASES = ((0.15, 0.3), (1.0, 0.0), (-1.0, -0.5), (0.1, -1.0))

    def __init__(self, n: int, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.episode = list(range(n))

    def actions(self) -> np.ndarray:
        bias = np.array([self.BIASES[e % len(self.BIASES)] for e in self.episode])
        a = bias + 0.15 * self.rng.standard_normal(bias.shape)
        a = np.where(self.rng.random(bias.shape) < 0.05, 5.0 * np.sign(a), a)
        return a.astype(np.float32)


def _assert_info_row(vinfo: dict, sinfo: dict, i: int, where: str = "info") -> None:
    for key, value in sinfo.items():
        assert "_" + key in vinfo and bool(vinfo["_" + key][i]), (where, key)
        if isinstance(value, dict):
            _assert_info_row(vinfo[key], value, i, f"{where}[{key!r}]")
        else:
            assert vinfo[key][i] == value, (where, key, vinfo[key][i], value)
    for key in vinfo:
        if not key.startswith("_") and vinfo["_" + key][i]:
            assert key in sinfo, (where, key)


@pytest.mark.parametrize("seeding", ["list", "int"])
def test_vector_rows_reproduce_single_envs_bit_for_bit_through_autoresets(seeding):
    n = 4
    kw = {"control_interval_s": 5.0, "observation_noise": 0.01}
    venv = _make_vec(n, **kw)
    singles = [gym.make(ENV_ID, **kw) for _ in range(n)]
    vec_seed = [101, 202, 303, 404] if seeding == "list" else 7
    seeds = vec_seed if seeding == "list" else [episode_seed(7, i) for i in range(n)]
    policy = _Policy(n, 0)
    vobs, vinfo = venv.reset(seed=vec_seed)
    for i, env in enumerate(singles):
        obs, info = env.reset(seed=seeds[i])
        assert np.array_equal(vobs[i], obs)
        _assert_info_row(vinfo, info, i)
    pending = [False] * n
    ends: list[list[str]] = [[] for _ in range(n)]
    for _ in range(220):
        actions = policy.actions()
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(actions)
        assert vobs.shape == (n, 11)
        for i, env in enumerate(singles):
            if pending[i]:
                obs, info = env.reset()
                reward, terminated, truncated = 0.0, False, False
            else:
                obs, reward, terminated, truncated, info = env.step(actions[i])
            assert np.array_equal(vobs[i], obs), i
            assert vrew[i] == reward and bool(vterm[i]) is terminated, i
            assert bool(vtrunc[i]) is truncated, i
            _assert_info_row(vinfo, info, i)
            pending[i] = terminated or truncated
            if terminated:
                ends[i].append(info["termination"])
                assert vinfo["success"].dtype == bool
                policy.episode[i] += 1
    kinds = {e for row in ends for e in row}
    assert kinds == set(TERMINATIONS), ends


def test_vector_env_truncates_at_its_limit_and_warns_when_the_limit_cuts_a_burn():
    with pytest.warns(UserWarning, match="max_episode_steps = 3"):
        venv = _make_vec(2, max_episode_steps=3)
    venv.reset(seed=0)
    for k in range(1, 5):
        _, rew, term, trunc, info = venv.step(np.zeros((2, 2), np.float32))
        assert rew.tolist() == [0.0, 0.0]
        assert not term.any() and trunc.tolist() == [k == 3] * 2
        if k == 4:  # autoreset step: back at ignition
            assert info["time_s"].tolist() == [0.0, 0.0] and info["_yaw_error_rad"].all()


# --------------------------------------------------------------------------------------------
# Robustness and bad input
# --------------------------------------------------------------------------------------------

_ACTION = st.one_of(
    st.floats(-1.5, 1.5),
    st.floats(-1e6, 1e6, allow_nan=False),
    st.sampled_from([-1.0, 0.0, 1.0, -0.0, 1e6, -1e6]),
)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    scenario=st.sampled_from(["falcon9-iss", "falcon9-dogleg", "falcon9-sso", "falcon9-leo200"]),
    interval=st.sampled_from([5.0, 20.0, 60.0]),
    noise=st.sampled_from([0.0, 0.05, 1.0]),
    yaw_limit=st.sampled_from([1e-3, 0.3, math.pi / 2]),
    seed=st.integers(0, 2**32 - 1),
    actions=st.lists(st.tuples(_ACTION, _ACTION), min_size=30, max_size=200),
)
@pytest.mark.slow
def test_any_finite_actions_keep_everything_finite(
    scenario, interval, noise, yaw_limit, seed, actions
):
    env = Ascent3DEnv(
        scenario=scenario,
        control_interval_s=interval,
        observation_noise=noise,
        yaw_limit_rad=yaw_limit,
    )
    obs, info = env.reset(seed=seed)
    assert env.observation_space.contains(obs)
    _walk_finite(info)
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(np.array(a))
        assert obs.dtype == np.float32 and obs.shape == (11,)
        assert np.all(np.isfinite(obs)) and np.all(np.abs(obs) < OBSERVATION_BOUND)
        assert math.isfinite(reward) and truncated is False
        _walk_finite(info)
        if terminated:
            assert info["termination"] in TERMINATIONS
            assert -1.0 - DEFAULT_REWARD_WEIGHTS["propellant"] <= reward <= 1.0
            obs, info = env.reset()
        else:
            assert reward == 0.0 and "termination" not in info


@pytest.mark.parametrize(
    ("action", "error", "match"),
    [
        (np.array([np.nan, 0.0]), ValueError, "action must be finite"),
        (np.array([0.0, np.inf]), ValueError, "action must be finite"),
        (np.array([0.1]), ValueError, r"action must have shape \(2,\)"),
        (np.array([[0.1, 0.2]]), ValueError, r"action must have shape \(2,\)"),
        (np.array([0.1 + 1j, 0.0]), TypeError, "real numbers"),
        (np.array(["0.1", "0"]), TypeError, "real numbers"),
        (np.array([True, False]), TypeError, "real numbers"),
        ([0.1, 0.2, 0.3], ValueError, r"action must have shape \(2,\)"),
    ],
)
def test_bad_actions_raise_one_line_errors(action, error, match):
    env = Ascent3DEnv()
    env.reset(seed=0)
    with pytest.raises(error, match=match) as err:
        env.step(action)
    assert "\n" not in str(err.value)
    venv = _make_vec(2)
    venv.reset(seed=0)
    with pytest.raises((TypeError, ValueError)):
        venv.step(np.stack([np.asarray(action)] * 2) if np.ndim(action) == 1 else action)


def test_plain_lists_and_out_of_range_actions_are_accepted_and_clipped():
    env = Ascent3DEnv(dispersions=False)
    env.reset()
    _, _, _, _, a = env.step([5.0, -7.0])
    env.reset()
    _, _, _, _, b = env.step(np.array([1.0, -1.0], np.float32))
    assert a == b
    assert a["yaw_rad"] == -env.config.yaw_limit_rad


@pytest.mark.parametrize("value", [0.0, -0.1, 1.6, math.inf, "0.2", None])
def test_out_of_range_yaw_limit_is_refused_at_construction(value):
    with pytest.raises(ValueError, match="option yaw_limit_rad") as err:
        gym.make(ENV_ID, yaw_limit_rad=value)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="option yaw_limit_rad"):
        _make_vec(2, yaw_limit_rad=value)


def test_stepping_a_finished_or_unstarted_episode_raises():
    env = Ascent3DEnv(dispersions=False, control_interval_s=20.0)
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(2))
    env.reset()
    while not env.step(np.array([-1.0, 0.0]))[2]:
        pass
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(2))


# --------------------------------------------------------------------------------------------
# Rendering
# --------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_rgb_array_frames_change_and_no_mode_renders_nothing():
    env = Ascent3DEnv(render_mode="rgb_array", control_interval_s=10.0)
    env.reset(seed=0)
    first = env.render()
    for _ in range(10):
        env.step(np.array([0.2, 1.0], np.float32))
    later = env.render()
    assert first.shape == later.shape and first.shape[2] == 3 and first.dtype == np.uint8
    assert not np.array_equal(first, later)
    env.close()
    quiet = Ascent3DEnv()
    quiet.reset(seed=0)
    with pytest.warns(UserWarning, match="without a render_mode"):
        assert quiet.render() is None
