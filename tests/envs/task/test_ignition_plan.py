"""The ignition plan of any scenario: presets pinned, own RK4 step, bounded work, fallback."""

import dataclasses
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import ascent_gym.envs  # noqa: F401  (registers AscentEnv-v0)
from ascent_gym.agents.registry import build_policy
from ascent_gym.baselines.mass_law import MassLawGuidance
from ascent_gym.baselines.open_loop import OpenLoopBurn, OpenLoopPolicy
from ascent_gym.baselines.optimal import OptimalPlayback
from ascent_gym.envs.physics.bodies import EARTH
from ascent_gym.envs.physics.vehicles import Engine, Vehicle
from ascent_gym.envs.targeting import flight, solver
from ascent_gym.envs.targeting.flight import integrate_burn
from ascent_gym.envs.task import ignition
from ascent_gym.envs.task.config import CONTROL_INTERVAL_RANGE_S, make_config
from ascent_gym.envs.task.flight import fly_episode
from ascent_gym.envs.task.ignition import (
    PLAN_FUNCTION_EVALUATIONS,
    PLAN_RK4_STEP_S,
    IgnitionPlanWarning,
    NoIgnitionPlanError,
    ascent_problem,
    draw_episode_start,
    fallback_burn_time_s,
    plan_ignition,
)
from ascent_gym.envs.task.scenario_files import dumps_scenario
from ascent_gym.envs.task.scenarios import SCENARIOS, InitialState, Scenario, TargetOrbit
from ascent_gym.envs.task.task import AscentTask
from ascent_gym.experiments.evaluation.flights import trace_episode
from ascent_gym.experiments.evaluation.suite import Suite

# The presets' plans as shipped (recorded before the plan got its own step and fallback):
# (ignition time s, initial pitch rad, pitch rate rad/s, burn time s). The leaderboard and the
# shipped agents were made with these; they must not move.
PINNED = {
    "falcon9-leo200": (
        0.00032888407699403104,
        0.6027900345325812,
        -0.0021838525156887057,
        355.03944664698224,
    ),
    "falcon9-200x400": (
        0.0003190708655901882,
        0.603750594105491,
        -0.0021899591783288838,
        356.2993089538516,
    ),
    "centaur-leo185": (
        7.357227645653943e-05,
        0.6829250260633577,
        -0.0011657009294235234,
        749.787090478976,
    ),
    "sivb-parking185": (
        30.00165426671268,
        0.11542554742820044,
        -0.0009744943808078924,
        127.50115216076675,
    ),
}


def _small_stage(name="small-stage-no-plan"):
    """A stage that cannot reach orbit: its ideal delta-v is below the speed it must gain."""
    return Scenario(
        name=name,
        description="small launcher stage from low, slow staging (test)",
        body=EARTH,
        vehicle=Vehicle(
            name="small stage",
            gross_mass_kg=2800.0,
            dry_mass_kg=600.0,
            engine=Engine.from_specific_impulse(thrust_n=26e3, specific_impulse_s=343.0),
        ),
        initial_state=InitialState(
            altitude_m=80e3, speed_m_s=2500.0, flight_path_angle_rad=math.radians(25.0)
        ),
        target=TargetOrbit(periapsis_altitude_m=200e3, apoapsis_altitude_m=200e3),
        dispersions=SCENARIOS["falcon9-leo200"].dispersions,
    )


def _quiet_plan(scenario):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IgnitionPlanWarning)
        return plan_ignition(scenario)


# --- presets --------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(PINNED))
def test_preset_plans_are_pinned(name):
    plan = plan_ignition(SCENARIOS[name])
    got = (plan.ignition_time_s, plan.initial_pitch_rad, plan.pitch_rate_rad_s, plan.burn_time_s)
    assert plan.converged and plan.status == "converged"
    # Pinned to the solver's convergence, not to the last bit: numpy 2.4.6 / scipy 1.17.1 moved
    # the converged pitch rate by 1e-8 relative (~1e-12 rad/s) from the versions it was pinned on.
    for value, pinned in zip(got, PINNED[name], strict=True):
        assert value == pytest.approx(pinned, rel=1e-6, abs=1e-12)
    assert plan.problem.rk4_step_s == PLAN_RK4_STEP_S == SCENARIOS[name].control_interval_s


