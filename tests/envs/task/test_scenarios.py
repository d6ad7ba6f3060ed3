import dataclasses
import math

import numpy as np
import pytest

from ascent_gym.envs.physics.bodies import EARTH, MOON, get_body
from ascent_gym.envs.physics.orbits import flight_path_angle, kepler_propagate, state_to_elements
from ascent_gym.envs.physics.vehicles import STANDARD_GRAVITY_M_S2, Engine, Vehicle
from ascent_gym.envs.task.scenarios import (
    DEFAULT_SCENARIO,
    SCENARIOS,
    InitialState,
    Scenario,
    TargetOrbit,
    scenario_from_name,
)

F9 = SCENARIOS["falcon9-leo200"]


def test_body_constants_and_lookup():
    assert EARTH.mu_m3_s2 == 3.986004418e14
    assert EARTH.radius_m == 6.371e6
    assert MOON.mu_m3_s2 == 4.9028e12
    assert MOON.radius_m == 1.7374e6
    assert EARTH.surface_gravity_m_s2 == pytest.approx(9.82, abs=0.01)
    assert get_body("moon") is MOON
    with pytest.raises(ValueError, match="known bodies"):
        get_body("mars")


def test_engine_derived_values():
    e = Engine.from_specific_impulse(981e3, 348.0)
    assert e.exhaust_velocity_m_s == pytest.approx(348.0 * STANDARD_GRAVITY_M_S2, rel=1e-15)
    assert e.mass_flow_kg_s == pytest.approx(981e3 / (348.0 * 9.80665), rel=1e-15)
    assert e.specific_impulse_s == pytest.approx(348.0, rel=1e-15)


def test_vehicle_rocket_equation_and_burn_time():
    v = F9.vehicle
    assert v.propellant_mass_kg == 107_500.0
    assert v.ideal_delta_v_m_s == pytest.approx(
        v.engine.exhaust_velocity_m_s * math.log(123_500 / 16_000), rel=1e-15
    )
    assert v.burn_time_s == pytest.approx(107_500 / v.engine.mass_flow_kg_s, rel=1e-15)


@pytest.mark.parametrize(
    ("factory", "field"),
    [
        (lambda: Engine(-1.0, 3000.0), "thrust_n"),
        (lambda: Engine(1e5, float("nan")), "exhaust_velocity_m_s"),
        (lambda: Vehicle("v", -5.0, 1.0, Engine(1e5, 3000.0)), "gross_mass_kg"),
        (lambda: Vehicle("v", 1000.0, 2000.0, Engine(1e5, 3000.0)), "dry_mass_kg"),
        (lambda: Vehicle("v", 1000.0, 1000.0, Engine(1e5, 3000.0)), "dry_mass_kg"),
        (lambda: TargetOrbit(-10e3, 200e3), "periapsis_altitude_m"),
        (lambda: TargetOrbit(300e3, 200e3), "apoapsis_altitude_m"),
        (lambda: TargetOrbit(200e3, 200e3, inclination_rad=4.0), "inclination_rad"),
        (lambda: InitialState(80e3, 2300.0, 2.0), "flight_path_angle_rad"),
        (lambda: InitialState(float("inf"), 2300.0, 0.1), "altitude_m"),
        (lambda: dataclasses.replace(F9, control_interval_s=0.0), "control_interval_s"),
        (lambda: dataclasses.replace(F9, cutoff="velocity"), "cutoff"),
        (lambda: dataclasses.replace(F9, body="earth"), "body"),
    ],
)
def test_bad_values_name_field_value_and_range(factory, field):
    with pytest.raises(ValueError, match=field) as err:
        factory()
    message = str(err.value)
    assert "range" in message or "one of" in message or "must be" in message


def test_range_message_states_value_and_bounds():
    with pytest.raises(ValueError) as err:
        Vehicle("v", 1000.0, 2000.0, Engine(1e5, 3000.0))
    assert "2000.0" in str(err.value)
    assert "(0, 1000)" in str(err.value)


def test_presets_have_sources_and_names():
    assert DEFAULT_SCENARIO in SCENARIOS
    assert {
        "falcon9-leo200",
        "falcon9-200x400",
        "centaur-leo185",
        "sivb-parking185",
        "loi-tmx66180",
    } <= set(SCENARIOS)
    for name, sc in SCENARIOS.items():
        assert sc.name == name
        assert sc.description
    with pytest.raises(ValueError, match="presets"):
        scenario_from_name("nope")


def test_falcon9_staging_state_matches_stated_figures():
    s = F9.initial_planar_state()
    assert s.radius_m - EARTH.radius_m == 80e3
    assert math.hypot(s.radial_speed_m_s, s.horizontal_speed_m_s) == pytest.approx(2300.0)
    assert math.degrees(math.atan2(s.radial_speed_m_s, s.horizontal_speed_m_s)) == pytest.approx(25)
    assert SCENARIOS["falcon9-200x400"].target.apoapsis_altitude_m == 400e3


