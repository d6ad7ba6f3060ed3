"""``AscentTask``: the float and array paths agree bit for bit, and the shells add nothing.

That importing the task modules loads no gymnasium is checked in a fresh interpreter by
``tests/test_packaging.py`` (every module of ``ascent_gym.envs.task``, ``task.py`` included);
here, that flying episodes on the task loads none either.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from ascent_gym.baselines.mass_law import MassLawGuidance
from ascent_gym.envs.shells.ascent import AscentEnv
from ascent_gym.envs.shells.ascent_vector import AscentVectorEnv
from ascent_gym.envs.task.config import make_config
from ascent_gym.envs.task.inputs import require_action_value
from ascent_gym.envs.task.task import STEP_KEYS, AscentTask

#: Dispersed starts, observation noise, 2 s intervals (~180 steps a burn: quick, and coarse
#: enough that the episodes end at different steps).
OPTIONS = {"scenario": "falcon9-leo200", "control_interval_s": 2.0, "observation_noise": 0.01}
SEEDS = (3, 17, 101, 2024, 77777)
#: What flies each seed's episode: the guidance ends at cutoff, the constant pitches end early
#: (a dive re-enters, a steep climb runs the tanks dry), so rows end at different steps.
KINDS = ("mass-law", "dive", "mass-law", "climb", "mass-law")


def _policy(task, kind):
    if kind == "dive":
        return lambda obs: np.array([-0.6], dtype=np.float32)
    if kind == "climb":
        return lambda obs: np.array([0.95], dtype=np.float32)
    return MassLawGuidance(task)


def _fly_floats(task, seed, kind):
    """One episode on the float path: every step's (action, obs, state, time, end, info)."""
    rng = np.random.default_rng(seed)
    episode = task.begin(task.start(rng))
    policy = _policy(task, kind)
    obs = task.observe(episode, rng)
    trace = [(None, obs, tuple(episode.state), episode.time_s, None, task.step_info(episode))]
    while True:
        action = require_action_value(policy(obs))
        termination = task.step(episode, action)
        obs = task.observe(episode, rng)
        state = tuple(episode.state)
        trace.append((action, obs, state, episode.time_s, termination, task.step_info(episode)))
        if termination is not None:
            return trace, task.outcome(episode, termination)


def _fly_rows(task, seeds, kinds, restart=None):
    """The same episodes as rows of one batch on the array path (same trace per row).

    ``restart = (row, seed, kind)`` starts a second episode in ``row`` once its first ends, as
    the vector env's autoreset does; its trace and outcome are returned after the others'.
    """
    n = len(seeds)
    rngs = [np.random.default_rng(s) for s in seeds]
    batch = task.batch(n)
    for i, rng in enumerate(rngs):
        task.begin_row(batch, i, task.start(rng))
    policies = [_policy(task, k) for k in kinds]
    obs = task.observe_rows(batch, rngs)

    def entry(i, action, termination):
        state = tuple(batch.states[i].tolist())
        info = task.row_info(batch, i)
        return (action, obs[i].copy(), state, float(batch.time_s[i]), termination, info)

    traces = [[entry(i, None, None)] for i in range(n)]
    outcomes = [None] * n
    row_of = list(range(n))  # which trace each row is writing
    active = np.ones(n, dtype=bool)
    restarting = np.zeros(n, dtype=bool)  # started at this step, not stepped (NEXT_STEP)
    actions = np.zeros(n)
    while active.any():
        frozen = {i: batch.states[i].copy() for i in np.flatnonzero(~active)}
        rows = np.flatnonzero(active & ~restarting)
        for i in rows:
            actions[i] = require_action_value(policies[i](obs[i]))
        report = task.step_rows(batch, actions, rows)
        assert list(report.ended) == sorted(report.ended)  # in row order
        ended = dict(zip(report.ended.tolist(), report.terminations, strict=True))
        for i in np.flatnonzero(restarting):
            _, seed, kind = restart
            rngs[i] = np.random.default_rng(seed)
            task.begin_row(batch, i, task.start(rngs[i]))
            policies[i] = _policy(task, kind)
        obs = task.observe_rows(batch, rngs)
        for i, state in frozen.items():  # rows that ended are not stepped
            assert np.array_equal(batch.states[i], state)
        for i in np.flatnonzero(restarting):
            row_of[i] = len(traces)
            traces.append([entry(i, None, None)])
            outcomes.append(None)
            restarting[i] = False
        for i in rows:
            termination = ended.get(int(i))
            traces[row_of[i]].append(entry(i, actions[i], termination))
            if termination is None:
                continue
            outcomes[row_of[i]] = task.row_outcome(batch, i, termination)
            if restart is not None and restart[0] == i and row_of[i] == i:
                restarting[i] = True
            else:
                active[i] = False
    return traces, outcomes


