import json
import math
import re

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.policies import ActorCriticPolicy

import ascent_gym.envs  # noqa: F401  (registers AscentEnv-v0)
from ascent_gym.agents.action_hold import HoldSchedule
from ascent_gym.agents.behaviour_cloning import (
    DEFAULTS,
    cloning_options,
    fit_actor,
    fly_labelled,
    imitation_loss,
    round_seed,
    warm_start,
)
from ascent_gym.envs.shells.spaces import action_space, observation_space
from ascent_gym.envs.targeting.dispersions import episode_seed
from ascent_gym.experiments.training.train import (
    SELECTION_SEED,
    TrainConfig,
    agent_settings,
    train,
)

SCHEDULE = HoldSchedule(5.0, fine_interval_s=1.0, fine_time_to_go_s=20.0)


def _vector(n):
    return gym.make_vec(
        "AscentEnv-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        scenario="falcon9-leo200",
    )


class _Law:
    """A memoryless stand-in expert (a function of the observation): its labels can be checked."""

    batched = True

    def __init__(self, gain):
        self.gain = gain
        self.resets = 0

    def reset(self, mask=None):
        self.resets += 1

    def __call__(self, obs):
        return (0.3 - self.gain * obs[:, 7:8] + 0.01 * obs[:, 1:2]).astype(np.float32)


def _policy():
    return ActorCriticPolicy(
        observation_space(), action_space(), lambda _: 1e-3, net_arch=[16, 16], use_sde=True
    )


@pytest.mark.parametrize("learner", [None, _Law(0.35)])
def test_labels_are_the_experts_actions_on_the_visited_states(learner):
    expert = _Law(0.3)
    rng = np.random.default_rng(0)
    data = fly_labelled(_vector(2), expert, SCHEDULE, 5, learner=learner, noise=0.02, rng=rng)
    np.testing.assert_array_equal(data.labels, expert(data.observations))
    assert expert.resets == 1 and data.insertion_error_km.shape == (2,)
    # one observation per decision instant: 5 s apart, then 1 s apart near cutoff
    times = data.observations[:, 7]
    assert len(np.unique(times)) < len(times)  # two episodes on the same clock
    assert 2 * 60 < len(times) < 2 * 110


def test_round_seeds_are_deterministic_and_apart_from_the_suites():
    seeds = {round_seed(s, k) for s in range(3) for k in range(6)}
    assert len(seeds) == 18 and round_seed(1, 2) == round_seed(1, 2)
    suites = {episode_seed(base, i) for base in (0, SELECTION_SEED) for i in range(1000)}
    assert not seeds & suites


def test_warm_start_repeats_exactly_and_runs_its_rounds():
    options = cloning_options(
        {"expert": "mass-law", "episodes": 2, "dagger_rounds": 1, "epochs": 1}
    )
    runs = []
    for _ in range(2):
        torch.manual_seed(0)
        policy = _policy()
        mean, var, record = warm_start(
            policy, "AscentEnv-v0", "falcon9-leo200", SCHEDULE, options, seed=3
        )
        runs.append((mean, var, record, policy.state_dict()))
    (m0, v0, r0, w0), (m1, v1, r1, w1) = runs
    assert len(r0["rounds"]) == 2 and r0 == r1
    samples = [r["samples"] for r in r0["rounds"]]
    assert samples == sorted(samples) and samples[0] < samples[-1]  # DAgger pools the rounds
    np.testing.assert_array_equal(m0, m1)
    np.testing.assert_array_equal(v0, v1)
    assert all(torch.equal(w0[k], w1[k]) for k in w0)


def test_a_tiny_fit_reduces_the_imitation_loss():
    rng = np.random.default_rng(1)
    x = rng.standard_normal((512, 8)).astype(np.float32)
    y = (0.1 * np.tanh(x @ rng.standard_normal((8, 1)))).astype(np.float32)
    torch.manual_seed(0)
    policy = _policy()
    before = imitation_loss(policy, x, y, 0.01)
    after = fit_actor(
        policy, x, y, epochs=5, learning_rate=1e-3, batch_size=64, huber_delta=0.01, seed=0
    )
    assert after < 0.5 * before


