"""``AscentVectorEnv`` against ``num_envs`` single ``AscentEnv``: the same episodes, bit for bit.

The reference is Gymnasium's own protocol for a single env under ``NEXT_STEP`` autoreset: the
step after an episode ends resets that env (no seed, no options) and reports reward 0,
``terminated = truncated = False`` and the reset's observation and info. Infos are compared in
the vector-dict convention: every key the single env reports at a step is in the vector info,
its value at index ``i`` equal and ``info["_" + key][i]`` true (nested for ``reward_terms``).
"""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import ascent_gym.envs  # noqa: F401  (registers AscentEnv-v0)
from ascent_gym.envs.shells.ascent import AscentEnv
from ascent_gym.envs.shells.ascent_vector import AscentVectorEnv
from ascent_gym.envs.task.episode import TERMINATIONS
from ascent_gym.envs.task.scenarios import SCENARIOS

ENV_ID = "AscentEnv-v0"
#: Per-episode steering biases: cutoff, exhaustion, re-entry, cutoff, exhaustion, re-entry
#: (at 5 s control intervals the episodes last ~27 to ~76 steps).
BIASES = (0.15, 1.0, -1.0, 0.08, 0.7, -0.35)


def _make_vec(n, **kwargs):
    return gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def _assert_info_row(vinfo: dict, sinfo: dict, i: int, where: str = "info") -> None:
    """Sub-env ``i`` of the vector-dict ``vinfo`` holds exactly the single env's ``sinfo``."""
    for key, value in sinfo.items():
        assert "_" + key in vinfo and bool(vinfo["_" + key][i]), (where, key)
        if isinstance(value, dict):
            _assert_info_row(vinfo[key], value, i, f"{where}[{key!r}]")
        else:
            got = vinfo[key][i]
            assert got == value, (where, key, got, value)
            if not isinstance(value, str):
                assert type(got) is np.float64, (where, key, type(got))
    for key in vinfo:
        if not key.startswith("_") and vinfo["_" + key][i]:
            assert key in sinfo, (where, key)


class _Policy:
    """Noisy constant pitch per episode, the bias changing from one episode to the next."""

    def __init__(self, n: int, seed: int, biases=BIASES) -> None:
        self.rng = np.random.default_rng(seed)
        self.biases = biases
        self.episode = list(range(n))

    def actions(self) -> np.ndarray:
        bias = np.array([self.biases[e % len(self.biases)] for e in self.episode])
        a = bias + 0.15 * self.rng.standard_normal(len(bias))
        # Some out-of-range commands, clipped by both envs.
        a = np.where(self.rng.random(len(bias)) < 0.05, 5.0 * np.sign(a), a)
        return a.astype(np.float32).reshape(-1, 1)

    def episode_ended(self, i: int) -> None:
        self.episode[i] += 1


def _side_by_side(venv, singles, vec_seed, single_seeds, steps, policy, options=None):
    """Step both; assert equality everywhere; return per-env termination/truncation records."""
    n = len(singles)
    vobs, vinfo = venv.reset(seed=vec_seed, options=options)
    for i, (env, s) in enumerate(zip(singles, single_seeds, strict=True)):
        obs, info = env.reset(seed=s, options=options)
        assert np.array_equal(vobs[i], obs)
        _assert_info_row(vinfo, info, i)
    pending = [False] * n
    ends: list[list[str]] = [[] for _ in range(n)]
    autoresets = [0] * n
    for _ in range(steps):
        actions = policy.actions()
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(actions)
        assert vobs.dtype == np.float32 and vobs.shape == (n, 8)
        assert vrew.shape == vterm.shape == vtrunc.shape == (n,)
        for i, env in enumerate(singles):
            if pending[i]:
                obs, info = env.reset()
                reward, terminated, truncated = 0.0, False, False
                autoresets[i] += 1
                assert "thrust_n" in info
            else:
                obs, reward, terminated, truncated, info = env.step(actions[i])
            assert np.array_equal(vobs[i], obs), i
            assert vrew[i] == reward, i
            assert bool(vterm[i]) is terminated, i
            assert bool(vtrunc[i]) is truncated, i
            _assert_info_row(vinfo, info, i)
            pending[i] = terminated or truncated
            if pending[i]:
                ends[i].append(info["termination"] if terminated else "truncated")
                policy.episode_ended(i)
    return ends, autoresets


