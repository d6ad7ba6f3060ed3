"""Two-body orbit elements, anomaly conversions and Kepler propagation.

Pure ``numpy``/``math`` helpers for a point-mass central body. All quantities
are SI: metres, seconds, radians, and the gravitational parameter ``mu`` in
m^3/s^2. Nothing here is specific to a planet; pass the body's ``mu``.

Conventions
-----------
* Orbit size is carried by the semi-latus rectum ``p = h**2 / mu`` rather than
  the semi-major axis, because ``p`` is finite and positive for every
  non-rectilinear conic, so parabolic orbits (``a`` infinite) stay
  representable. ``a`` is derived: ``p / (1 - e**2)``, negative for
  hyperbolae and ``math.inf`` when ``e == 1``.
* Angles returned by :func:`state_to_elements` lie in ``[0, 2*pi)``; the
  inclination lies in ``[0, pi]``. In-plane angles are measured about the
  angular-momentum vector, i.e. in the direction of motion.
* Circular orbits (eccentricity below :data:`CIRCULAR_TOL`): the periapsis is
  undefined, so the argument of periapsis is ``0`` and the true anomaly is the
  argument of latitude (angle from the ascending node to the position).
* Equatorial orbits (``sin(i)`` below :data:`EQUATORIAL_TOL`, prograde
  ``i ~ 0`` or retrograde ``i ~ pi``): the node is undefined, so the RAAN is
  ``0`` (node line along ``+x``) and the argument of periapsis is the angle
  from ``+x`` to the periapsis measured in the direction of motion. For
  prograde orbits this is the usual longitude of periapsis
  ``atan2(e_y, e_x)``; for retrograde orbits it is ``atan2(-e_y, e_x)``.
  This is exactly what :func:`elements_to_state` needs with ``raan = 0`` to
  reproduce the state.
* Circular equatorial orbits: RAAN ``0``, argument of periapsis ``0`` and the
  true anomaly is the true longitude (from ``+x``, in the direction of motion).
* The eccentricity is always the computed value, even below
  :data:`CIRCULAR_TOL`; only the undefined angles are replaced, so the state
  round trip error from the circular convention is ``O(CIRCULAR_TOL)``.
* Rectilinear states (``|r x v| <= RECTILINEAR_TOL * |r| * |v|``, including
  zero velocity), zero radius and non-finite inputs raise ``ValueError`` in
  :func:`state_to_elements`.
* Mean anomaly: ``M = E - e sin E`` (elliptic, wrapped to ``[0, 2*pi)``),
  ``M = e sinh H - H`` (hyperbolic, signed, negative before periapsis) and
  Barker's ``M = D + D**3 / 3`` with ``D = tan(nu / 2)`` (parabolic, signed).
  The matching mean motions are ``sqrt(mu / |a|**3)`` and, for the parabola,
  ``2 * sqrt(mu / p**3)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, overload

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import ArrayLike, NDArray

__all__ = [
    "CIRCULAR_TOL",
    "EQUATORIAL_TOL",
    "RECTILINEAR_TOL",
    "ClassicalElements",
    "circular_speed",
    "elements_to_state",
    "flight_path_angle",
    "kepler_propagate",
    "mean_anomaly_from_true",
    "periapsis_speed",
    "period",
    "planar_orbit",
    "specific_energy",
    "state_to_elements",
    "time_since_periapsis",
    "true_anomaly_from_mean",
    "vis_viva_speed",
]

CIRCULAR_TOL = 1e-11
"""Eccentricity below which an orbit is treated as circular."""

EQUATORIAL_TOL = 1e-11
"""``sin(inclination)`` below which an orbit is treated as equatorial."""

RECTILINEAR_TOL = 1e-10
"""``|r x v| / (|r| |v|)`` at or below which a state is rectilinear."""

_TWO_PI = 2.0 * math.pi
_EPS = float(np.finfo(float).eps)
_MAX_ITERATIONS = 200
# sinh/cosh overflow a float64 just above 710; Stumpff arguments beyond this
# belong to hyperbolic Newton iterates far past any reachable root.
_MAX_HYPERBOLIC_ARG = 700.0
# Below this |z| the closed-form Stumpff functions cancel badly; the series
# converges to full precision within _STUMPFF_TERMS terms for |z| <= 4.
_STUMPFF_SERIES_LIMIT = 4.0
_STUMPFF_TERMS = 14
# Eccentricity from which kepler_propagate works from periapsis (see its Notes).
_PERIAPSIS_ROUTE_ECCENTRICITY = 0.5
_C2_COEFFICIENTS = tuple(1.0 / math.factorial(2 * k + 2) for k in range(_STUMPFF_TERMS, -1, -1))
_C3_COEFFICIENTS = tuple(1.0 / math.factorial(2 * k + 3) for k in range(_STUMPFF_TERMS, -1, -1))


@dataclass(frozen=True)
class ClassicalElements:
    """Classical (Keplerian) orbital elements of a two-body orbit.

    The semi-latus rectum is the primary size parameter instead of the
    semi-major axis: it is finite and positive for every non-rectilinear conic,
    so parabolic orbits (``e == 1``, infinite ``a``) are representable.

    Parameters
    ----------
    semi_latus_rectum_m : float
        Semi-latus rectum ``p = h**2 / mu`` in metres, finite and ``> 0``.
    eccentricity : float
        Eccentricity, finite and ``>= 0``.
    inclination_rad : float
        Inclination in radians (``[0, pi]`` when produced by
        :func:`state_to_elements`).
    raan_rad : float
        Right ascension of the ascending node in radians.
    argument_of_periapsis_rad : float
        Argument of periapsis in radians.
    true_anomaly_rad : float
        True anomaly in radians.

    Raises
    ------
    ValueError
        If a field is not finite, ``p <= 0`` or ``e < 0``.

    Notes
    -----
    See the module docstring for the conventions used for circular and
    equatorial orbits.
    """

    semi_latus_rectum_m: float
    eccentricity: float
    inclination_rad: float
    raan_rad: float
    argument_of_periapsis_rad: float
    true_anomaly_rad: float

    def __post_init__(self) -> None:
        values = (
            self.semi_latus_rectum_m,
            self.eccentricity,
            self.inclination_rad,
            self.raan_rad,
            self.argument_of_periapsis_rad,
            self.true_anomaly_rad,
        )
        if not all(math.isfinite(value) for value in values):
            raise ValueError(f"orbital elements must be finite, got {self}")
        if self.semi_latus_rectum_m <= 0.0:
            raise ValueError(f"semi-latus rectum must be > 0, got {self.semi_latus_rectum_m!r}")
        if self.eccentricity < 0.0:
            raise ValueError(f"eccentricity must be >= 0, got {self.eccentricity!r}")

    @property
    def semi_major_axis_m(self) -> float:
        """Semi-major axis ``p / (1 - e**2)`` in metres.

        Negative for hyperbolic orbits and ``math.inf`` for parabolic ones
        (``e == 1`` exactly).
        """
        if self.eccentricity == 1.0:
            return math.inf
        return self.semi_latus_rectum_m / (1.0 - self.eccentricity**2)

    @property
    def periapsis_radius_m(self) -> float:
        """Periapsis radius ``p / (1 + e)`` in metres."""
        return self.semi_latus_rectum_m / (1.0 + self.eccentricity)

    @property
    def apoapsis_radius_m(self) -> float:
        """Apoapsis radius ``p / (1 - e)`` in metres, ``math.inf`` if ``e >= 1``."""
        if self.eccentricity >= 1.0:
            return math.inf
        return self.semi_latus_rectum_m / (1.0 - self.eccentricity)


def _check_mu(mu_m3_s2: float) -> float:
    mu = float(mu_m3_s2)
    if not (math.isfinite(mu) and mu > 0.0):
        raise ValueError(f"gravitational parameter must be finite and > 0, got {mu_m3_s2!r}")
    return mu


def _check_vector(value: ArrayLike, name: str) -> NDArray[np.float64]:
    vector = np.array(value, dtype=float)
    if vector.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got shape {vector.shape}")
    if not np.all(np.isfinite(vector)):
        raise ValueError(f"{name} must be finite, got {vector}")
    return vector


def _check_radius(radius_m: float) -> float:
    radius = float(radius_m)
    if not (math.isfinite(radius) and radius > 0.0):
        raise ValueError(f"radius must be finite and > 0, got {radius_m!r}")
    return radius


def _wrap_angle(angle_rad: float) -> float:
    """Reduce an angle to ``[0, 2*pi)``."""
    wrapped = math.fmod(angle_rad, _TWO_PI)
    if wrapped < 0.0:
        wrapped += _TWO_PI
    # A tiny negative input rounds up to exactly 2*pi above.
    return 0.0 if wrapped >= _TWO_PI else wrapped


def _angle_about(
    axis: NDArray[np.float64], start: NDArray[np.float64], end: NDArray[np.float64]
) -> float:
    """Angle from ``start`` to ``end`` measured positively about unit ``axis``."""
    sine = float(np.dot(axis, np.cross(start, end)))
    cosine = float(np.dot(start, end))
    return math.atan2(sine, cosine)


def state_to_elements(
    position_m: ArrayLike, velocity_m_s: ArrayLike, mu_m3_s2: float
) -> ClassicalElements:
    """Convert an inertial Cartesian state to classical orbital elements.

    Parameters
    ----------
    position_m : array_like, shape (3,)
        Position relative to the central body in metres.
    velocity_m_s : array_like, shape (3,)
        Inertial velocity in m/s.
    mu_m3_s2 : float
        Gravitational parameter of the central body in m^3/s^2.

    Returns
    -------
    ClassicalElements
        Elements with angles in ``[0, 2*pi)`` and inclination in ``[0, pi]``,
        following the circular/equatorial conventions of the module docstring.

    Raises
    ------
    ValueError
        If an input is not finite or has the wrong shape, ``mu <= 0``, the
        radius is zero, or the state is rectilinear (angular momentum ~ 0,
        including zero velocity).
    """
    mu = _check_mu(mu_m3_s2)
    r_vec = _check_vector(position_m, "position_m")
    v_vec = _check_vector(velocity_m_s, "velocity_m_s")
    radius = float(np.linalg.norm(r_vec))
    speed = float(np.linalg.norm(v_vec))
    if radius == 0.0:
        raise ValueError("position is at the centre of attraction (zero radius)")

    h_vec = np.cross(r_vec, v_vec)
    h = float(np.linalg.norm(h_vec))
    if h <= RECTILINEAR_TOL * radius * speed:
        raise ValueError(
            "rectilinear state (angular momentum ~ 0: velocity zero or parallel to "
            "position); classical elements are undefined"
        )
    h_hat = h_vec / h
    p = h * h / mu
    e_vec = np.cross(v_vec, h_vec) / mu - r_vec / radius
    e = float(np.linalg.norm(e_vec))

    node_norm = math.hypot(float(h_vec[0]), float(h_vec[1]))
    inclination = math.atan2(node_norm, float(h_vec[2]))

    if node_norm / h < EQUATORIAL_TOL:
        raan = 0.0
        reference = np.array([1.0, 0.0, 0.0])
    else:
        raan = _wrap_angle(math.atan2(float(h_vec[0]), -float(h_vec[1])))
        reference = np.array([-h_vec[1], h_vec[0], 0.0]) / node_norm

    if e < CIRCULAR_TOL:
        argp = 0.0
        true_anomaly = _wrap_angle(_angle_about(h_hat, reference, r_vec))
    else:
        argp = _wrap_angle(_angle_about(h_hat, reference, e_vec))
        true_anomaly = _wrap_angle(_angle_about(h_hat, e_vec, r_vec))

    return ClassicalElements(
        semi_latus_rectum_m=p,
        eccentricity=e,
        inclination_rad=inclination,
        raan_rad=raan,
        argument_of_periapsis_rad=argp,
        true_anomaly_rad=true_anomaly,
    )


def elements_to_state(
    elements: ClassicalElements, mu_m3_s2: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Convert classical orbital elements to an inertial Cartesian state.

    Valid for elliptic, parabolic and hyperbolic orbits.

    Parameters
    ----------
    elements : ClassicalElements
        Orbital elements; angles may take any finite value.
    mu_m3_s2 : float
        Gravitational parameter of the central body in m^3/s^2.

    Returns
    -------
    position_m : numpy.ndarray, shape (3,)
        Position in metres.
    velocity_m_s : numpy.ndarray, shape (3,)
        Velocity in m/s.

    Raises
    ------
    ValueError
        If ``mu <= 0`` or the true anomaly is at or beyond the asymptote of a
        hyperbolic (or the point at infinity of a parabolic) orbit, i.e.
        ``1 + e cos(nu) <= 0``.
    """
    mu = _check_mu(mu_m3_s2)
    p = elements.semi_latus_rectum_m
    e = elements.eccentricity
    nu = elements.true_anomaly_rad
    cos_nu = math.cos(nu)
    sin_nu = math.sin(nu)
    denominator = 1.0 + e * cos_nu
    if denominator <= 0.0:
        raise ValueError(
            f"true anomaly {nu!r} rad is at or beyond the asymptote of an orbit with "
            f"eccentricity {e!r} (limit {math.acos(-1.0 / e)!r} rad)"
        )
    radius = p / denominator
    speed_scale = math.sqrt(mu / p)

    cos_raan, sin_raan = math.cos(elements.raan_rad), math.sin(elements.raan_rad)
    cos_argp = math.cos(elements.argument_of_periapsis_rad)
    sin_argp = math.sin(elements.argument_of_periapsis_rad)
    cos_inc, sin_inc = math.cos(elements.inclination_rad), math.sin(elements.inclination_rad)
    # Perifocal basis: P towards periapsis, Q 90 degrees ahead in the direction of motion.
    p_hat = np.array(
        [
            cos_raan * cos_argp - sin_raan * sin_argp * cos_inc,
            sin_raan * cos_argp + cos_raan * sin_argp * cos_inc,
            sin_argp * sin_inc,
        ]
    )
    q_hat = np.array(
        [
            -cos_raan * sin_argp - sin_raan * cos_argp * cos_inc,
            -sin_raan * sin_argp + cos_raan * cos_argp * cos_inc,
            cos_argp * sin_inc,
        ]
    )
    position = radius * cos_nu * p_hat + radius * sin_nu * q_hat
    velocity = -speed_scale * sin_nu * p_hat + speed_scale * (e + cos_nu) * q_hat
    return position, velocity


