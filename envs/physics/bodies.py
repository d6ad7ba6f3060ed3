"""Central bodies: spherical, non-rotating, point-mass gravity."""

from __future__ import annotations

from dataclasses import dataclass

from ascent_gym.envs.physics.validation import require_range


@dataclass(frozen=True)
class Body:
    """A spherical central body.

    Parameters
    ----------
    name : str
        Lower-case identifier used in scenario files (``"earth"``, ``"moon"``).
    mu_m3_s2 : float
        Standard gravitational parameter GM, m^3/s^2.
    radius_m : float
        Mean radius, m; altitudes are measured from it.
    """

    name: str
    mu_m3_s2: float
    radius_m: float

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Body.name must be a non-empty string, got {self.name!r}")
        require_range("Body", "mu_m3_s2", self.mu_m3_s2, 0.0, low_inclusive=False)
        require_range("Body", "radius_m", self.radius_m, 0.0, low_inclusive=False)

    @property
    def surface_gravity_m_s2(self) -> float:
        """Gravitational acceleration at the mean radius, m/s^2."""
        return self.mu_m3_s2 / self.radius_m**2


# GM: IERS Conventions (2010), Table 1.1, GM_earth = 3.986004418e14 m^3/s^2 (also WGS 84).
# Radius: IUGG mean radius R1 = 6371.0088 km, rounded to 6371 km as the mass-law document uses.
EARTH = Body(name="earth", mu_m3_s2=3.986004418e14, radius_m=6.371e6)

# GM: JPL DE421 lunar GM = 4902.800066 km^3/s^2 (Folkner et al. 2008), rounded to 4.9028e12.
# Radius: IAU WG on Cartographic Coordinates and Rotational Elements (Archinal et al. 2011),
# mean lunar radius 1737.4 km.
MOON = Body(name="moon", mu_m3_s2=4.9028e12, radius_m=1.7374e6)

BODIES: dict[str, Body] = {body.name: body for body in (EARTH, MOON)}


def get_body(name: str) -> Body:
    """Return the preset body called ``name``.

    Raises
    ------
    ValueError
        If no such body exists; the message lists the known ones.
    """
    try:
        return BODIES[name]
    except KeyError:
        raise ValueError(f"unknown body {name!r}; known bodies: {sorted(BODIES)}") from None