def _assert_same_trace(got, want, label):
    assert len(got) == len(want), label
    for k, (a, b) in enumerate(zip(got, want, strict=True)):
        action_a, obs_a, *rest_a = a
        action_b, obs_b, *rest_b = b
        assert action_a == action_b, (label, k)
        assert obs_a.dtype == obs_b.dtype == np.float32, (label, k)
        assert np.array_equal(obs_a, obs_b), (label, k)
        assert rest_a == rest_b, (label, k)  # state, time, termination, info: exact floats


@pytest.fixture(scope="module")
def task():
    return AscentTask.from_options(**OPTIONS)


@pytest.fixture(scope="module")
def alone(task):
    """Every seed's episode flown alone on the float path."""
    return [_fly_floats(task, s, k) for s, k in zip(SEEDS, KINDS, strict=True)]


def test_float_and_array_paths_give_bit_identical_episodes(task, alone):
    traces, outcomes = _fly_rows(task, SEEDS, KINDS, restart=(1, 555, "mass-law"))
    for i, (trace, outcome) in enumerate(alone):
        _assert_same_trace(traces[i], trace, f"row {i}")
        assert outcomes[i] == outcome, i  # reward and end-of-episode info
    # the restarted row's second episode is that episode flown alone
    again_trace, again_outcome = _fly_floats(task, 555, "mass-law")
    _assert_same_trace(traces[-1][:1], again_trace[:1], "restart (first observation)")
    _assert_same_trace(traces[-1][1:], again_trace[1:], "restart")
    assert outcomes[-1] == again_outcome
    # what makes the comparison worth having: episodes of different lengths and endings
    lengths = {len(trace) for trace, _ in alone}
    endings = {trace[-1][4] for trace, _ in alone}
    assert len(lengths) >= 3 and {"cutoff", "reentry"} <= endings, (lengths, endings)
    assert len({tuple(trace[0][1]) for trace, _ in alone}) == len(SEEDS)  # dispersed starts


def test_from_options_validates_as_the_envs_do():
    cases = [
        {"unknown_option": 1},
        {"scenario": "no-such-preset"},
        {"scenario": "loi-tmx66180"},
        {"control_interval_s": 0.0},
        {"control_interval_s": float("nan")},
        {"substeps": 0},
        {"observation_noise": -0.1},
        {"pitch_limit_rad": 5.0},
        {"dispersions": "yes"},
        {"reward_weights": {"bogus": 1.0}},
        {"altitude_floor_m": 1e9},
    ]
    for options in cases:
        with pytest.raises(ValueError) as from_task:
            AscentTask.from_options(**options)
        message = str(from_task.value)
        assert "\n" not in message
        for shell in (AscentEnv, AscentVectorEnv):
            with pytest.raises(ValueError) as from_shell:
                shell(**options)
            assert str(from_shell.value) == message, (shell.__name__, options)
    # render_mode and num_envs belong to the shells, not the task
    with pytest.raises(ValueError, match="unknown option"):
        AscentTask.from_options(render_mode="rgb_array")
    assert AscentTask.from_options(**OPTIONS) == AscentTask.from_config(make_config(OPTIONS))
    assert AscentEnv(**OPTIONS).task == AscentTask.from_options(**OPTIONS)


def test_the_single_env_is_the_float_path_and_nothing_more(task):
    env = AscentEnv(**OPTIONS)
    assert env.task == task
    for seed, kind, options in ((17, "mass-law", None), (5, "dive", {"dispersions": False})):
        rng = np.random.default_rng(seed)
        episode = task.begin(task.start(rng, task.dispersions_for(options)))
        obs, info = env.reset(seed=seed, options=options)
        assert np.array_equal(obs, task.observe(episode, rng))
        assert info == task.reset_info(episode)
        policy = _policy(task, kind)
        while True:
            action = policy(obs)
            obs, reward, terminated, truncated, info = env.step(action)
            termination = task.step(episode, require_action_value(action))
            want_info, want_reward = task.step_info(episode), 0.0
            if termination is not None:
                want_reward, end = task.outcome(episode, termination)
                want_info.update(end)
            assert np.array_equal(obs, task.observe(episode, rng))
            assert (reward, terminated, truncated) == (want_reward, termination is not None, False)
            assert info == want_info
            if terminated:
                break