def test_initial_state_planar_and_cartesian_agree():
    for sc in SCENARIOS.values():
        p = sc.initial_planar_state()
        c = sc.initial_cartesian_state()
        r = np.array(c[:3])
        v = np.array(c[3:6])
        assert np.linalg.norm(r) == pytest.approx(p.radius_m, rel=1e-14)
        assert r @ v / np.linalg.norm(r) == pytest.approx(p.radial_speed_m_s, rel=1e-12, abs=1e-9)
        h = np.linalg.norm(np.cross(r, v))
        assert h / np.linalg.norm(r) == pytest.approx(p.horizontal_speed_m_s, rel=1e-12)
        el = state_to_elements(r, v, sc.body.mu_m3_s2)
        assert el.inclination_rad == pytest.approx(sc.initial_state.inclination_rad, abs=1e-12)


def test_loi_preset_is_the_documented_approach_hyperbola():
    sc = SCENARIOS["loi-tmx66180"]
    c = sc.initial_cartesian_state()
    r, v = np.array(c[:3]), np.array(c[3:6])
    mu = MOON.mu_m3_s2
    el = state_to_elements(r, v, mu)
    v_inf = math.sqrt(-mu / el.semi_major_axis_m)
    assert v_inf == pytest.approx(834.0, rel=1e-10)
    assert el.periapsis_radius_m == pytest.approx(2428.439e3, rel=1e-10)
    # It crosses r = RCA at +-0.8268 deg flight-path angle, 28.09 s after periapsis (outbound),
    # 1800 s after the coast starts.
    r_end, v_end = kepler_propagate(r, v, 1800.0, mu)
    assert np.linalg.norm(r_end) == pytest.approx(2428.88e3, abs=0.01)
    assert math.degrees(flight_path_angle(r_end, v_end)) == pytest.approx(0.8268, abs=1e-4)
    assert math.degrees(el.inclination_rad) == pytest.approx(88.7, abs=1e-10)
    assert r @ v < 0  # inbound, before periapsis
    # Report: 317.37 kg, c_e 2.84 km/s; engine sized so the propellant lasts the 60 s burn, its
    # ideal delta-v being the speed difference at RCA.
    v_rca = math.sqrt(2 * mu / 2428.88e3 + 834.0**2)
    assert sc.vehicle.ideal_delta_v_m_s == pytest.approx(v_rca - math.sqrt(mu / 2428.88e3))
    assert sc.vehicle.gross_mass_kg == 317.37
    assert sc.vehicle.engine.exhaust_velocity_m_s == 2840.0
    assert sc.vehicle.burn_time_s == pytest.approx(60.0, rel=1e-12)
    # Circular speed at RCA printed by the report: 1.4207 km/s.
    assert sc.target.periapsis_speed_m_s(MOON) == pytest.approx(1420.7, abs=0.1)
    assert sc.target.eccentricity(MOON) == 0.0


def test_cutoff_rule_targets_the_vis_viva_speed():
    sc = SCENARIOS["falcon9-200x400"]
    rp, ra = EARTH.radius_m + 200e3, EARTH.radius_m + 400e3
    a = 0.5 * (rp + ra)
    vp = math.sqrt(EARTH.mu_m3_s2 * (2 / rp - 1 / a))
    assert sc.cutoff_rule.kind == "horizontal_speed"
    assert sc.cutoff_rule.target == pytest.approx(vp, rel=1e-15)
    energy = dataclasses.replace(sc, cutoff="energy").cutoff_rule
    assert energy.target == pytest.approx(-EARTH.mu_m3_s2 / (2 * a), rel=1e-15)
    h = dataclasses.replace(sc, cutoff="angular_momentum").cutoff_rule
    assert h.target == pytest.approx(rp * vp, rel=1e-15)


def test_scenario_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        F9.control_interval_s = 2.0  # type: ignore[misc]


def test_scenario_type_checks():
    with pytest.raises(ValueError, match="vehicle"):
        Scenario("x", "", EARTH, "f9", F9.initial_state, F9.target, F9.dispersions)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="dispersions"):
        dataclasses.replace(F9, dispersions=None)


def test_dispersion_presets_and_validation():
    from ascent_gym.envs.targeting.dispersions import Dispersions

    d = F9.dispersions
    assert np.sqrt(np.diag(d.state_covariance)).tolist() == [100.0, 300.0, 100.0, 1.0, 1.0, 0.5]
    asym = [list(row) for row in d.state_covariance]
    asym[0][1] = 5.0
    with pytest.raises(ValueError, match="not symmetric positive semi-definite"):
        Dispersions(tuple(map(tuple, asym)), 0.01, 0.0, 0.0)
    indefinite = [[0.0] * 6 for _ in range(6)]
    indefinite[0][0], indefinite[1][1], indefinite[0][1], indefinite[1][0] = 1.0, 1.0, 2.0, 2.0
    with pytest.raises(ValueError, match="smallest eigenvalue"):
        Dispersions(tuple(map(tuple, indefinite)), 0.01, 0.0, 0.0)
    with pytest.raises(ValueError, match="6 x 6"):
        Dispersions(((1.0,),), 0.01, 0.0, 0.0)
    with pytest.raises(ValueError, match="thrust_sigma_fraction"):
        dataclasses.replace(d, thrust_sigma_fraction=-0.1)