def specific_energy(radius_m: Any, speed_squared_m2_s2: Any, mu_m3_s2: float) -> Any:
    """Specific orbital energy ``v**2 / 2 - mu / r``, the one definition (floats or arrays).

    It takes the squared speed so that a caller holding velocity components passes their sum of
    squares (``vr * vr + vh * vh``) without a square root, and every caller (the episode's
    energy progress, the energy cutoff rule) rounds the same way. Inputs are not checked: it runs
    inside the integrator's cutoff test.

    Parameters
    ----------
    radius_m : float or ndarray
        Distance from the centre of attraction in metres, ``> 0``.
    speed_squared_m2_s2 : float or ndarray
        Squared inertial speed in m^2/s^2.
    mu_m3_s2 : float
        Gravitational parameter in m^3/s^2.

    Returns
    -------
    float or ndarray
        Specific energy in J/kg (m^2/s^2); negative for bound orbits.
    """
    return 0.5 * speed_squared_m2_s2 - mu_m3_s2 / radius_m


def periapsis_speed(periapsis_radius_m: float, apoapsis_radius_m: float, mu_m3_s2: float) -> float:
    """Speed at periapsis of the orbit through two apsides, the one definition (vis-viva).

    ``sqrt(mu k)`` with ``k = 2/r_p - 2/(r_p + r_a)``, the mass-law ascent guidance document's
    form of ``2/r_p - 1/a``; the target orbit, the cutoff rule and the mass-law guidance use it.

    Parameters
    ----------
    periapsis_radius_m, apoapsis_radius_m : float
        Apsis radii in metres, ``0 < r_p <= r_a``.
    mu_m3_s2 : float
        Gravitational parameter in m^3/s^2.

    Returns
    -------
    float
        Periapsis speed in m/s.
    """
    rp, ra = periapsis_radius_m, apoapsis_radius_m
    return math.sqrt(mu_m3_s2 * (2.0 / rp - 2.0 / (rp + ra)))