# --- the targeter's own step ----------------------------------------------------------------


def test_plan_does_not_depend_on_the_control_interval():
    sc = SCENARIOS["falcon9-leo200"]
    fine = dataclasses.replace(sc, control_interval_s=CONTROL_INTERVAL_RANGE_S[0])
    a, b = plan_ignition(sc), plan_ignition(fine)
    assert b.problem.rk4_step_s == PLAN_RK4_STEP_S
    assert (b.ignition_time_s, b.initial_pitch_rad, b.pitch_rate_rad_s, b.burn_time_s) == (
        a.ignition_time_s,
        a.initial_pitch_rad,
        a.pitch_rate_rad_s,
        a.burn_time_s,
    )


@pytest.mark.parametrize("name", ["falcon9-leo200", "sivb-parking185"])
def test_a_finer_targeting_step_leaves_the_burnout_inside_the_tolerances(name):
    """Why 1 s is enough: the plan integrated at a quarter of the step still meets 10 m, 1 cm/s."""
    sc = SCENARIOS[name]
    plan = plan_ignition(sc)
    fine = ascent_problem(sc, 0.0, 0.0, rk4_step_s=PLAN_RK4_STEP_S / 4)
    res = plan.result
    integrated = integrate_burn(
        fine, np.array([res.ignition_time_s, res.pitch_rad, 0.0, res.pitch_rate_rad_s])
    )
    r = np.array(integrated.final_state[:3])
    v = np.array(integrated.final_state[3:6])
    radius = float(np.linalg.norm(r))
    assert abs(radius - sc.target.periapsis_radius_m(sc.body)) < 10.0
    assert abs(float(r @ v) / radius) < 0.01
    assert integrated.burn_duration_s == pytest.approx(plan.burn_time_s, abs=1e-3)


def _count_integrations(monkeypatch):
    calls = {"fly": 0, "rk4_steps": 0}
    real_integrate_burn, real_prop = solver.integrate_burn, flight.propagate_cartesian

    def counting_integrate_burn(*args, **kwargs):
        calls["fly"] += 1
        return real_integrate_burn(*args, **kwargs)

    def counting_prop(*args, **kwargs):
        calls["rk4_steps"] += kwargs.get("substeps", 1)
        return real_prop(*args, **kwargs)

    monkeypatch.setattr(solver, "integrate_burn", counting_integrate_burn)
    monkeypatch.setattr(ignition, "integrate_burn", counting_integrate_burn)
    monkeypatch.setattr(flight, "propagate_cartesian", counting_prop)
    return calls


def test_construction_work_is_bounded_at_the_finest_control_interval(monkeypatch):
    """gym.make at 1 ms: the plan's work is the 1 s plan's, not 1000 times it."""
    calls = _count_integrations(monkeypatch)
    sc = dataclasses.replace(
        SCENARIOS["falcon9-leo200"], name="f9-fine", control_interval_s=CONTROL_INTERVAL_RANGE_S[0]
    )
    env = gym.make("AscentEnv-v0", scenario=sc)
    assert env.unwrapped.plan.integrations == calls["fly"]
    env.close()
    burn_steps = math.ceil(sc.vehicle.burn_time_s / PLAN_RK4_STEP_S)
    assert 0 < calls["fly"] <= PLAN_FUNCTION_EVALUATIONS
    assert calls["rk4_steps"] <= calls["fly"] * burn_steps


def test_a_scenario_without_a_plan_costs_bounded_work(monkeypatch):
    calls = _count_integrations(monkeypatch)
    plan = _quiet_plan(_small_stage("small-stage-work"))
    # Every guess is infeasible at once: 3 fixed guesses and the 20-guess scan, no attempts.
    assert calls["fly"] == plan.integrations == 3 + 20


def test_a_scenario_that_spends_the_whole_budget_stays_within_it(monkeypatch):
    """The S-IVB-like stage re-aimed at 300 x 300 km: every attempt runs to its cap."""
    calls = _count_integrations(monkeypatch)
    sc = dataclasses.replace(
        SCENARIOS["sivb-parking185"],
        name="sivb-300x300-work",
        target=TargetOrbit(periapsis_altitude_m=300e3, apoapsis_altitude_m=300e3),
    )
    plan = _quiet_plan(sc)
    assert not plan.converged
    assert PLAN_FUNCTION_EVALUATIONS - 40 < calls["fly"] <= PLAN_FUNCTION_EVALUATIONS
    assert plan.integrations == calls["fly"]


