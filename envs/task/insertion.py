"""Insertion accuracy: the achieved orbit of a state against the target, one definition for all.

The insertion error is the RMS of the periapsis and apoapsis height errors,
``sqrt((dh_p^2 + dh_a^2) / 2)``, reported in km; the environment's ``info``, its reward and the
evaluation metrics all use these functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ascent_gym.envs.physics.orbits import planar_orbit
from ascent_gym.envs.physics.units import M_PER_KM
from ascent_gym.envs.task.scenarios import Scenario


@dataclass(frozen=True)
class Insertion:
    """The achieved orbit of a planar state and its errors against the target (SI units)."""

    periapsis_altitude_m: float
    apoapsis_altitude_m: float
    eccentricity: float
    periapsis_error_m: float
    apoapsis_error_m: float

    @property
    def insertion_error_km(self) -> float:
        """RMS of the two height errors, km."""
        return math.sqrt(0.5 * (self.periapsis_error_m**2 + self.apoapsis_error_m**2)) / M_PER_KM


def insertion(
    scenario: Scenario, radius_m: float, radial_speed_m_s: float, horizontal_speed_m_s: float
) -> Insertion:
    """Achieved orbit and height errors of a planar state.

    An open (escape) trajectory has an infinite apoapsis, apoapsis error and insertion error.
    The presets cannot reach escape speed before their cutoff rule ends the burn, but a user
    vehicle with enough delta-v that never meets the rule (e.g. pitched straight up until its
    propellant runs out) can: then these three ``info`` values are ``inf``.
    """
    body, target = scenario.body, scenario.target
    rp, ra, e = planar_orbit(radius_m, radial_speed_m_s, horizontal_speed_m_s, body.mu_m3_s2)
    hp = rp - body.radius_m
    ha = ra - body.radius_m
    return Insertion(
        periapsis_altitude_m=hp,
        apoapsis_altitude_m=ha,
        eccentricity=e,
        periapsis_error_m=hp - target.periapsis_altitude_m,
        apoapsis_error_m=ha - target.apoapsis_altitude_m,
    )