def vis_viva_speed(radius_m: float, semi_major_axis_m: float, mu_m3_s2: float) -> float:
    """Orbital speed at a radius from the vis-viva equation.

    Parameters
    ----------
    radius_m : float
        Distance from the centre of attraction in metres, ``> 0``.
    semi_major_axis_m : float
        Semi-major axis in metres: positive for ellipses, negative for
        hyperbolae, ``math.inf`` for parabolae. Must be nonzero.
    mu_m3_s2 : float
        Gravitational parameter in m^3/s^2.

    Returns
    -------
    float
        Speed ``sqrt(mu * (2 / r - 1 / a))`` in m/s.

    Raises
    ------
    ValueError
        If the radius lies beyond the apoapsis of the ellipse (beyond rounding).
    """
    radius = _check_radius(radius_m)
    mu = _check_mu(mu_m3_s2)
    a = float(semi_major_axis_m)
    if a == 0.0 or math.isnan(a):
        raise ValueError(f"semi-major axis must be nonzero, got {semi_major_axis_m!r}")
    inverse_term = 2.0 / radius
    squared = inverse_term - 1.0 / a
    if squared < 0.0:
        if squared < -8.0 * _EPS * inverse_term:
            raise ValueError(
                f"radius {radius!r} m is beyond the apoapsis of an orbit with "
                f"semi-major axis {a!r} m"
            )
        squared = 0.0
    return math.sqrt(mu * squared)