@pytest.mark.parametrize("bad", [1e-6, 1e-4, 0.0, 61.0])
def test_control_interval_outside_the_range_is_refused_with_the_range(bad):
    with pytest.raises(ValueError, match=r"control_interval_s = .* is outside \[0\.001, 60\]"):
        make_config({"control_interval_s": bad})


def test_scenario_with_too_fine_an_interval_is_refused_naming_the_field():
    sc = dataclasses.replace(SCENARIOS["falcon9-leo200"], control_interval_s=1e-6)
    with pytest.raises(ValueError, match=r"control_interval_s = 1e-06, outside \[0\.001, 60\]"):
        gym.make("AscentEnv-v0", scenario=sc)


# --- no plan: fallback ------------------------------------------------------------------------


def test_the_small_stage_cannot_reach_orbit_by_the_rocket_equation():
    """The fallback test case really has no plan: not even an ideal burn reaches the speed."""
    sc = _small_stage()
    gain = sc.target.periapsis_speed_m_s(sc.body) - sc.initial_state.speed_m_s
    assert sc.vehicle.ideal_delta_v_m_s < gain


def test_fallback_plan_ignites_at_staging_and_warns_once():
    sc = _small_stage("small-stage-warn")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plan = plan_ignition(sc)
        assert plan_ignition(sc) is plan
        gym.make("AscentEnv-v0", scenario=sc).close()
        gym.make_vec(
            "AscentEnv-v0", num_envs=2, vectorization_mode="vector_entry_point", scenario=sc
        ).close()
    ours = [w for w in caught if issubclass(w.category, IgnitionPlanWarning)]
    assert len(ours) == 1
    message = str(ours[0].message)
    assert "small-stage-warn" in message and "staging state" in message
    assert not plan.converged and plan.status == "fallback"
    assert plan.ignition_time_s == 0.0 and plan.pitch_rate_rad_s == 0.0
    s0 = sc.initial_planar_state()
    assert plan.ignition_state.radius_m == pytest.approx(s0.radius_m, rel=1e-12)
    assert plan.ignition_state.radial_speed_m_s == pytest.approx(s0.radial_speed_m_s, abs=1e-9)
    assert plan.ignition_state.mass_kg == sc.vehicle.gross_mass_kg
    assert plan.initial_pitch_rad == pytest.approx(sc.initial_state.flight_path_angle_rad)
    assert plan.burn_time_s == fallback_burn_time_s(sc)
    assert draw_episode_start(sc).ignition_time_s == 0.0


def test_fallback_burn_time_is_the_rocket_equation_bounded_by_the_burn():
    sc = _small_stage()
    v, e = sc.vehicle, sc.vehicle.engine
    gain = sc.target.periapsis_speed_m_s(sc.body) - sc.initial_state.speed_m_s
    ideal = v.gross_mass_kg / e.mass_flow_kg_s * (1.0 - math.exp(-gain / e.exhaust_velocity_m_s))
    assert ideal > v.burn_time_s  # this stage: the ideal burn needs more than the tanks hold
    assert fallback_burn_time_s(sc) == v.burn_time_s
    # On the presets it is short of the planned burn by the gravity and steering losses only.
    for name in PINNED:
        preset = SCENARIOS[name]
        estimate, planned = fallback_burn_time_s(preset), plan_ignition(preset).burn_time_s
        assert 0.85 * planned < estimate < planned