@pytest.mark.parametrize(
    "entry, message",
    [
        ({"expert": "ppo"}, "behaviour_cloning.expert"),
        ({"episodes": 0}, "behaviour_cloning.episodes"),
        ({"dagger_rounds": -1}, "behaviour_cloning.dagger_rounds"),
        ({"epochs": 2.5}, "behaviour_cloning.epochs"),
        ({"noise": -0.1}, "behaviour_cloning.noise"),
        ({"learning_rate": 0}, "behaviour_cloning.learning_rate"),
        ({"huber_delta": float("nan")}, "behaviour_cloning.huber_delta"),
        ({"rounds": 3}, "unknown key"),
        ({"critic_warmup": 1.0}, "behaviour_cloning.critic_warmup"),
        ([1, 2], "expected a mapping"),
    ],
)
def test_bad_blocks_are_one_line_errors(entry, message):
    with pytest.raises(ValueError, match=re.escape(message)) as err:
        cloning_options(entry)
    assert "\n" not in str(err.value)


def test_the_block_is_read_and_checked_by_the_training_settings():
    assert cloning_options({}) == DEFAULTS
    block = {"expert": "mass-law", "episodes": 4}
    settings = agent_settings(TrainConfig(overrides={"behaviour_cloning": block}))
    assert settings.behaviour_cloning == {**DEFAULTS, **block}
    with pytest.raises(ValueError, match="plain planar agent"):
        agent_settings(TrainConfig(agent="ppo-residual", overrides={"behaviour_cloning": {}}))
    with pytest.raises(ValueError, match=r"behaviour_cloning\.episodes"):
        agent_settings(TrainConfig(overrides={"behaviour_cloning": {"episodes": "many"}}))
    with pytest.raises(ValueError, match="normalize"):
        agent_settings(TrainConfig(overrides={"behaviour_cloning": {}, "normalize": False}))


def test_training_with_the_block_starts_ppo_from_the_frozen_fit(tmp_path):
    block = {"expert": "mass-law", "episodes": 2, "dagger_rounds": 1, "epochs": 1}
    config = TrainConfig(
        timesteps=256,
        seed=3,
        n_envs=4,
        eval_every=256,
        eval_episodes=2,
        out=str(tmp_path / "bc"),
        overrides={
            "behaviour_cloning": {**block, "critic_warmup": 0.9},
            "n_steps": 32,
            "batch_size": 64,
            "n_epochs": 2,
        },
    )
    record = train(config)
    cloning = record["behaviour_cloning"]
    assert len(cloning["rounds"]) == 2 and math.isfinite(cloning["selection_median_km"])
    cloned = json.loads((tmp_path / "bc" / "cloned" / "metadata.json").read_text())
    last = json.loads((tmp_path / "bc" / "last" / "metadata.json").read_text())
    assert cloned["normalization"] == last["normalization"]  # frozen for the run
    before = torch.load(tmp_path / "bc" / "cloned" / "policy.pt", weights_only=True)
    after = torch.load(tmp_path / "bc" / "last" / "policy.pt", weights_only=True)
    actor = [k for k in before if k.startswith(("mlp_extractor.policy_net", "action_net"))]
    critic = [k for k in before if k.startswith(("mlp_extractor.value_net", "value_net"))]
    assert actor and all(torch.equal(before[k], after[k]) for k in actor)  # warm-up: held
    assert any(not torch.equal(before[k], after[k]) for k in critic)  # the critic learned
    # the clone is never the run's best: only an actor PPO has changed is
    assert [p["actor_trained"] for p in record["curve"]] == [False]
    assert not (tmp_path / "bc" / "best").exists()