def _row(info, i):
    """Row ``i`` of a vector-dict ``info``: the keys its masks report for that row."""
    out = {}
    for key, value in info.items():
        if key.startswith("_") or not info["_" + key][i]:
            continue
        out[key] = _row(value, i) if isinstance(value, dict) else value[i]
    return out


def test_vector_env_row_i_is_the_task_and_nothing_more(task):
    n = len(SEEDS)
    venv = AscentVectorEnv(num_envs=n, **OPTIONS)
    assert venv.task == task
    rngs = [np.random.default_rng(s) for s in SEEDS]
    episodes = [task.begin(task.start(rng)) for rng in rngs]
    policies = [_policy(task, k) for k in KINDS]
    obs, info = venv.reset(seed=list(SEEDS))
    for i in range(n):
        assert np.array_equal(obs[i], task.observe(episodes[i], rngs[i]))
        assert _row(info, i) == task.reset_info(episodes[i])
    ended_once = np.zeros(n, dtype=bool)
    pending = np.zeros(n, dtype=bool)  # rows the next step autoresets
    while not ended_once.all():
        actions = np.zeros((n, 1), dtype=np.float32)
        for i in np.flatnonzero(~pending):
            actions[i] = policies[i](obs[i])
        obs, rewards, terminated, truncated, info = venv.step(actions)
        assert not truncated.any()
        for i in range(n):
            if pending[i]:  # autoreset (no options): a new episode from the row's generator
                episodes[i] = task.begin(task.start(rngs[i]))
                policies[i] = _policy(task, KINDS[i])
                want_info, want_reward, termination = task.reset_info(episodes[i]), 0.0, None
            else:
                termination = task.step(episodes[i], require_action_value(actions[i]))
                want_info, want_reward = task.step_info(episodes[i]), 0.0
                if termination is not None:
                    want_reward, end = task.outcome(episodes[i], termination)
                    want_info.update(end)
            assert np.array_equal(obs[i], task.observe(episodes[i], rngs[i])), i
            assert rewards[i] == want_reward and terminated[i] == (termination is not None), i
            assert _row(info, i) == want_info, i
            pending[i] = termination is not None
            ended_once[i] |= pending[i]
    assert set(STEP_KEYS) <= set(info)


def test_dispersions_for_is_the_one_switch(task):
    nominal = AscentTask.from_options(**{**OPTIONS, "dispersions": False})
    assert (
        task.dispersions_for()
        is task.dispersions_for({})
        is task.dispersions_for({"dispersions": True})
        is True
    )
    assert task.dispersions_for({"dispersions": False}) is False
    assert (
        nominal.dispersions_for() is False
        and nominal.dispersions_for({"dispersions": True}) is True
    )
    # not dispersed: the nominal start whatever the generator (and nothing drawn from it)
    rng = np.random.default_rng(1)
    assert task.start(rng, dispersions=False) == nominal.start(np.random.default_rng(2))
    assert rng.random() == np.random.default_rng(1).random()
    assert task.start(np.random.default_rng(1)) != nominal.start(np.random.default_rng(1))
    vector = AscentVectorEnv(num_envs=2, **OPTIONS)
    for bad, message in (
        ({"dispersion": False}, r"unknown reset option\(s\) \['dispersion'\]; options: "),
        ({"dispersions": 1}, "reset option dispersions must be True or False"),
        ({"dispersions": np.True_}, "reset option dispersions must be True or False"),
        ({"dispersions": "no"}, "reset option dispersions must be True or False"),
    ):
        for reset in (task.dispersions_for, AscentEnv(**OPTIONS).reset, vector.reset):
            with pytest.raises(ValueError, match=message):
                reset(options=bad) if reset is not task.dispersions_for else reset(bad)


@pytest.mark.slow
def test_flying_the_task_loads_neither_gymnasium_nor_torch():
    """Both paths, from options to outcome, in a fresh interpreter (lazy imports included)."""
    code = textwrap.dedent(
        """
        import sys
        import numpy as np
        from ascent_gym.envs.task.task import AscentTask
        task = AscentTask.from_options(control_interval_s=5.0, observation_noise=0.01)
        rng = np.random.default_rng(0)
        episode = task.begin(task.start(rng, task.dispersions_for({"dispersions": True})))
        while (termination := task.step(episode, 0.2)) is None:
            task.observe(episode, rng)
        task.outcome(episode, termination)
        batch = task.batch(2)
        for i in range(2):
            task.begin_row(batch, i, task.start(rng))
        task.step_rows(batch, np.zeros(2), np.arange(2))
        task.observe_rows(batch, [rng, rng])
        task.row_outcome(batch, 0, "truncated")
        print(sorted(m for m in ("gymnasium", "torch") if m in sys.modules))
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