def circular_speed(radius_m: float, mu_m3_s2: float) -> float:
    """Speed of a circular orbit, ``sqrt(mu / r)``.

    Parameters
    ----------
    radius_m : float
        Orbit radius in metres, ``> 0``.
    mu_m3_s2 : float
        Gravitational parameter in m^3/s^2.

    Returns
    -------
    float
        Circular speed in m/s.
    """
    return math.sqrt(_check_mu(mu_m3_s2) / _check_radius(radius_m))


def flight_path_angle(position_m: ArrayLike, velocity_m_s: ArrayLike) -> float:
    """Angle of the velocity above the local horizontal.

    Parameters
    ----------
    position_m : array_like, shape (3,)
        Position in metres, nonzero.
    velocity_m_s : array_like, shape (3,)
        Velocity in m/s.

    Returns
    -------
    float
        Flight-path angle in ``[-pi/2, pi/2]`` radians; positive when climbing.
        Zero velocity gives ``0.0``.

    Raises
    ------
    ValueError
        If the position is zero or an input is not finite.
    """
    r_vec = _check_vector(position_m, "position_m")
    v_vec = _check_vector(velocity_m_s, "velocity_m_s")
    if not np.any(r_vec):
        raise ValueError("flight-path angle is undefined at zero radius")
    # atan2(radial, horizontal) scaled by |r|; the horizontal part is >= 0.
    return math.atan2(float(np.dot(r_vec, v_vec)), float(np.linalg.norm(np.cross(r_vec, v_vec))))


def _check_eccentricity(eccentricity: float) -> float:
    e = float(eccentricity)
    if not (math.isfinite(e) and e >= 0.0):
        raise ValueError(f"eccentricity must be finite and >= 0, got {eccentricity!r}")
    return e


def mean_anomaly_from_true(true_anomaly_rad: float, eccentricity: float) -> float:
    """Mean anomaly from true anomaly.

    Parameters
    ----------
    true_anomaly_rad : float
        True anomaly in radians (any finite value).
    eccentricity : float
        Eccentricity ``>= 0``.

    Returns
    -------
    float
        Elliptic: ``M = E - e sin E`` in ``[0, 2*pi)``. Hyperbolic:
        ``M = e sinh H - H`` (signed; the true anomaly is first reduced to
        ``(-pi, pi]``). Parabolic: Barker's ``M = D + D**3 / 3`` with
        ``D = tan(nu / 2)`` (signed).

    Raises
    ------
    ValueError
        If the inputs are not finite, ``e < 0``, or (``e >= 1``) the true
        anomaly is at or beyond the asymptote.
    """
    e = _check_eccentricity(eccentricity)
    nu = float(true_anomaly_rad)
    if not math.isfinite(nu):
        raise ValueError(f"true anomaly must be finite, got {true_anomaly_rad!r}")
    if e < 1.0:
        eccentric = 2.0 * math.atan2(
            math.sqrt(1.0 - e) * math.sin(0.5 * nu), math.sqrt(1.0 + e) * math.cos(0.5 * nu)
        )
        return _wrap_angle(eccentric - e * math.sin(eccentric))
    nu = math.remainder(nu, _TWO_PI)
    denominator = 1.0 + e * math.cos(nu)
    if denominator <= 0.0:
        raise ValueError(
            f"true anomaly {nu!r} rad is at or beyond the asymptote for eccentricity {e!r}"
        )
    if e == 1.0:
        d = math.tan(0.5 * nu)
        return d + d**3 / 3.0
    sinh_h = math.sqrt((e - 1.0) * (e + 1.0)) * math.sin(nu) / denominator
    return e * sinh_h - math.asinh(sinh_h)