def test_vector_env_reproduces_single_envs_bit_for_bit_through_autoresets():
    n = 4
    seeds = [101, 202, 303, 404]
    kw = {"control_interval_s": 5.0}
    venv = _make_vec(n, **kw)
    assert isinstance(venv, AscentVectorEnv)
    singles = [gym.make(ENV_ID, **kw) for _ in range(n)]
    ends, autoresets = _side_by_side(venv, singles, seeds, seeds, 260, _Policy(n, 0))
    print("episode ends per sub-env:", ends)
    for i in range(n):
        assert len(ends[i]) >= 3 and autoresets[i] >= 3, (i, ends[i])
    kinds = {e for row in ends for e in row}
    assert kinds == set(TERMINATIONS)  # every path was compared at least once


def test_integer_seed_seeds_sub_env_i_with_episode_seed_including_observation_noise():
    from ascent_gym.envs.targeting.dispersions import episode_seed

    n = 3
    kw = {"control_interval_s": 5.0, "observation_noise": 0.05}
    venv = _make_vec(n, **kw)
    singles = [gym.make(ENV_ID, **kw) for _ in range(n)]
    seeds = [episode_seed(7, i) for i in range(n)]
    ends, autoresets = _side_by_side(
        venv, singles, 7, seeds, 120, _Policy(n, 1, biases=(-1.0, 0.15, 1.0))
    )
    assert all(a >= 1 for a in autoresets), ends
    # ... and the seeds matter: another base seed gives other starts in every row.
    other, _ = _make_vec(n, **kw).reset(seed=8)
    first, _ = _make_vec(n, **kw).reset(seed=7)
    assert all(not np.array_equal(other[i], first[i]) for i in range(n))


@pytest.mark.filterwarnings("ignore:.*max_episode_steps")  # a short limit on purpose
def test_truncation_from_max_episode_steps_matches_time_limit_and_autoresets():
    n, limit = 4, 40
    kw = {"control_interval_s": 5.0}
    venv = _make_vec(n, max_episode_steps=limit, **kw)
    assert venv.max_episode_steps == limit
    singles = [gym.make(ENV_ID, max_episode_steps=limit, **kw) for _ in range(n)]
    # Re-entry (~28 steps) terminates before the limit; a cutoff (~72 steps) is truncated at it.
    ends, _ = _side_by_side(
        venv,
        singles,
        [5, 6, 7, 8],
        [5, 6, 7, 8],
        150,
        _Policy(n, 2, biases=(-1.0, 0.15)),
        options={"dispersions": False},
    )
    kinds = {e for row in ends for e in row}
    assert kinds == {"reentry", "truncated"}, ends


@pytest.mark.filterwarnings("ignore:.*max_episode_steps")  # a short limit on purpose
def test_vector_env_truncates_exactly_at_the_limit_without_terminating():
    venv = _make_vec(2, max_episode_steps=3)
    venv.reset(seed=0)
    for k in range(1, 5):
        _, rew, term, trunc, info = venv.step(np.zeros((2, 1), np.float32))
        assert not term.any()
        assert trunc.tolist() == [k == 3] * 2
        assert rew.tolist() == [0.0, 0.0]
        if k == 4:  # autoreset step: back at ignition
            assert info["time_s"].tolist() == [0.0, 0.0] and info["_thrust_n"].all()
        else:
            assert info["time_s"].tolist() == [float(k)] * 2


@pytest.mark.filterwarnings("ignore:.*max_episode_steps")  # a short limit on purpose
def test_termination_on_the_limit_step_is_also_truncated_as_in_time_limit():
    kw = {"dispersions": False, "control_interval_s": 5.0, "max_episode_steps": 27}
    single = gym.make(ENV_ID, **kw)  # straight down: re-entry on step 27 exactly
    venv = _make_vec(1, **kw)
    single.reset()
    venv.reset()
    for _ in range(27):
        s_out = single.step(np.array([-1.0], np.float32))
        v_out = venv.step(np.array([[-1.0]], np.float32))
    assert s_out[4]["termination"] == "reentry" and s_out[2] and s_out[3]
    assert bool(v_out[2][0]) is True
    assert bool(v_out[3][0]) is s_out[3]


def test_reentry_test_rounds_like_the_single_env():
    base = {"dispersions": False, "control_interval_s": 5.0}
    ref = AscentEnv(**base)
    ref.reset()
    alts = []
    while True:
        _, _, terminated, _, info = ref.step(np.array([-1.0]))
        alts.append(info["altitude_m"])
        if terminated:
            break
    k = next(j for j, a in enumerate(alts) if j > 3 and a < 75e3)
    floor = float(np.nextafter(alts[k], math.inf))  # one altitude ulp above step k's altitude
    single = AscentEnv(altitude_floor_m=floor, **base)
    venv = AscentVectorEnv(num_envs=1, altitude_floor_m=floor, **base)
    single.reset()
    venv.reset()
    for _ in range(k + 1):
        s_out = single.step(np.array([-1.0]))
        v_out = venv.step(np.array([[-1.0]]))
    assert s_out[2] and s_out[4]["termination"] == "reentry"
    assert bool(v_out[2][0]) is s_out[2]