def test_reset_info_reports_the_plan_in_both_envs():
    sc = _small_stage("small-stage-info")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IgnitionPlanWarning)
        env = gym.make("AscentEnv-v0", scenario=sc)
        venv = gym.make_vec(
            "AscentEnv-v0", num_envs=3, vectorization_mode="vector_entry_point", scenario=sc
        )
    _, info = env.reset(seed=1)
    assert info["ignition_plan"] == "fallback"
    assert info["ignition_time_s"] == 0.0
    _, vinfo = venv.reset(seed=1)
    assert list(vinfo["ignition_plan"]) == ["fallback"] * 3
    assert vinfo["_ignition_plan"].all()
    _, info = gym.make("AscentEnv-v0").reset(seed=0)
    assert info["ignition_plan"] == "converged"
    preset_vec = gym.make_vec("AscentEnv-v0", num_envs=2, vectorization_mode="vector_entry_point")
    assert list(preset_vec.reset(seed=0)[1]["ignition_plan"]) == ["converged"] * 2


@pytest.mark.parametrize("spec", ["open-loop", "optimal-open-loop"])
def test_playback_policies_refuse_a_scenario_without_a_plan(spec):
    sc = _small_stage("small-stage-refuse")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IgnitionPlanWarning)
        env = gym.make("AscentEnv-v0", scenario=sc)
    with pytest.raises(
        NoIgnitionPlanError, match="'small-stage-refuse' has no ignition plan"
    ) as err:
        build_policy(spec, env.unwrapped.task, batched=False)
    assert "\n" not in str(err.value) and spec in str(err.value)
    with pytest.raises(NoIgnitionPlanError):
        (OpenLoopPolicy if spec == "open-loop" else OptimalPlayback)(env.unwrapped)
    with pytest.raises(NoIgnitionPlanError):
        OpenLoopBurn(sc)


def test_mass_law_is_never_blocked_by_a_missing_plan():
    """The closed-loop guidance builds and flies an episode to its end without a plan."""
    sc = _small_stage("small-stage-mass-law")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IgnitionPlanWarning)
        task = AscentTask.from_options(scenario=sc, dispersions=False)
    policy = MassLawGuidance(task)
    rng = np.random.default_rng(0)
    episode = task.begin(task.start(rng))
    assert task.reset_info(episode)["ignition_plan"] == "fallback"
    policy.reset()
    flight = fly_episode(task, episode, policy, rng, max_steps=2000)
    # Not enough delta-v for orbit: the tanks run dry, well above the ground.
    assert flight.termination == "propellant_exhausted"
    _, end = task.outcome(episode, flight.termination)
    assert end["burn_time_s"] == pytest.approx(sc.vehicle.burn_time_s, rel=1e-6)


def _user_scenario_file(tmp_path, name, vehicle, staging, target):
    sc = Scenario(
        name=name,
        description="user scenario (test)",
        body=EARTH,
        vehicle=vehicle,
        initial_state=staging,
        target=target,
        dispersions=SCENARIOS["falcon9-leo200"].dispersions,
    )
    path = tmp_path / f"{name}.toml"
    path.write_text(dumps_scenario(sc))
    return sc, str(path)


@pytest.mark.slow
def test_mass_law_flies_a_fallback_scenario_to_the_target(tmp_path):
    """A T/W 0.32 cryogenic stage: no constant-rate plan, but the mass-law gets there.

    Measured (scipy least_squares over t0, pitch and rate from five starts): the constant-rate
    attitude's burnout misses by at least 14 km in radius and 224 m/s in radial speed, so no
    plan exists and it falls back; the mass-law, from the staging state, ends 3.5 m / 1.2 m off
    (experiments/benchmarks/user_scenarios.py).
    """
    _, path = _user_scenario_file(
        tmp_path,
        "cryo-250x250-test",
        Vehicle(
            name="cryogenic stage",
            gross_mass_kg=35000.0,
            dry_mass_kg=7000.0,
            engine=Engine.from_specific_impulse(thrust_n=110e3, specific_impulse_s=460.0),
        ),
        InitialState(altitude_m=150e3, speed_m_s=4800.0, flight_path_angle_rad=math.radians(10)),
        TargetOrbit(periapsis_altitude_m=250e3, apoapsis_altitude_m=250e3),
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        steps = trace_episode("mass-law", Suite(path, episodes=1, dispersions=False), 0)
    assert sum(issubclass(w.category, IgnitionPlanWarning) for w in caught) == 1
    assert steps[0]["ignition_plan"] == "fallback"
    end = steps[-1]
    assert end["termination"] == "cutoff"
    assert abs(end["periapsis_error_m"]) < 100.0 and abs(end["apoapsis_error_m"]) < 100.0
