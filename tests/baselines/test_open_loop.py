import math

import numpy as np
import pytest

from ascent_gym.baselines.open_loop import OpenLoopBurn
from ascent_gym.envs.physics.dynamics import EVENT_CUTOFF, propagate_planar
from ascent_gym.envs.physics.orbits import planar_orbit
from ascent_gym.envs.task.ignition import draw_episode_start
from ascent_gym.envs.task.scenarios import SCENARIOS

ASCENT = ("falcon9-leo200", "falcon9-200x400", "centaur-leo185", "sivb-parking185")


def _fly(scenario, start, steering):
    s, t = start.state, 0.0
    dt = scenario.control_interval_s
    while True:
        pitch = steering.pitch_rad(t, s.downrange_rad, s.horizontal_speed_m_s / s.radius_m, dt)
        pitch += start.pointing_error_rad
        res = propagate_planar(
            s,
            dt,
            thrust_n=start.thrust_n,
            mass_flow_kg_s=start.mass_flow_kg_s,
            dry_mass_kg=scenario.vehicle.dry_mass_kg,
            cos_pitch=math.cos(pitch),
            sin_pitch=math.sin(pitch),
            mu_m3_s2=scenario.body.mu_m3_s2,
            cutoff=scenario.cutoff_rule,
        )
        s, t = res.state, t + res.elapsed_s
        if res.event:
            return s, t, res.event


@pytest.mark.parametrize("name", ASCENT)
def test_planar_playback_reproduces_the_3d_plan(name):
    """The planar core flying the plan inserts where the 3-D targeter said it would."""
    sc = SCENARIOS[name]
    steering = OpenLoopBurn(sc)
    s, t, event = _fly(sc, draw_episode_start(sc), steering)
    assert event == EVENT_CUTOFF
    assert t == pytest.approx(steering.plan.burn_time_s, abs=0.05)
    rp, ra, _ = planar_orbit(
        s.radius_m, s.radial_speed_m_s, s.horizontal_speed_m_s, sc.body.mu_m3_s2
    )
    assert abs(rp - sc.target.periapsis_radius_m(sc.body)) < 50.0
    assert abs(ra - sc.target.apoapsis_radius_m(sc.body)) < 50.0


def test_dispersions_degrade_the_open_loop_burn():
    """Open loop cannot correct a dispersed start: errors grow by orders of magnitude."""
    sc = SCENARIOS["falcon9-leo200"]
    steering = OpenLoopBurn(sc)
    errors = []
    for seed in range(8):
        s, _, _ = _fly(sc, draw_episode_start(sc, np.random.default_rng(seed)), steering)
        rp, _, _ = planar_orbit(
            s.radius_m, s.radial_speed_m_s, s.horizontal_speed_m_s, sc.body.mu_m3_s2
        )
        errors.append(abs(rp - sc.target.periapsis_radius_m(sc.body)))
    assert np.median(errors) > 1e3
