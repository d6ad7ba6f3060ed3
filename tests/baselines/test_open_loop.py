import numpy as np
import pytest

from ascent_gym.baselines.open_loop import OpenLoopBurn
from ascent_gym.envs.physics.orbits import planar_orbit
from ascent_gym.envs.task.flight import fly_episode
from ascent_gym.envs.task.task import AscentTask

ASCENT = ("falcon9-leo200", "falcon9-200x400", "centaur-leo185", "sivb-parking185")


def _fly(task, rng):
    """The steering law on the true state, flown by the one episode loop: the final state.

    The law is the planned burn in physical units (no observations): what the planar core
    does with the 3-D targeter's plan. The task adds the episode's pointing error.
    """
    steering = OpenLoopBurn(task.scenario)
    episode = task.begin(task.start(rng))
    dt, limit = task.control_interval_s, task.config.pitch_limit_rad

    def law(obs):
        s = episode.state
        rate = s.horizontal_speed_m_s / s.radius_m
        return np.array([steering.pitch_rad(episode.time_s, s.downrange_rad, rate, dt) / limit])

    flight = fly_episode(task, episode, law, rng)
    return episode, flight.termination, steering


def _misses_m(task, s):
    body = task.scenario.body
    rp, ra, _ = planar_orbit(s.radius_m, s.radial_speed_m_s, s.horizontal_speed_m_s, body.mu_m3_s2)
    target = task.scenario.target
    return rp - target.periapsis_radius_m(body), ra - target.apoapsis_radius_m(body)


@pytest.mark.parametrize("name", ASCENT)
def test_planar_playback_reproduces_the_3d_plan(name):
    """The planar core flying the plan inserts where the 3-D targeter said it would."""
    task = AscentTask.from_options(scenario=name, dispersions=False)
    episode, termination, steering = _fly(task, np.random.default_rng(0))
    assert termination == "cutoff"
    assert episode.time_s == pytest.approx(steering.plan.burn_time_s, abs=0.05)
    periapsis_miss, apoapsis_miss = _misses_m(task, episode.state)
    assert abs(periapsis_miss) < 50.0
    assert abs(apoapsis_miss) < 50.0


def test_dispersions_degrade_the_open_loop_burn():
    """Open loop cannot correct a dispersed start: errors grow by orders of magnitude."""
    task = AscentTask.from_options(scenario="falcon9-leo200")
    errors = []
    for seed in range(8):
        episode, _, _ = _fly(task, np.random.default_rng(seed))
        errors.append(abs(_misses_m(task, episode.state)[0]))
    assert np.median(errors) > 1e3
