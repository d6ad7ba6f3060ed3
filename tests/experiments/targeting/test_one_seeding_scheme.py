"""One seeding scheme: Monte Carlo sample i, protocol episode i and vector-env row i draw alike."""

import gymnasium as gym

import ascent_gym.envs  # noqa: F401
from ascent_gym.envs.targeting.dispersions import sample_generator
from ascent_gym.envs.targeting.monte_carlo import run_monte_carlo
from ascent_gym.envs.task.ignition import plan_ignition
from ascent_gym.envs.task.scenarios import SCENARIOS
from ascent_gym.envs.task.task import AscentTask
from ascent_gym.experiments.evaluation.suite import Suite


def test_monte_carlo_sample_i_is_protocol_episode_i_and_vector_row_i():
    scenario = SCENARIOS["sivb-parking185"]
    plan = plan_ignition(scenario)
    seed, n = 5, 4
    mc = run_monte_carlo(plan.problem, plan.result, scenario.dispersions, n, seed)
    task = AscentTask.from_options(scenario="sivb-parking185")
    suite = Suite("sivb-parking185", episodes=n, seed=seed)
    vec = gym.make_vec(
        "AscentEnv-v0",
        num_envs=n,
        vectorization_mode="vector_entry_point",
        scenario="sivb-parking185",
    )
    vec.reset(seed=seed)
    for i, record in enumerate(mc.records):
        episode = task.start(sample_generator(suite.seed, i))
        assert episode.sample == record.sample
        assert vec.unwrapped._batch.pointing_error_rad[i] == record.sample.engine.pitch_error_rad
    # and the draws differ from sample to sample
    assert len({r.sample for r in mc.records}) == n