def test_partial_reset_mask_resets_only_the_masked_sub_envs():
    n = 3
    venv = _make_vec(n)
    singles = [gym.make(ENV_ID) for _ in range(n)]
    venv.reset(seed=[1, 2, 3])
    for env, s in zip(singles, (1, 2, 3), strict=True):
        env.reset(seed=s)
    for _ in range(5):
        a = np.full((n, 1), 0.4, np.float32)
        vobs, *_ = venv.step(a)
        for env in singles:
            env.step(a[0])
    vobs2, vinfo = venv.reset(seed=[None, 50, None], options={"reset_mask": [False, True, False]})
    obs1, info1 = singles[1].reset(seed=50)
    assert np.array_equal(vobs2[1], obs1)
    _assert_info_row(vinfo, info1, 1)
    assert np.array_equal(vobs2[[0, 2]], vobs[[0, 2]])
    assert vinfo["time_s"].tolist() == [5.0, 0.0, 5.0]
    assert vinfo["_thrust_n"].tolist() == [False, True, False]
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": [True, False]})


def test_bad_actions_and_arguments_raise_value_error():
    n = 4
    venv = _make_vec(n)
    venv.reset(seed=0)
    for bad in (math.nan, math.inf, -math.inf):
        a = np.zeros((n, 1), np.float32)
        a[2, 0] = bad
        with pytest.raises(ValueError, match="finite"):
            venv.step(a)
    for shape in ((n, 2), (n + 1, 1), (2 * n,), (), (n - 1,)):
        with pytest.raises(ValueError):
            venv.step(np.zeros(shape, np.float32))
    # Nothing moved: the next valid step is the first one.
    _, _, _, _, info = venv.step(np.zeros((n, 1), np.float32))
    assert info["time_s"].tolist() == [1.0] * n
    with pytest.raises(ValueError, match="seed"):
        venv.reset(seed=[1, 2])
    with pytest.raises(ValueError):
        venv.reset(options={"foo": 1})
    for kwargs, name in (
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": True}, "num_envs"),
        ({"num_envs": 2.0}, "num_envs"),
        ({"max_episode_steps": 0}, "max_episode_steps"),
        ({"render_mode": "rgb_array"}, "render_mode"),
        ({"control_interval_s": -1.0}, "control_interval_s"),
        ({"substeps": 0}, "substeps"),
        ({"scenario": "loi-tmx66180"}, "scenario"),
        ({"bogus": 1}, "bogus"),
    ):
        kwargs = {"num_envs": 2, **kwargs}
        with pytest.raises(ValueError, match=name):
            AscentVectorEnv(**kwargs)


def test_vector_spaces_are_the_batched_single_spaces():
    venv = _make_vec(5)
    single = AscentEnv()
    assert venv.single_observation_space == single.observation_space
    assert venv.single_action_space == single.action_space
    assert venv.observation_space.shape == (5, 8) and venv.action_space.shape == (5, 1)
    obs, _ = venv.reset(seed=3)
    assert venv.observation_space.contains(obs)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP


@pytest.mark.slow
def test_a_step_limit_shorter_than_the_full_burn_warns():
    """centaur-leo185 at 0.5 s: 1500 steps are 750 s; its nominal cutoff is at 751.6 s."""
    from ascent_gym.baselines.mass_law import MassLawGuidance

    kw = {"scenario": "centaur-leo185", "control_interval_s": 0.5, "dispersions": False}
    with pytest.warns(UserWarning, match=r"max_episode_steps >= 1858"):
        venv = _make_vec(2, **kw)
    assert venv.max_episode_steps == 1500
    guidance = MassLawGuidance(venv, batched=True)
    obs, _ = venv.reset(seed=0)
    for _ in range(1500):
        obs, _, terminated, truncated, info = venv.step(guidance(obs))
    assert truncated.all() and not terminated.any()  # what the warning was about
    assert info["time_s"] == pytest.approx(750.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _make_vec(2, max_episode_steps=1858, **kw)
        _make_vec(2)  # the registered limit covers every preset at the default interval
    # dispersed: a 4-sigma low thrust burns longer (sigma_F of the preset)
    sigma = SCENARIOS["centaur-leo185"].dispersions.thrust_sigma_fraction
    longest = SCENARIOS["centaur-leo185"].vehicle.burn_time_s / (1 - 4 * sigma)
    with pytest.warns(UserWarning, match=rf"max_episode_steps >= {math.ceil(longest / 0.5)}"):
        _make_vec(2, scenario="centaur-leo185", control_interval_s=0.5, max_episode_steps=1858)
