"""The residual agent over UPFG on the degraded-actuator track (falcon9-leo200-actuator)."""

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

import ascent_gym.envs  # noqa: F401  (registers AscentEnv-v0)
from ascent_gym.agents.fault_randomization import FaultMixEnv, fault_variants
from ascent_gym.agents.registry import POLICIES, build_policy, shipped_agent
from ascent_gym.agents.residual import ResidualWindowEnv
from ascent_gym.envs.task.scenarios import SCENARIOS
from ascent_gym.envs.task.task import AscentTask
from ascent_gym.envs.task.task3d import Ascent3DTask
from ascent_gym.experiments.evaluation.protocol import evaluate
from ascent_gym.experiments.evaluation.suite import Suite
from ascent_gym.experiments.training.train import (
    DEFAULT_SCENARIOS,
    ENV_IDS,
    SELECTION_SEED,
    TrainConfig,
    agent_settings,
    train,
)

torch.set_num_threads(1)

AGENT = "ppo-residual-actuator"
TRACK = "falcon9-leo200-actuator"


def test_the_agent_is_a_planar_residual_over_upfg_trained_on_the_actuator_track():
    entry = POLICIES[AGENT]
    assert entry.kind == "agent" and entry.tasks == ("ascent",)
    assert DEFAULT_SCENARIOS[AGENT] == TRACK and ENV_IDS[AGENT] == "AscentEnv-v0"
    assert SCENARIOS[TRACK].faults.actuated
    settings = agent_settings(TrainConfig(agent=AGENT, scenario=TRACK))
    assert settings.residual_base == "upfg" and settings.hold is None
    assert settings.residual_scale == 0.01 and settings.window_s == 20.0
    assert settings.fault_randomization == {"attitude_lag_s": [0.0, 4.0, 8.0, 12.0, 16.0]}
    with pytest.raises(ValueError, match="flies ascent only, not ascent3d"):
        build_policy(AGENT, Ascent3DTask.from_options(scenario="falcon9-iss"), batched=True)


@pytest.mark.slow
def test_the_shipped_agent_records_its_track_and_base_and_beats_upfg_there():
    folder = shipped_agent(AGENT)
    meta = json.loads((folder / "metadata.json").read_text(encoding="utf-8"))
    assert meta["residual_base"] == "upfg" and meta["observation_history"] == 4
    assert meta["architecture"]["observation_size"] == 4 * 8  # its last 4 decisions' observations
    record = meta["record"]
    assert record["scenario"] == TRACK and record["agent"] == AGENT
    assert "upfg_median_km" in record["selection"]  # set beside UPFG, the guidance it corrects
    assert (folder / "curves.json").is_file() and (folder / "training_curves.png").is_file()
    build_policy(AGENT, AscentTask.from_options(scenario=TRACK), batched=True)
    suite = Suite(TRACK, 20, SELECTION_SEED)
    agent = evaluate(AGENT, suite, executor="serial").summary["insertion_error_km"]
    upfg = evaluate("upfg", suite, executor="serial").summary["insertion_error_km"]
    assert agent["median"] < upfg["median"] and agent["p95"] < upfg["p95"]


@pytest.mark.slow
def test_training_starts_from_upfg_on_the_actuator_track(tmp_path):
    record = train(
        TrainConfig(
            agent=AGENT,
            scenario=TRACK,
            timesteps=256,
            seed=3,
            n_envs=4,
            eval_every=256,
            eval_episodes=3,
            out=str(tmp_path / "r"),
            overrides={"n_steps": 64, "batch_size": 256},
        )
    )
    meta = json.loads((tmp_path / "r" / "best" / "metadata.json").read_text())
    assert meta["residual_base"] == "upfg" and meta["architecture"]["action_size"] == 1
    upfg = evaluate("upfg", Suite(TRACK, 3, SELECTION_SEED)).summary["insertion_error_km"]
    assert record["curve"][0]["insertion_error_median_km"] <= 2.0 * upfg["median"]


def test_fault_variants_set_one_field_and_refuse_anything_else():
    variants = fault_variants(TRACK, {"attitude_lag_s": [0, 4.0]})
    assert [v.faults.attitude_lag_s for v in variants] == [0.0, 4.0]
    assert {v.faults.pitch_rate_limit_rad_s for v in variants} == {0.005}  # the rest kept
    assert variants[0].target == SCENARIOS[TRACK].target and len({v.name for v in variants}) == 2
    for bad, word in (
        ({}, "one field"),
        ({"attitude_lag_s": [1.0], "mass_sigma_kg": [1.0]}, "one field"),
        ({"lag_s": [1.0]}, "not a FaultModels field"),
        ({"attitude_lag_s": []}, "non-empty list"),
        ({"attitude_lag_s": [-1.0]}, "attitude_lag_s"),
    ):
        with pytest.raises(ValueError, match=word):
            fault_variants(TRACK, bad)


@pytest.mark.slow
def test_each_episode_flies_one_variant_drawn_reproducibly_under_the_residual():
    def mix():
        variants = fault_variants(TRACK, {"attitude_lag_s": [0.0, 16.0]})
        envs = [gym.make("AscentEnv-v0", scenario=v) for v in variants]
        return ResidualWindowEnv(FaultMixEnv(envs), 0.01, base="upfg")

    runs = []
    for _ in range(2):
        env = mix()
        first = env.reset(seed=5)[0]
        lags = [env.unwrapped.task.scenario.faults.attitude_lag_s]
        for _ in range(5):
            env.reset()
            lags.append(env.unwrapped.task.scenario.faults.attitude_lag_s)
        runs.append((first, lags))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    assert runs[0][1] == runs[1][1] and set(runs[0][1]) == {0.0, 16.0}
