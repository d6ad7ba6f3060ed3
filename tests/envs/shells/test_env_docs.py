"""What ``AscentEnv``'s manual (its docstring) says about rewards holds."""

import re

import gymnasium as gym
import numpy as np
import pytest

import ascent_gym.envs  # noqa: F401
from ascent_gym.baselines.mass_law import MassLawGuidance
from ascent_gym.envs.shells.ascent import AscentEnv
from ascent_gym.envs.task.reward import insertion_score

WEIGHTS = {"insertion": 2.0, "failure": 3.0, "propellant": 0.2}


def _fly(policy, env):
    obs, _ = env.reset(seed=0)
    total = 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += reward
        if terminated or truncated:
            return total, reward, info


def test_the_documented_insertion_scores_are_the_functions():
    doc = AscentEnv.__doc__
    pairs = re.findall(r"(\d\.\d+) at (\d+(?:\.\d+)?) km", doc)
    assert len(pairs) >= 2
    for score, km in pairs:
        assert insertion_score(float(km)) == pytest.approx(float(score), abs=0.005)
    assert "-1 on propellant exhaustion" not in doc  # revision 1's flat failure
    assert "**unweighted**" in doc


def test_reward_is_the_weighted_sum_of_the_unweighted_terms_at_cutoff():
    env = gym.make("AscentEnv-v0", dispersions=False, reward_weights=WEIGHTS)
    guidance = MassLawGuidance(env.unwrapped)
    guidance.reset()
    total, last, info = _fly(guidance, env)
    terms = info["reward_terms"]
    assert info["termination"] == "cutoff"
    assert terms["insertion"] == pytest.approx(insertion_score(info["insertion_error_km"]))
    assert terms["failure"] == 0.0 and -1.0 < terms["propellant"] < 0.0
    assert total == last == pytest.approx(sum(WEIGHTS[k] * v for k, v in terms.items()))


def test_a_failure_is_graded_between_minus_one_and_minus_a_half():
    env = gym.make("AscentEnv-v0", dispersions=False, reward_weights=WEIGHTS)
    total, _, info = _fly(lambda obs: np.array([-1.0], np.float32), env)  # thrust straight down
    terms = info["reward_terms"]
    assert info["termination"] == "reentry"
    assert -1.0 <= terms["failure"] <= -0.5 and terms["insertion"] == 0.0
    assert total == pytest.approx(sum(WEIGHTS[k] * v for k, v in terms.items()))