def _newton_increasing(
    func: Callable[[float], tuple[float, float, float]],
    start: float,
    lower: float,
    upper: float,
    what: str,
) -> float:
    """Root of an increasing function, Newton steps safeguarded by bisection.

    ``func(x)`` returns ``(f, df/dx, scale)``, where ``scale`` bounds the
    magnitude of the terms summed into ``f`` so that ``|f| <= 8 eps scale`` means
    the residual is rounding noise. The root must lie in ``[lower, upper]``;
    one infinite bound is allowed and is replaced by expanding steps.
    """
    x = min(max(start, lower), upper)
    for _ in range(_MAX_ITERATIONS):
        f, slope, scale = func(x)
        if f == 0.0:
            return x
        if f < 0.0:
            lower = x
        else:
            upper = x
        usable = math.isfinite(f) and math.isfinite(slope) and slope > 0.0
        step = f / slope if usable else math.nan
        if usable and abs(f) <= 8.0 * _EPS * scale:
            polished = x - step
            return polished if lower <= polished <= upper else x
        candidate = x - step
        if not (lower < candidate < upper):
            if math.isinf(upper):
                candidate = lower + max(abs(lower), 1.0)
            elif math.isinf(lower):
                candidate = upper - max(abs(upper), 1.0)
            elif lower > 0.0 and upper > 4.0 * lower:
                # Geometric bisection when the bracket spans decades (tiny roots).
                candidate = math.sqrt(lower) * math.sqrt(upper)
            elif upper < 0.0 and lower < 4.0 * upper:
                candidate = -math.sqrt(-lower) * math.sqrt(-upper)
            else:
                candidate = 0.5 * (lower + upper)
        # ulp-based, so that subnormal roots terminate too.
        collapsed = math.isfinite(upper - lower) and (
            upper - lower <= 4.0 * math.ulp(max(abs(lower), abs(upper)))
        )
        if collapsed or abs(candidate - x) <= 4.0 * math.ulp(x):
            return candidate
        x = candidate
    raise RuntimeError(f"{what} did not converge in {_MAX_ITERATIONS} iterations")


def _eccentric_anomaly(mean_anomaly: float, e: float) -> float:
    """Solve ``E - e sin E = M`` for ``M`` in ``[0, pi]``; ``E`` lies in ``[M, M + e]``."""

    def residual(eccentric: float) -> tuple[float, float, float]:
        sine = math.sin(eccentric)
        scale = abs(eccentric) + e * abs(sine) + mean_anomaly
        return eccentric - e * sine - mean_anomaly, 1.0 - e * math.cos(eccentric), scale

    if mean_anomaly == 0.0:
        return 0.0
    upper = min(mean_anomaly + e, math.pi)
    return _newton_increasing(
        residual, mean_anomaly + 0.85 * e, mean_anomaly, upper, "Kepler's equation"
    )


def _hyperbolic_anomaly(mean_anomaly: float, e: float) -> float:
    """Solve ``e sinh H - H = M`` for ``M >= 0``.

    ``(e - 1) sinh H <= M <= e sinh H`` brackets the root.
    """

    def residual(anomaly: float) -> tuple[float, float, float]:
        sinh_h = math.sinh(anomaly)
        scale = e * abs(sinh_h) + abs(anomaly) + mean_anomaly
        return e * sinh_h - anomaly - mean_anomaly, e * math.cosh(anomaly) - 1.0, scale

    lower = math.asinh(mean_anomaly / e)
    upper = math.asinh(mean_anomaly / (e - 1.0))
    return _newton_increasing(residual, lower, lower, upper, "hyperbolic Kepler's equation")


def true_anomaly_from_mean(mean_anomaly_rad: float, eccentricity: float) -> float:
    """True anomaly from mean anomaly (inverse of :func:`mean_anomaly_from_true`).

    Parameters
    ----------
    mean_anomaly_rad : float
        Mean anomaly in radians, in the convention of
        :func:`mean_anomaly_from_true` (any finite value for ellipses).
    eccentricity : float
        Eccentricity ``>= 0``.

    Returns
    -------
    float
        True anomaly in ``[0, 2*pi)``.

    Raises
    ------
    ValueError
        If the inputs are not finite or ``e < 0``.
    RuntimeError
        If the Kepler equation solver fails to converge.
    """
    e = _check_eccentricity(eccentricity)
    mean_anomaly = float(mean_anomaly_rad)
    if not math.isfinite(mean_anomaly):
        raise ValueError(f"mean anomaly must be finite, got {mean_anomaly_rad!r}")
    if e < 1.0:
        reduced = math.remainder(mean_anomaly, _TWO_PI)
        eccentric = math.copysign(_eccentric_anomaly(abs(reduced), e), reduced)
        nu = 2.0 * math.atan2(
            math.sqrt(1.0 + e) * math.sin(0.5 * eccentric),
            math.sqrt(1.0 - e) * math.cos(0.5 * eccentric),
        )
        return _wrap_angle(nu)
    if e == 1.0:
        # Cardano for D**3 + 3 D - 3 M = 0; the two cube roots multiply to -1,
        # and solving for |M| avoids cancellation in the smaller one.
        half = 1.5 * abs(mean_anomaly)
        w = (half + math.sqrt(half * half + 1.0)) ** (1.0 / 3.0)
        d = math.copysign(w - 1.0 / w, mean_anomaly)
        return _wrap_angle(2.0 * math.atan(d))
    anomaly = math.copysign(_hyperbolic_anomaly(abs(mean_anomaly), e), mean_anomaly)
    nu = 2.0 * math.atan(math.sqrt((e + 1.0) / (e - 1.0)) * math.tanh(0.5 * anomaly))
    return _wrap_angle(nu)


