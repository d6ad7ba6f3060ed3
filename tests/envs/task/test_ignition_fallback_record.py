"""A fallback plan records the best attempt's problem with that attempt's result."""

from __future__ import annotations

import warnings

import pytest

from ascent_gym.envs.task.ignition import plan_ignition
from ascent_gym.experiments.benchmarks.user_scenarios import user_scenarios


def _plan(name: str):
    (scenario,) = [s for s in user_scenarios() if s.name == name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return plan_ignition(scenario)


def _guess(problem) -> tuple[float, float, float, float]:
    return (
        problem.ignition_guess_s,
        problem.pitch_guess_rad,
        problem.yaw_guess_rad,
        problem.pitch_rate_guess_rad_s,
    )


def test_a_fallback_plans_problem_is_the_one_its_result_started_from():
    """storable-300x500: its best attempt is a scan guess, not the first fixed guess.

    The plan used to pair the first attempt's problem (pitch 0.2 rad, rate -1.5e-3 rad/s)
    with the best attempt's result, whose iteration started from another guess.
    """
    plan = _plan("storable-300x500")
    assert plan.status == "fallback" and plan.result.history
    assert tuple(float(v) for v in plan.result.history[0][:4]) == _guess(plan.problem)
    assert _guess(plan.problem) != (0.0, 0.2, 0.0, -1.5e-3)  # the best is not the first here
    assert plan.result.performance_index < float("inf")


@pytest.mark.parametrize("name", ["kick-250x250", "small-200x200"])
def test_a_fallback_whose_guesses_are_all_infeasible_reports_its_first_guess(name):
    """Every guess infeasible (J infinite): the first attempt is the best, problem and result."""
    plan = _plan(name)
    assert plan.status == "fallback" and not plan.result.history
    result = plan.result
    point = (result.ignition_time_s, result.pitch_rad, result.yaw_rad, result.pitch_rate_rad_s)
    assert point == _guess(plan.problem)
    assert "infeasible" in result.reason
