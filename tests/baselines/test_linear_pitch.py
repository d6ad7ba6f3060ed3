import dataclasses
import math

import pytest

from ascent_gym.baselines.linear_pitch import (
    LinearPitchProgram,
    fly_pitch_program,
    target_linear_pitch,
)
from ascent_gym.envs.physics.orbits import planar_orbit
from ascent_gym.envs.task.scenarios import SCENARIOS, InitialState

# Propellant left when the targeted linear pitch program (not optimal, so a lower bound on the
# margin) reaches the target: the "sensible margin" each ascent preset was sized for.
MIN_MARGIN = {
    "falcon9-leo200": 0.04,
    "falcon9-200x400": 0.04,
    "centaur-leo185": 0.15,
    "sivb-parking185": 0.60,
}


@pytest.mark.parametrize("name", sorted(MIN_MARGIN))
def test_every_ascent_preset_reaches_its_orbit_with_margin(name):
    sc = SCENARIOS[name]
    program = target_linear_pitch(sc)
    flight = fly_pitch_program(sc, program)
    assert flight.termination == "cutoff"
    s = flight.final_state
    rp, ra, _ = planar_orbit(
        s.radius_m, s.radial_speed_m_s, s.horizontal_speed_m_s, sc.body.mu_m3_s2
    )
    assert abs(rp - sc.target.periapsis_radius_m(sc.body)) < 2.0
    assert abs(ra - sc.target.apoapsis_radius_m(sc.body)) < 20.0
    used = sc.vehicle.gross_mass_kg - s.mass_kg
    margin = 1 - used / sc.vehicle.propellant_mass_kg
    assert MIN_MARGIN[name] <= margin < MIN_MARGIN[name] + 0.15
    # Rocket equation bound: the burn cannot deliver more than c_e ln(m0/m1) of speed change.
    c_e = sc.vehicle.engine.exhaust_velocity_m_s
    dv_bound = c_e * math.log(sc.vehicle.gross_mass_kg / s.mass_kg)
    start = sc.initial_planar_state()
    assert (
        math.hypot(
            s.radial_speed_m_s - start.radial_speed_m_s,
            s.horizontal_speed_m_s - start.horizontal_speed_m_s,
        )
        < dv_bound
    )


def test_slow_centaur_staging_cannot_reach_orbit():
    sc = dataclasses.replace(
        SCENARIOS["centaur-leo185"], initial_state=InitialState(150e3, 4400.0, math.radians(10.0))
    )
    with pytest.raises(RuntimeError, match="did not converge"):
        target_linear_pitch(sc)


def test_flight_records_and_ends_on_reentry():
    sc = SCENARIOS["falcon9-leo200"]
    flight = fly_pitch_program(sc, LinearPitchProgram(math.radians(-30.0), 0.0), record=True)
    assert flight.termination == "reentry"
    assert flight.final_state.radius_m < sc.body.radius_m
    times = [t for t, _, _ in flight.samples]
    assert times == sorted(times)
    assert times[0] == 0.0 and times[-1] == flight.burn_time_s
