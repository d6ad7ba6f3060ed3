import math

import numpy as np
import pytest
from flights import fly  # tests/, on sys.path (beside conftest.py)

import ascent_gym.envs  # noqa: F401
from ascent_gym.baselines.mass_law import MassLawGuidance
from ascent_gym.baselines.open_loop import OpenLoopPolicy
from ascent_gym.baselines.optimal import OptimalPlayback, fit_bilinear_tangent, optimal_from_plan
from ascent_gym.baselines.policy import Policy
from ascent_gym.envs.task.ignition import plan_ignition
from ascent_gym.envs.task.scenarios import SCENARIOS
from ascent_gym.envs.task.task import AscentTask
from ascent_gym.experiments.evaluation.flights import trace_episode
from ascent_gym.experiments.evaluation.suite import Suite


@pytest.mark.slow
@pytest.mark.parametrize("name", ["falcon9-leo200", "sivb-parking185", "centaur-leo185"])
def test_optimum_meets_the_boundary_conditions_and_is_a_minimum(name):
    sc = SCENARIOS[name]
    sol = optimal_from_plan(sc)
    r, vr, vh, _ = sol.final_state
    assert r == pytest.approx(sc.target.periapsis_radius_m(sc.body), abs=1e-3)
    assert vr == pytest.approx(0.0, abs=1e-6)
    assert vh == pytest.approx(sc.target.periapsis_speed_m_s(sc.body), abs=1e-6)
    assert sol.cost_multiplier > 0.0  # normal extremal, thrust minimising H
    # no steering that reaches the target burns shorter: the targeted open-loop plan does not
    assert sol.burn_time_s <= plan_ignition(sc).burn_time_s + 1e-6


def test_bilinear_tangent_is_close_to_but_not_the_round_earth_optimum():
    sol = optimal_from_plan(SCENARIOS["falcon9-leo200"])
    _, max_dev = fit_bilinear_tangent(sol)
    # measured 0.27 deg: flat-Earth optimality misses the centrifugal and gravity-gradient terms
    assert math.radians(0.05) < max_dev < math.radians(1.0)


def _fly(name, make):
    """The nominal episode's last ``info``, flown by the protocol's episode loop."""

    def factory(task, batched):
        policy = make(task)
        assert isinstance(policy, Policy)
        return policy

    return trace_episode(factory, Suite(name, episodes=1, dispersions=False), 0)[-1]


@pytest.mark.parametrize("name", ["falcon9-leo200", "falcon9-200x400", "sivb-parking185"])
def test_mass_law_propellant_within_0_05_percent_of_the_optimum(name):
    optimal = _fly(name, OptimalPlayback)
    mass_law = _fly(name, MassLawGuidance)
    assert optimal["termination"] == mass_law["termination"] == "cutoff"
    assert abs(optimal["insertion_error_km"]) < 0.01
    excess = mass_law["propellant_used_kg"] / optimal["propellant_used_kg"] - 1.0
    # measured +0.0032 % (falcon9), -0.0001 % (sivb: within the playback's own insertion error)
    # (upper bound: better passes; the floor checks the yardstick, not the law: nothing beats
    # the optimal playback by more than its own accuracy)
    assert -1e-5 < excess < 5e-4


def test_open_loop_policy_flies_the_plan_from_observations_only():
    info = _fly("falcon9-leo200", OpenLoopPolicy)
    assert info["termination"] == "cutoff"
    assert info["insertion_error_km"] < 0.02
    assert info["burn_time_s"] == pytest.approx(
        plan_ignition(SCENARIOS["falcon9-leo200"]).burn_time_s, abs=0.01
    )


def test_batched_open_loop_and_optimal_policies_match_single():
    task = AscentTask.from_options()
    for make in (OpenLoopPolicy, OptimalPlayback):
        single, batched = make(task), make(task, batched=True)
        batched.reset()

        def both(obs, single=single, batched=batched):
            a = single(obs)
            assert np.array_equal(batched(obs[None, :]), a.reshape(1, 1))
            return a

        _, _, flight = fly(task, both, seed=1, max_steps=30)
        assert flight.steps == 30


@pytest.mark.slow
def test_direct_method_agrees_with_the_indirect_to_1e_3_s():
    from ascent_gym.baselines.optimal import solve_direct

    sc = SCENARIOS["sivb-parking185"]
    t_direct, _, pitch = solve_direct(sc, max_iterations=40)
    indirect = optimal_from_plan(sc)
    # measured 3e-8 s; piecewise-linear pitch on 30 segments costs no measurable burn time
    assert t_direct == pytest.approx(indirect.burn_time_s, abs=1e-3)
    assert t_direct >= indirect.burn_time_s - 1e-6  # the indirect optimum is not beaten
    assert np.max(
        np.abs(
            pitch - np.interp(np.linspace(0, t_direct, 31), indirect.times_s, indirect.pitch_rad)
        )
    ) < math.radians(0.5)
