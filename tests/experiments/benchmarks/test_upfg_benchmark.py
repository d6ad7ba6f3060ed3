"""The UPFG benchmark: stress files hold the physics they claim; UPFG flies its vehicles."""

import warnings

import pytest

from ascent_gym.envs.physics.vehicles import STANDARD_GRAVITY_M_S2
from ascent_gym.envs.task.ignition import is_ascent, plan_ignition
from ascent_gym.envs.task.scenario_files import dumps_scenario, load_scenario
from ascent_gym.envs.task.scenarios import SCENARIOS
from ascent_gym.experiments.benchmarks import upfg as bench


def _stress(stem):
    return load_scenario(bench.stress_path(stem))


def _plan(scenario):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a fallback plan warns; the tests check its status
        return plan_ignition(scenario)


def test_every_stress_file_is_committed_and_equals_its_builder():
    built = {s.name: s for s in bench.stress_scenarios()}
    assert set(built) == set(bench.STRESS)
    for stem in bench.STRESS:
        text = bench.stress_path(stem).read_text(encoding="utf-8")
        assert text == dumps_scenario(built[stem])
        assert _stress(stem) == built[stem]
        assert is_ascent(built[stem])


@pytest.mark.slow  # plans the ignition of a 640 s burn (1.5 s)
def test_the_low_thrust_case_has_t_over_w_012_at_ignition():
    scenario = _stress("upfg-tw012")
    tw = scenario.vehicle.thrust_to_weight(STANDARD_GRAVITY_M_S2)
    assert 0.11 < tw < 0.13
    assert _plan(scenario).burn_time_s > 600.0  # low thrust: a long burn


@pytest.mark.parametrize("stem", ["upfg-short-burn", "upfg-short-burn-fallback"])
def test_the_short_cases_burn_10_to_20_s(stem):
    scenario = _stress(stem)
    plan = _plan(scenario)
    assert 10.0 < plan.burn_time_s < 20.0
    assert plan.burn_time_s < 0.5 * scenario.vehicle.burn_time_s  # a final stage, not a full burn


def test_the_short_burn_plan_converges_and_the_other_falls_back():
    assert _plan(_stress("upfg-short-burn")).converged
    assert not _plan(_stress("upfg-short-burn-fallback")).converged


def test_the_lofted_handoff_starts_above_the_target_and_climbing():
    scenario = _stress("upfg-lofted-handoff")
    start, target = scenario.initial_state, scenario.target
    assert start.altitude_m > target.apoapsis_altitude_m + 50e3
    assert start.flight_path_angle_rad > 0.0
    # below the circular speed at the target: it must gain speed while it comes down
    assert start.speed_m_s < target.periapsis_speed_m_s(scenario.body)


def test_the_long_case_burns_over_900_s():
    assert _plan(_stress("upfg-long-burn")).burn_time_s > 900.0


def test_the_own_vehicles_differ_strongly():
    vehicles = bench.own_vehicles()
    assert len(vehicles) >= 5 and bench.LOFTED in {s.name for s in vehicles}
    tw = [s.vehicle.thrust_to_weight(STANDARD_GRAVITY_M_S2) for s in vehicles]
    assert min(tw) < 0.25 and max(tw) > 1.45
    assert any(s.target.apoapsis_altitude_m > s.target.periapsis_altitude_m for s in vehicles)
    assert any(s.target.apoapsis_altitude_m == s.target.periapsis_altitude_m for s in vehicles)
    staging = [s.initial_state.altitude_m for s in vehicles]
    assert min(staging) < 80e3 and max(staging) > 180e3
    assert all(s.name not in SCENARIOS for s in vehicles)


def _fly_own(name, tmp_path):
    scenario = next(s for s in bench.own_vehicles() if s.name == name)
    path = tmp_path / f"{name}.toml"
    path.write_text(dumps_scenario(scenario), encoding="utf-8")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return bench.fly_nominal(str(path), "upfg")


def _assert_inserted(flight, tolerance_m):
    assert flight.error == ""
    record = flight.record
    assert record["termination"] == "cutoff"
    assert abs(record["periapsis_error_km"]) * 1e3 < tolerance_m
    assert abs(record["apoapsis_error_km"]) * 1e3 < tolerance_m


def test_upfg_inserts_the_short_high_thrust_vehicle_within_10_m(tmp_path):
    flight = _fly_own("punchy-elliptic", tmp_path)
    _assert_inserted(flight, 10.0)
    assert flight.counters["update_count"] > 100  # 1 Hz over a ~171 s burn
    assert flight.counters["unconverged_updates"] == 0
    assert len(flight.pitch_rad) == len(flight.times_s) > 100


@pytest.mark.slow
@pytest.mark.parametrize("name", [s.name for s in bench.own_vehicles()])
def test_upfg_inserts_every_own_vehicle_within_10_m(name, tmp_path):
    _assert_inserted(_fly_own(name, tmp_path), 10.0)


def test_the_tables_say_error_for_a_flight_that_raised():
    scenario = SCENARIOS["sivb-parking185"]
    failed = bench.Flight(error="RuntimeError: x")
    case = bench.Case(
        "x", "x", scenario, "fallback", 18.0, {"upfg": failed, "mass-law": failed}, None, 1.0, 1.0
    )
    assert "| error | error |" in bench.nominal_table([case])
    assert "| x | error |" in bench.convergence_table([case])


@pytest.mark.slow
def test_upfg_converges_on_the_t_over_w_012_stage():
    """The low-thrust trap: t_go hardly depends on the direction there, so a t_go-only test
    stops early and the direction bias builds until the burn runs out. Converging on the
    direction too, UPFG inserts within 15 m (measured +4.8 / +14.6 m; most updates still use
    all ten passes, which the benchmark's convergence table reports)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        flight = bench.fly_nominal(str(bench.stress_path("upfg-tw012")), "upfg")
    _assert_inserted(flight, 15.0)
    assert flight.counters["update_count"] > 500  # 1 Hz over the ~610 s burn
