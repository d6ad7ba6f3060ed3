"""Every ascent preset is flyable with a sensible propellant margin (the mass-law, nominal)."""

import math

import pytest

from ascent_gym.envs.task.scenarios import SCENARIOS
from ascent_gym.experiments.evaluation.flights import trace_episode
from ascent_gym.experiments.evaluation.suite import Suite

# Propellant left when the nominal mass-law guidance (not optimal, so a lower bound on the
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
    steps = trace_episode("mass-law", Suite(name, episodes=1, dispersions=False), 0)
    start, end = steps[0], steps[-1]
    assert end["termination"] == "cutoff"
    # within a few hundred metres of the target orbit (the nominal mass-law: 5 m to 180 m)
    assert end["insertion_error_km"] < 0.3
    margin = 1 - end["propellant_used_kg"] / sc.vehicle.propellant_mass_kg
    assert MIN_MARGIN[name] <= margin < MIN_MARGIN[name] + 0.15
    # Rocket equation bound: the burn cannot deliver more than c_e ln(m0/m1) of speed change.
    c_e = sc.vehicle.engine.exhaust_velocity_m_s
    dv_bound = c_e * math.log(start["mass_kg"] / end["mass_kg"])
    dv = math.hypot(
        end["radial_speed_m_s"] - start["radial_speed_m_s"],
        end["horizontal_speed_m_s"] - start["horizontal_speed_m_s"],
    )
    assert dv < dv_bound