def period(elements: ClassicalElements, mu_m3_s2: float) -> float:
    """Orbital period ``2 pi sqrt(a**3 / mu)``.

    Parameters
    ----------
    elements : ClassicalElements
        Orbital elements.
    mu_m3_s2 : float
        Gravitational parameter in m^3/s^2.

    Returns
    -------
    float
        Period in seconds; ``math.inf`` for ``e >= 1``.
    """
    mu = _check_mu(mu_m3_s2)
    if elements.eccentricity >= 1.0:
        return math.inf
    return _TWO_PI * math.sqrt(elements.semi_major_axis_m**3 / mu)


def time_since_periapsis(elements: ClassicalElements, mu_m3_s2: float) -> float:
    """Time since the last (or, for open orbits, the only) periapsis passage.

    Parameters
    ----------
    elements : ClassicalElements
        Orbital elements.
    mu_m3_s2 : float
        Gravitational parameter in m^3/s^2.

    Returns
    -------
    float
        Seconds. In ``[0, period)`` for elliptic orbits; signed (negative
        before periapsis) for parabolic and hyperbolic orbits.

    Raises
    ------
    ValueError
        If the true anomaly of an open orbit is beyond the asymptote.
    """
    mu = _check_mu(mu_m3_s2)
    e = elements.eccentricity
    p = elements.semi_latus_rectum_m
    mean_anomaly = mean_anomaly_from_true(elements.true_anomaly_rad, e)
    if e == 1.0:
        return mean_anomaly / (2.0 * math.sqrt(mu / p**3))
    mean_motion = math.sqrt(mu / abs(elements.semi_major_axis_m) ** 3)
    elapsed = mean_anomaly / mean_motion
    if e < 1.0 and elapsed >= _TWO_PI / mean_motion:
        # M just below 2*pi can round to a full period; that is periapsis.
        return 0.0
    return elapsed


@overload
def planar_orbit(
    radius_m: float, radial_speed_m_s: float, horizontal_speed_m_s: float, mu_m3_s2: float
) -> tuple[float, float, float]: ...


@overload
def planar_orbit(
    radius_m: ArrayLike,
    radial_speed_m_s: ArrayLike,
    horizontal_speed_m_s: ArrayLike,
    mu_m3_s2: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]: ...


def planar_orbit(
    radius_m: ArrayLike,
    radial_speed_m_s: ArrayLike,
    horizontal_speed_m_s: ArrayLike,
    mu_m3_s2: ArrayLike,
) -> tuple[float | NDArray[np.float64], float | NDArray[np.float64], float | NDArray[np.float64]]:
    """Periapsis, apoapsis and eccentricity from a local in-plane state.

    Works elementwise on floats or numpy arrays of any broadcastable shape,
    using only arithmetic, ``np.hypot`` and ``np.where`` (no branching on
    values), so it can score whole batches.

    Parameters
    ----------
    radius_m : float or array_like
        Distance from the centre of attraction in metres, ``> 0``.
    radial_speed_m_s : float or array_like
        Velocity component along the outward radial direction in m/s.
    horizontal_speed_m_s : float or array_like
        Velocity component perpendicular to the radius, in the orbit plane,
        in m/s (its sign does not matter).
    mu_m3_s2 : float or array_like
        Gravitational parameter in m^3/s^2.

    Returns
    -------
    periapsis_radius_m : float or numpy.ndarray
        ``p / (1 + e)`` with ``p = (r vh)**2 / mu``.
    apoapsis_radius_m : float or numpy.ndarray
        ``p / (1 - e)`` for ``e < 1``, ``inf`` otherwise.
    eccentricity : float or numpy.ndarray
        Eccentricity.

    Notes
    -----
    The eccentricity is the norm of the eccentricity vector expressed in the
    local radial/horizontal frame, ``e_r = r vh**2 / mu - 1`` and
    ``e_t = -r vr vh / mu``. The textbook ``sqrt(1 + 2 eps h**2 / mu**2)``
    computes ``e**2`` as a difference of order-one terms, so near-circular
    orbits get an absolute error of about ``1e-16 / e`` in ``e`` (``1e-8`` at
    ``e = 1e-8``, and possibly a negative argument); the component form keeps
    an absolute error of about ``1e-16``.

    If every input is a scalar (Python float or 0-d array) the results are
    Python floats, otherwise numpy arrays. A zero horizontal speed (rectilinear)
    gives ``e = 1``, zero periapsis and infinite apoapsis.
    """
    scalar = all(
        np.ndim(value) == 0
        for value in (radius_m, radial_speed_m_s, horizontal_speed_m_s, mu_m3_s2)
    )
    r = np.asarray(radius_m, dtype=float)
    vr = np.asarray(radial_speed_m_s, dtype=float)
    vh = np.asarray(horizontal_speed_m_s, dtype=float)
    mu = np.asarray(mu_m3_s2, dtype=float)

    angular_momentum = r * vh
    p = angular_momentum * angular_momentum / mu
    e_radial = r * vh * vh / mu - 1.0
    e_transverse = -r * vr * vh / mu
    e = np.hypot(e_radial, e_transverse)
    periapsis = p / (1.0 + e)
    bound = e < 1.0
    apoapsis = np.where(bound, p / np.where(bound, 1.0 - e, 1.0), np.inf)
    if scalar:
        return float(periapsis), float(apoapsis), float(e)
    return periapsis, apoapsis, np.asarray(e)


