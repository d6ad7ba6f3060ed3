"""UPFG on the 3-D task: plane targeting through the observation's out-of-plane terms."""

import math

import numpy as np
import pytest

from ascent_gym.baselines.upfg import UpfgGuidance
from ascent_gym.envs.shells.ascent3d import Ascent3DEnv, Ascent3DVectorEnv
from ascent_gym.envs.task.scenarios import SCENARIOS_3D


def _fly(env, policy, seed):
    obs, _ = env.reset(seed=seed)
    policy.reset()
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            return info


@pytest.mark.parametrize("name", sorted(SCENARIOS_3D))
def test_nominal_insertion_reaches_heights_and_plane(name):
    """The issue's nominal target is 0.1 km and 0.01 deg; measured under 8 m and 3e-5 deg."""
    env = Ascent3DEnv(scenario=name, dispersions=False)
    policy = UpfgGuidance(env.task)
    info = _fly(env, policy, 0)
    assert info["termination"] == "cutoff"
    assert abs(info["periapsis_error_m"]) < 10.0
    assert abs(info["apoapsis_error_m"]) < 10.0
    assert math.degrees(info["wedge_rad"]) < 1e-3
    assert policy.unconverged_updates[0] == 0


def test_actions_are_pitch_and_yaw_within_the_box():
    env = Ascent3DEnv(scenario="falcon9-dogleg", dispersions=False)
    policy = UpfgGuidance(env.task)
    obs, _ = env.reset(seed=0)
    yaws = []
    for _ in range(60):
        action = policy(obs)
        assert action.shape == (2,) and action.dtype == np.float32
        assert np.all(np.abs(action) <= 1.0)
        yaws.append(float(action[1]))
        obs, *_ = env.step(action)
    # the dog-leg turns the plane by 1.5 deg: the yaw is used, and in one sense
    assert max(abs(y) for y in yaws) > 0.01


def test_batched_rows_equal_single_episodes():
    """A vector env row flown with the batched policy equals the single env, action by action."""
    seeds = [3, 4, 5]
    vec = Ascent3DVectorEnv(num_envs=len(seeds), scenario="falcon9-iss")
    batched = UpfgGuidance(vec.task, batched=True)
    obs, _ = vec.reset(seed=seeds)
    steps = 40
    rows = []
    for _ in range(steps):
        action = batched(obs)
        rows.append(action.copy())
        obs, *_ = vec.step(action)
    for i, seed in enumerate(seeds):
        env = Ascent3DEnv(scenario="falcon9-iss")
        single = UpfgGuidance(env.task)
        o, _ = env.reset(seed=seed)
        for k in range(steps):
            a = single(o)
            assert np.array_equal(a, rows[k][i])
            o, *_ = env.step(a)


@pytest.mark.slow
def test_dispersed_insertions_within_100_m_and_the_plane():
    """20 dispersed episodes per 3-D preset (measured over 50: p95 17-30 m, wedge < 5e-4 deg)."""
    for name in sorted(SCENARIOS_3D):
        env = Ascent3DEnv(scenario=name)
        policy = UpfgGuidance(env.task)
        for seed in range(20):
            info = _fly(env, policy, seed)
            assert info["termination"] == "cutoff"
            assert info["insertion_error_km"] < 0.1
            assert math.degrees(info["wedge_rad"]) < 0.005


def test_the_registry_builds_upfg_for_either_task_and_refuses_planar_laws_in_3d():
    from ascent_gym.agents.registry import build_policy
    from ascent_gym.envs.task.task3d import Ascent3DTask

    task = Ascent3DTask.from_options(scenario="falcon9-iss")
    assert isinstance(build_policy("upfg", task, False), UpfgGuidance)
    with pytest.raises(ValueError, match="flies ascent only, not ascent3d"):
        build_policy("mass-law", task, False)
