"""Insertion accuracy in 3-D: the achieved orbit's heights and plane against the target's.

The plane of a state is its angular momentum direction ``n = h / |h|``; the target's is
``n_T = (sin O sin i, -cos O sin i, cos i)`` (inclination ``i``, ascending node ``O``). The
**wedge angle** between them, ``atan2(|n x n_T|, n . n_T)``, is the plane error (well
conditioned at any angle, unlike ``acos``). The 3-D insertion error puts the plane error in
length units at the target's periapsis radius ``r_T`` and combines it with the planar RMS of
the height errors::

    err = sqrt((dh_p^2 + dh_a^2) / 2 + (r_T * wedge)^2)

so one kilometre of height RMS weighs as one kilometre of cross-track displacement of the orbit
at insertion (``r_T * wedge``; 0.01 deg is 1.15 km at r_T = 6578 km). An insertion is a
**success** when both height errors are within :data:`SUCCESS_HEIGHT_M` and the wedge within
:data:`SUCCESS_WEDGE_RAD`: bounds of the same size, so neither part is free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ascent_gym.envs.physics.units import M_PER_KM
from ascent_gym.envs.task.insertion import Insertion, insertion
from ascent_gym.envs.task.scenarios import Scenario, target_node_rad, target_plane_normal

#: Largest periapsis and apoapsis height error of a successful insertion, m.
SUCCESS_HEIGHT_M = 1e3
#: Largest wedge angle of a successful insertion, rad (0.01 deg: ~1.1 km at LEO radius).
SUCCESS_WEDGE_RAD = math.radians(0.01)


def wrap_angle(angle_rad: float) -> float:
    """``angle_rad`` wrapped to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def plane_of(hx: float, hy: float, hz: float) -> tuple[float, float]:
    """Inclination in [0, pi] and ascending node in [0, 2 pi) of the angular momentum ``h``.

    The node is ``atan2(h_x, -h_y)``; for an equatorial orbit (``h_x = h_y = 0``) it is 0.
    """
    h = math.sqrt(hx * hx + hy * hy + hz * hz)
    inclination = math.acos(max(-1.0, min(1.0, hz / h)))
    node = math.atan2(hx, -hy) % (2.0 * math.pi) if hx or hy else 0.0
    return inclination, node


def wedge_angle(hx: float, hy: float, hz: float, normal: tuple[float, float, float]) -> float:
    """Angle between the plane of angular momentum ``h`` and the plane of unit ``normal``."""
    nx, ny, nz = normal
    cx = hy * nz - hz * ny
    cy = hz * nx - hx * nz
    cz = hx * ny - hy * nx
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), hx * nx + hy * ny + hz * nz)


@dataclass(frozen=True)
class Insertion3D:
    """The achieved orbit of a 3-D state and its errors against the target (SI units)."""

    heights: Insertion
    inclination_rad: float
    raan_rad: float
    inclination_error_rad: float
    raan_error_rad: float
    wedge_rad: float
    target_radius_m: float

    @property
    def height_error_km(self) -> float:
        """RMS of the two height errors, km (the planar task's insertion error)."""
        return self.heights.insertion_error_km

    @property
    def plane_error_km(self) -> float:
        """The wedge as a length at the target's periapsis radius, km."""
        return self.target_radius_m * self.wedge_rad / M_PER_KM

    @property
    def insertion_error_km(self) -> float:
        """The combined error of the module docstring, km."""
        return math.hypot(self.height_error_km, self.plane_error_km)

    @property
    def success(self) -> bool:
        """Both heights within :data:`SUCCESS_HEIGHT_M`, the wedge within the wedge bound."""
        h = self.heights
        return (
            abs(h.periapsis_error_m) <= SUCCESS_HEIGHT_M
            and abs(h.apoapsis_error_m) <= SUCCESS_HEIGHT_M
            and self.wedge_rad <= SUCCESS_WEDGE_RAD
        )


def insertion_3d(scenario: Scenario, state: tuple[float, ...]) -> Insertion3D:
    """Achieved orbit, height and plane errors of a Cartesian state ``(x, y, z, vx, vy, vz, ...)``.

    An open (escape) trajectory has infinite apoapsis and insertion errors, as in the planar
    :func:`~ascent_gym.envs.task.insertion.insertion`.
    """
    x, y, z, vx, vy, vz = state[:6]
    hx = y * vz - z * vy
    hy = z * vx - x * vz
    hz = x * vy - y * vx
    r = math.sqrt(x * x + y * y + z * z)
    heights = insertion(
        scenario, r, (x * vx + y * vy + z * vz) / r, math.sqrt(hx * hx + hy * hy + hz * hz) / r
    )
    target = scenario.target
    inclination, node = plane_of(hx, hy, hz)
    return Insertion3D(
        heights=heights,
        inclination_rad=inclination,
        raan_rad=node,
        inclination_error_rad=inclination - target.inclination_rad,
        raan_error_rad=wrap_angle(node - target_node_rad(target)),
        wedge_rad=wedge_angle(hx, hy, hz, target_plane_normal(target)),
        target_radius_m=target.periapsis_radius_m(scenario.body),
    )