def _stumpff(z: float) -> tuple[float, float]:
    """Stumpff functions ``c2(z) = (1 - cos sqrt z) / z`` and ``c3(z)``."""
    if abs(z) <= _STUMPFF_SERIES_LIMIT:
        c2 = 0.0
        c3 = 0.0
        # Horner on c2 = sum (-z)^k / (2k+2)!, c3 = sum (-z)^k / (2k+3)!.
        for a2, a3 in zip(_C2_COEFFICIENTS, _C3_COEFFICIENTS, strict=True):
            c2 = a2 - z * c2
            c3 = a3 - z * c3
        return c2, c3
    if z > 0.0:
        s = math.sqrt(z)
        return 2.0 * math.sin(0.5 * s) ** 2 / z, (s - math.sin(s)) / (s * z)
    s = math.sqrt(-z)
    return 2.0 * math.sinh(0.5 * s) ** 2 / -z, (math.sinh(s) - s) / (s * -z)


def _universal_functions(chi: float, alpha: float) -> tuple[float, float, float, float] | None:
    """Universal functions ``U0..U3`` of ``chi``; ``None`` past float range."""
    z = alpha * chi * chi
    if z < -(_MAX_HYPERBOLIC_ARG**2):
        return None
    c2, c3 = _stumpff(z)
    u2 = chi * chi * c2
    u3 = chi * chi * chi * c3
    return 1.0 - alpha * u2, chi - alpha * u3, u2, u3


def _solve_universal(
    r0: float, sigma0: float, alpha: float, target: float, guesses: list[float]
) -> float:
    """Solve ``r0 U1 + sigma0 U2 + U3 = target`` (``target = sqrt(mu) dt``) for ``chi``.

    The left side is increasing in ``chi`` with slope equal to the radius, and
    ``chi`` has the sign of ``target``.
    """

    def residual(chi: float) -> tuple[float, float, float]:
        functions = _universal_functions(chi, alpha)
        if functions is None:
            return math.copysign(math.inf, chi), math.inf, math.inf
        u0, u1, u2, u3 = functions
        terms = (r0 * u1, sigma0 * u2, u3)
        scale = abs(terms[0]) + abs(terms[1]) + abs(terms[2]) + abs(target)
        return sum(terms) - target, r0 * u0 + sigma0 * u1 + u2, scale

    lower, upper = (0.0, math.inf) if target > 0.0 else (-math.inf, 0.0)
    best, best_residual = math.nan, math.inf
    for guess in guesses:
        if not (math.isfinite(guess) and lower <= guess <= upper):
            continue
        value = residual(guess)[0]
        if value == 0.0:
            return guess
        if value < 0.0:
            lower = max(lower, guess)
        else:
            upper = min(upper, guess)
        if abs(value) < best_residual:
            best, best_residual = guess, abs(value)
    if math.isnan(best):
        best = lower if math.isfinite(lower) else upper
    return _newton_increasing(residual, best, lower, upper, "universal Kepler equation")


def kepler_propagate(
    position_m: ArrayLike, velocity_m_s: ArrayLike, dt_s: float, mu_m3_s2: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Propagate a two-body state by ``dt_s`` seconds (exact Kepler coast).

    Uses the universal-variable formulation (Stumpff functions ``c2``, ``c3``),
    so elliptic, parabolic, hyperbolic and even rectilinear states are handled
    alike, for positive and negative ``dt_s``. The universal Kepler equation
    is solved by Newton iteration started from the best of several standard
    guesses and safeguarded by bisection on a bracket (the residual is
    strictly increasing, its slope being the radius), iterated until the
    residual is rounding noise.

    Parameters
    ----------
    position_m : array_like, shape (3,)
        Initial position in metres, nonzero.
    velocity_m_s : array_like, shape (3,)
        Initial inertial velocity in m/s.
    dt_s : float
        Time of flight in seconds (may be negative).
    mu_m3_s2 : float
        Gravitational parameter in m^3/s^2.

    Returns
    -------
    position_m : numpy.ndarray, shape (3,)
        Position after ``dt_s``.
    velocity_m_s : numpy.ndarray, shape (3,)
        Velocity after ``dt_s``.

    Raises
    ------
    ValueError
        If an input is not finite, ``mu <= 0`` or the initial radius is zero.
    RuntimeError
        If the iteration does not converge, or the trajectory reaches the
        centre of attraction.

    Notes
    -----
    Near-circular ellipses (``e < 0.5``) are propagated directly from the
    initial state with the Lagrange ``f``/``g`` coefficients. Other orbits are
    propagated from their periapsis: the universal anomaly of the initial
    state is found in closed form, the Kepler equation is solved from
    periapsis and the result is assembled in the perifocal frame. Starting
    from the initial state instead makes the terms of the universal Kepler
    equation cancel when a hyperbolic (or very eccentric) coast ends much
    closer to the centre than it began, losing digits in proportion to the
    radius ratio (five digits for a hyperbolic return from 1000 radii).

    A rectilinear state that falls through the centre is continued as the
    regularised (bounce) solution; a point-mass model has no physical answer
    there.
    """
    mu = _check_mu(mu_m3_s2)
    r0_vec = _check_vector(position_m, "position_m")
    v0_vec = _check_vector(velocity_m_s, "velocity_m_s")
    dt = float(dt_s)
    if not math.isfinite(dt):
        raise ValueError(f"dt_s must be finite, got {dt_s!r}")
    r0 = float(np.linalg.norm(r0_vec))
    if r0 == 0.0:
        raise ValueError("position is at the centre of attraction (zero radius)")
    if dt == 0.0:
        return r0_vec.copy(), v0_vec.copy()

    sqrt_mu = math.sqrt(mu)
    sigma0 = float(np.dot(r0_vec, v0_vec)) / sqrt_mu
    alpha = 2.0 / r0 - float(np.dot(v0_vec, v0_vec)) / mu
    h_vec = np.cross(r0_vec, v0_vec)
    h = float(np.linalg.norm(h_vec))
    p = h * h / mu
    eccentricity = math.sqrt(max(1.0 - alpha * p, 0.0))
    target = sqrt_mu * dt

    if alpha > 0.0 and eccentricity < _PERIAPSIS_ROUTE_ECCENTRICITY:
        chi = _solve_universal(r0, sigma0, alpha, target, [target / r0, target * alpha])
        functions = _universal_functions(chi, alpha)
        assert functions is not None  # z = alpha chi**2 > 0 here
        _, u1, u2, _ = functions
        f = 1.0 - u2 / r0
        # g = dt - U3 / sqrt(mu) rewritten via the Kepler equation, which avoids
        # cancelling against dt on long coasts.
        g = (r0 * u1 + sigma0 * u2) / sqrt_mu
        position = f * r0_vec + g * v0_vec
        radius = float(np.linalg.norm(position))
        if radius == 0.0:
            raise RuntimeError("trajectory reaches the centre of attraction")
        velocity = (-sqrt_mu * u1 / (radius * r0)) * r0_vec + (1.0 - u2 / radius) * v0_vec
        return position, velocity

    e_vec = np.cross(v0_vec, h_vec) / mu - r0_vec / r0
    p_hat = e_vec / float(np.linalg.norm(e_vec))
    q_hat = np.cross(h_vec, p_hat) / h if h > 0.0 else np.zeros(3)
    periapsis = p / (1.0 + eccentricity)
    # Universal anomaly of the initial state measured from periapsis, where
    # U1 = sigma / e: chi = E / sqrt(alpha), H / sqrt(-alpha) or D sqrt(p).
    root_alpha = math.sqrt(abs(alpha))
    if alpha > 0.0:
        chi0 = math.atan2(sigma0 * root_alpha, 1.0 - r0 * alpha) / root_alpha
    elif alpha < 0.0:
        chi0 = math.asinh(sigma0 * root_alpha / eccentricity) / root_alpha
    else:
        chi0 = sigma0
    functions0 = _universal_functions(chi0, alpha)
    if functions0 is None:
        raise RuntimeError("initial state is beyond the float range of the universal functions")
    target += periapsis * functions0[1] + functions0[3]
    if target == 0.0:
        chi = 0.0
    else:
        guesses = [
            chi0 + sqrt_mu * dt / r0,
            math.copysign(abs(6.0 * target) ** (1.0 / 3.0), target),
        ]
        if periapsis > 0.0:
            guesses.append(target / periapsis)
        if alpha > 0.0:
            guesses.append(target * alpha)
        elif alpha < 0.0:
            guesses.append(
                math.copysign(math.asinh(abs(target) * root_alpha**3 / eccentricity), target)
                / root_alpha
            )
        chi = _solve_universal(periapsis, 0.0, alpha, target, guesses)
    functions = _universal_functions(chi, alpha)
    if functions is None:
        raise RuntimeError("universal Kepler equation left the float range")
    u0, u1, u2, _ = functions
    radius = periapsis + eccentricity * u2
    if radius <= 0.0:
        raise RuntimeError("trajectory reaches the centre of attraction")
    # Perifocal components: along P they are rp f and rp f_dot, along Q g v_p
    # and g_dot v_p, simplified with h = sqrt(mu p) and r = rp + e U2.
    root_p = math.sqrt(p)
    position = (periapsis - u2) * p_hat + (root_p * u1) * q_hat
    velocity = (-sqrt_mu * u1 / radius) * p_hat + (sqrt_mu * root_p * u0 / radius) * q_hat
    return position, velocity
