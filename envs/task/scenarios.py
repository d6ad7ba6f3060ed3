"""Scenarios: central body, vehicle, coast state before ignition, target orbit, control rules.

A :class:`Scenario` is data. Named presets live in :data:`SCENARIOS` and carry the public figures
they come from; ``scenario_from_name`` looks one up, and :mod:`ascent_gym.envs.task.scenario_files`
reads and writes the same fields as TOML or JSON.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from dataclasses import field as dataclass_field

from ascent_gym.envs.physics.bodies import EARTH, MOON, Body
from ascent_gym.envs.physics.dynamics import CUTOFF_KINDS, CartesianState, Cutoff, PlanarState
from ascent_gym.envs.physics.orbits import periapsis_speed
from ascent_gym.envs.physics.validation import require_range
from ascent_gym.envs.physics.vehicles import Engine, Vehicle
from ascent_gym.envs.targeting.dispersions import Dispersions
from ascent_gym.envs.task.faults import NO_FAULTS, FaultModels
from ascent_gym.envs.task.navigation import NavigationErrorModel

_PI = math.pi


@dataclass(frozen=True)
class InitialState:
    """The coast state the vehicle is on before ignition (e.g. just after staging).

    Position and velocity are given as altitude, speed and flight-path angle, placed in an orbit
    plane of inclination ``inclination_rad`` and ascending node ``raan_rad`` at
    ``argument_of_latitude_rad`` from the node. The velocity lies in that plane, prograde. The
    planar form uses only altitude, speed and flight-path angle (downrange starts at 0).

    Parameters
    ----------
    altitude_m : float
        Height above the body's mean radius, m.
    speed_m_s : float
        Inertial speed, m/s.
    flight_path_angle_rad : float
        Angle of the velocity above the local horizontal, rad, in [-pi/2, pi/2].
    inclination_rad, raan_rad, argument_of_latitude_rad : float
        Orientation of the orbit plane and position in it, rad.
    """

    altitude_m: float
    speed_m_s: float
    flight_path_angle_rad: float
    inclination_rad: float = 0.0
    raan_rad: float = 0.0
    argument_of_latitude_rad: float = 0.0

    def __post_init__(self) -> None:
        owner = "InitialState"
        require_range(owner, "altitude_m", self.altitude_m, 0.0, 1e9, low_inclusive=False)
        require_range(owner, "speed_m_s", self.speed_m_s, 0.0, 1e5, low_inclusive=False)
        require_range(owner, "flight_path_angle_rad", self.flight_path_angle_rad, -_PI / 2, _PI / 2)
        require_range(owner, "inclination_rad", self.inclination_rad, 0.0, _PI)
        require_range(owner, "raan_rad", self.raan_rad, -2 * _PI, 2 * _PI)
        require_range(
            owner, "argument_of_latitude_rad", self.argument_of_latitude_rad, -2 * _PI, 2 * _PI
        )

    def planar_state(self, body: Body, mass_kg: float) -> PlanarState:
        """Planar polar state ``(r, phi=0, v_r, v_h, m)``."""
        r = body.radius_m + self.altitude_m
        gamma = self.flight_path_angle_rad
        return PlanarState(
            r, 0.0, self.speed_m_s * math.sin(gamma), self.speed_m_s * math.cos(gamma), mass_kg
        )

    def cartesian_state(self, body: Body, mass_kg: float) -> CartesianState:
        """Body-centred inertial Cartesian state."""
        r = body.radius_m + self.altitude_m
        ci, si = math.cos(self.inclination_rad), math.sin(self.inclination_rad)
        co, so = math.cos(self.raan_rad), math.sin(self.raan_rad)
        cu, su = math.cos(self.argument_of_latitude_rad), math.sin(self.argument_of_latitude_rad)
        radial = (co * cu - so * su * ci, so * cu + co * su * ci, su * si)
        along = (-co * su - so * cu * ci, -so * su + co * cu * ci, cu * si)
        vr = self.speed_m_s * math.sin(self.flight_path_angle_rad)
        vt = self.speed_m_s * math.cos(self.flight_path_angle_rad)
        return CartesianState(
            *(r * u for u in radial),
            *(vr * u + vt * w for u, w in zip(radial, along, strict=True)),
            mass_kg,
        )


@dataclass(frozen=True)
class TargetOrbit:
    """The orbit to insert into; insertion is at its periapsis.

    Parameters
    ----------
    periapsis_altitude_m, apoapsis_altitude_m : float
        Heights above the body's mean radius, m; apoapsis >= periapsis.
    inclination_rad : float
        Inclination of the target plane, rad. A planar ascent keeps the plane of the initial
        state, so its presets state that plane's inclination.
    """

    periapsis_altitude_m: float
    apoapsis_altitude_m: float
    inclination_rad: float = 0.0

    def __post_init__(self) -> None:
        owner = "TargetOrbit"
        require_range(
            owner, "periapsis_altitude_m", self.periapsis_altitude_m, 0.0, 1e9, low_inclusive=False
        )
        require_range(
            owner, "apoapsis_altitude_m", self.apoapsis_altitude_m, self.periapsis_altitude_m, 1e9
        )
        require_range(owner, "inclination_rad", self.inclination_rad, 0.0, _PI)

    def periapsis_radius_m(self, body: Body) -> float:
        """Periapsis radius, m."""
        return body.radius_m + self.periapsis_altitude_m

    def apoapsis_radius_m(self, body: Body) -> float:
        """Apoapsis radius, m."""
        return body.radius_m + self.apoapsis_altitude_m

    def periapsis_speed_m_s(self, body: Body) -> float:
        """Speed at periapsis (:func:`~ascent_gym.envs.physics.orbits.periapsis_speed`)."""
        return periapsis_speed(
            self.periapsis_radius_m(body), self.apoapsis_radius_m(body), body.mu_m3_s2
        )

    def eccentricity(self, body: Body) -> float:
        """Eccentricity of the target orbit."""
        rp, ra = self.periapsis_radius_m(body), self.apoapsis_radius_m(body)
        return (ra - rp) / (ra + rp)


@dataclass(frozen=True)
class TargetOrbit3D(TargetOrbit):
    """A target orbit whose plane is fixed in inertial space: the 3-D task's target.

    A subclass rather than a new field of :class:`TargetOrbit`, so that the planar presets,
    their scenario files and the fingerprints of their results keep their exact form.

    Parameters
    ----------
    periapsis_altitude_m, apoapsis_altitude_m, inclination_rad : float
        As for :class:`TargetOrbit`; the inclination is now a target, not a label.
    raan_rad : float
        Right ascension of the ascending node of the target plane, rad, in [-2 pi, 2 pi]
        (the staging state's ``raan_rad`` is measured from the same inertial x axis).
    """

    raan_rad: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        require_range("TargetOrbit3D", "raan_rad", self.raan_rad, -2 * _PI, 2 * _PI)

    def plane_normal(self) -> tuple[float, float, float]:
        """Unit normal of the target plane (the direction of its angular momentum)."""
        si = math.sin(self.inclination_rad)
        return (
            math.sin(self.raan_rad) * si,
            -math.cos(self.raan_rad) * si,
            math.cos(self.inclination_rad),
        )


def target_node_rad(target: TargetOrbit) -> float:
    """The ascending node of a target's plane (0 for a planar :class:`TargetOrbit`)."""
    return target.raan_rad if isinstance(target, TargetOrbit3D) else 0.0


def target_plane_normal(target: TargetOrbit) -> tuple[float, float, float]:
    """Unit normal of a target's plane (about the node of :func:`target_node_rad`)."""
    if isinstance(target, TargetOrbit3D):
        return target.plane_normal()
    return TargetOrbit3D(
        target.periapsis_altitude_m, target.apoapsis_altitude_m, target.inclination_rad
    ).plane_normal()


@dataclass(frozen=True)
class Scenario:
    """A complete, named task: who flies, from where, to which orbit, under which rules.

    Parameters
    ----------
    name : str
        Identifier (preset key or the file's own name).
    description : str
        What it represents and where its figures come from.
    body : Body
        Central body.
    vehicle : Vehicle
        The stage and payload that fly the burn.
    initial_state : InitialState
        Coast state before ignition.
    target : TargetOrbit
        Orbit to insert into.
    dispersions : Dispersions
        Error model of the coast state and the engine (Monte Carlo mode, episode resets).
    control_interval_s : float
        Interval over which a pitch command is held, s, in (0, 60].
    cutoff : str
        Engine cutoff rule, one of ``CUTOFF_KINDS``: ``"horizontal_speed"`` (the mass-law document's
        terminal rule, default), ``"energy"`` or ``"angular_momentum"``.
    navigation : NavigationErrorModel or None
        Error of the navigated position and velocity the observation is encoded from
        (:mod:`ascent_gym.envs.task.navigation`); ``None`` (the default): perfect navigation.
        Optional in files and left out of fingerprints when ``None``, so the scenarios without
        it keep their exact form.
    faults : FaultModels
        Thrust loss, performance errors and actuator limits
        (:mod:`ascent_gym.envs.task.faults`); all off by default.
    """

    name: str
    description: str
    body: Body
    vehicle: Vehicle
    initial_state: InitialState
    target: TargetOrbit
    dispersions: Dispersions
    control_interval_s: float = 1.0
    cutoff: str = "horizontal_speed"
    #: Left out of results fingerprints and files while off (``omit_when_default``), so the
    #: tracks of every scenario without them keep the identity their results were written with.
    navigation: NavigationErrorModel | None = dataclass_field(
        default=None, metadata={"omit_when_default": True}
    )
    faults: FaultModels = dataclass_field(default=NO_FAULTS, metadata={"omit_when_default": True})

    def __post_init__(self) -> None:
        if self.navigation is not None and not isinstance(self.navigation, NavigationErrorModel):
            raise ValueError(
                f"Scenario.navigation must be a NavigationErrorModel or None, got "
                f"{self.navigation!r}"
            )
        for field, kind in (
            ("body", Body),
            ("vehicle", Vehicle),
            ("initial_state", InitialState),
            ("target", TargetOrbit),
            ("dispersions", Dispersions),
            ("faults", FaultModels),
        ):
            if not isinstance(getattr(self, field), kind):
                raise ValueError(
                    f"Scenario.{field} must be a {kind.__name__}, got {getattr(self, field)!r}"
                )
        for field in ("name", "description"):
            if not isinstance(getattr(self, field), str):
                raise ValueError(f"Scenario.{field} must be a string, got {getattr(self, field)!r}")
        if not self.name:
            raise ValueError("Scenario.name must not be empty")
        require_range(
            "Scenario",
            "control_interval_s",
            self.control_interval_s,
            0.0,
            60.0,
            low_inclusive=False,
        )
        if self.cutoff not in CUTOFF_KINDS:
            raise ValueError(f"Scenario.cutoff = {self.cutoff!r} is not one of {CUTOFF_KINDS}")
        # a 5-sigma light stage must keep a positive dry mass
        if 5.0 * self.faults.mass_sigma_kg >= self.vehicle.dry_mass_kg:
            raise ValueError(
                f"Scenario.faults.mass_sigma_kg = {self.faults.mass_sigma_kg!r} must be below a "
                f"fifth of the dry mass ({self.vehicle.dry_mass_kg / 5.0:g} kg)"
            )

    @property
    def cutoff_rule(self) -> Cutoff:
        """The engine cutoff rule at the target's value, for the dynamics core."""
        return Cutoff.for_orbit(
            self.cutoff,
            self.target.periapsis_radius_m(self.body),
            self.target.apoapsis_radius_m(self.body),
            self.body.mu_m3_s2,
        )

    def initial_planar_state(self) -> PlanarState:
        """Planar state at the start of the coast, at gross mass."""
        return self.initial_state.planar_state(self.body, self.vehicle.gross_mass_kg)

    def initial_cartesian_state(self) -> CartesianState:
        """3-D state at the start of the coast, at gross mass."""
        return self.initial_state.cartesian_state(self.body, self.vehicle.gross_mass_kg)


def _deg(value: float) -> float:
    return math.radians(value)


# Staging dispersions for the ascent presets (our choice, typical of a guided first stage at
# separation): 1-sigma 100 m radial, 300 m along-track, 100 m cross-track; 1 m/s radial and
# along-track, 0.5 m/s cross-track; thrust 1 %; pointing 0.03 deg (0.5 mrad) in pitch and yaw,
# the thrust-vector alignment of an upper stage with a navigation-grade IMU. Pointing dominates
# the closed-loop insertion error, so it is the figure to set with care (the dispersed table of
# docs/baselines.md, from experiments/benchmarks/guidance.py).
_ASCENT_DISPERSIONS = Dispersions.from_sigmas(
    position_sigma_m=(100.0, 300.0, 100.0),
    velocity_sigma_m_s=(1.0, 1.0, 0.5),
    thrust_sigma_fraction=0.01,
    pitch_sigma_rad=_deg(0.03),
    yaw_sigma_rad=_deg(0.03),
)
# Lunar approach (our choice; the report gives no numbers): 1 km per axis and 0.5 m/s per axis
# (a 1970s Earth-based orbit determination of the approach), thrust 1 %, pointing 0.2 deg.
_LOI_DISPERSIONS = Dispersions.from_sigmas(
    position_sigma_m=(1000.0, 1000.0, 1000.0),
    velocity_sigma_m_s=(0.5, 0.5, 0.5),
    thrust_sigma_fraction=0.01,
    pitch_sigma_rad=_deg(0.2),
    yaw_sigma_rad=_deg(0.2),
)

# GPS-aided inertial navigation of a LEO upper stage (the navigation preset). Position: the GPS
# Standard Positioning Service Performance Standard (4th ed., Sept. 2008, Table 3.8-1; its
# terrestrial service volume reaches 3,000 km altitude) gives <= 15 m vertical and <= 9 m
# horizontal, 95 %, global average: 1-sigma 15 / 1.96 = 7.7 m radial and 9 / 2.45 = 3.7 m per
# horizontal axis (2.45 sigma: the 95 % radius of a circular normal). Split evenly in variance
# between a bias (ephemeris and clock errors hold over a burn) and the Gauss-Markov part:
# 5.4 m radial and 2.6 m horizontal each. Velocity (our choice; the standard gives none): 0.05
# m/s bias and 0.1 m/s walk per axis, typical of code-receiver Doppler velocity (~5 cm/s
# range-rate noise times a PDOP of ~2) under ascent dynamics. Correlation time 100 s (our
# choice: minutes, as the atmospheric and multipath errors of GPS; a few per 370 s burn).
_GPS_AIDED_NAVIGATION = NavigationErrorModel(
    position_bias_sigma_m=(5.4, 2.6, 2.6),
    velocity_bias_sigma_m_s=(0.05, 0.05, 0.05),
    position_walk_sigma_m=(5.4, 2.6, 2.6),
    velocity_walk_sigma_m_s=(0.1, 0.1, 0.1),
    correlation_time_s=100.0,
)


# --- Falcon 9 (Full Thrust / Block 5) second stage ------------------------------------------
# Merlin 1D Vacuum: 981 kN vacuum thrust (SpaceX, Falcon 9 vehicle page), Isp 348 s (widely
# quoted vacuum figure, e.g. Wikipedia "Merlin (rocket engine family)"). Second stage propellant
# ~107.5 t and dry mass ~4.0 t (Wikipedia "Falcon 9 Full Thrust", approximate public figures).
_F9_ENGINE = Engine.from_specific_impulse(thrust_n=981e3, specific_impulse_s=348.0)
_F9_STAGE_DRY_KG = 4_000.0
_F9_PROPELLANT_KG = 107_500.0
_F9_PAYLOAD_KG = 12_000.0
_F9_VEHICLE = Vehicle(
    name="Falcon-9-like second stage, 12 t payload",
    gross_mass_kg=_F9_STAGE_DRY_KG + _F9_PROPELLANT_KG + _F9_PAYLOAD_KG,
    dry_mass_kg=_F9_STAGE_DRY_KG + _F9_PAYLOAD_KG,
    engine=_F9_ENGINE,
)
# Typical staging for a recoverable first stage: ~80 km, ~2.3 km/s, ~25 deg flight-path angle.
_F9_STAGING = InitialState(altitude_m=80e3, speed_m_s=2300.0, flight_path_angle_rad=_deg(25.0))

# --- Centaur III (Atlas V), single RL10A-4-2 ------------------------------------------------
# RL10A-4-2: 99.2 kN vacuum thrust, Isp 451 s (Aerojet Rocketdyne data sheet). Centaur III
# single-engine: ~20.8 t propellant, ~2.25 t dry (ULA Atlas V Launch Services User's Guide, 2010).
_CENTAUR_ENGINE = Engine.from_specific_impulse(thrust_n=99.2e3, specific_impulse_s=451.0)
_CENTAUR_PAYLOAD_KG = 6_000.0
_CENTAUR_VEHICLE = Vehicle(
    name="Centaur-like upper stage, 6 t payload",
    gross_mass_kg=2_250.0 + 20_830.0 + _CENTAUR_PAYLOAD_KG,
    dry_mass_kg=2_250.0 + _CENTAUR_PAYLOAD_KG,
    engine=_CENTAUR_ENGINE,
)
# Atlas-V-401-like booster separation, approximate: ~160 km, ~4.6 km/s, ~12 deg. With T/W ~0.35
# a slower staging state cannot reach orbit (checked: 150 km, 4.4 km/s exhausts the propellant).
_CENTAUR_STAGING = InitialState(
    altitude_m=160e3, speed_m_s=4600.0, flight_path_angle_rad=_deg(12.0)
)

# --- S-IVB (Saturn V) first burn into the parking orbit ---------------------------------------
# J-2: ~1,000 kN vacuum thrust at the first-burn mixture ratio, Isp ~421 s (Saturn V Flight
# Manual SA-503, approximate). Mass at S-IVB ignition ~167 t including ~107 t of propellant
# (stage ~11.3 t dry, instrument unit ~2 t, Apollo spacecraft ~45 t); Apollo 11 (AS-506) S-II
# cutoff at ~185 km, ~6.96 km/s space-fixed, ~0.65 deg flight-path angle, parking orbit ~185 km
# circular (Saturn V Launch Vehicle Flight Evaluation Report AS-506, approximate). The first
# burn uses about a third of the load; the rest is the translunar-injection allocation.
_SIVB_VEHICLE = Vehicle(
    name="S-IVB-like stage with Apollo spacecraft",
    gross_mass_kg=167_000.0,
    dry_mass_kg=60_000.0,
    engine=Engine.from_specific_impulse(thrust_n=1_000e3, specific_impulse_s=421.0),
)
_SIVB_STAGING = InitialState(altitude_m=185e3, speed_m_s=6960.0, flight_path_angle_rad=_deg(0.65))

# --- Lunar orbit insertion, Barbieri & Wyatt, NASA TM-X-66180 (1972), illustrative example ---
# Mass 317.37 kg, exhaust velocity 2.84 km/s, target inclination 88.7 deg (the text's constraint;
# the table prints 88.76), radius of closest approach (RCA) 2428.88 km, minimum eccentricity.
# The report does not give the approach; we construct one (derivation and checks in
# tests/envs/test_scenarios.py and experiments/targeting/loi.py):
# * selenocentric hyperbola, v_inf = 834 m/s, periapsis radius 2428.439 km (0.441 km below RCA),
#   in the 88.7 deg target plane, so it crosses r = RCA at a flight-path angle of +-0.8268 deg;
# * the burn is centred on the outbound crossing, 28.09 s after periapsis; the coast starts
#   1800 s before that crossing.
# * The engine is sized, as the report says, before the run: the propellant gives an ideal
#   delta-v equal to the speed difference v(RCA) - v_circ(RCA) = 754.71 m/s, which ignores the
#   0.83 deg rotation of the velocity (and the finite-burn loss): a 0.43 m/s shortfall.
# These two numbers (v_inf, periapsis) reproduce the report's 5 s row: pitch -178.50 deg and
# e = 0.0006. The preset burns for 60 s (the Table I row with 4 iterations);
# experiments/targeting/loi.py
# re-sizes the engine for each burn duration of the table.
_LOI_MASS_KG = 317.37
_LOI_EXHAUST_VELOCITY_M_S = 2840.0
_LOI_RCA_M = 2428.88e3
_LOI_V_INF_M_S = 834.0
_LOI_BURN_S = 60.0
_LOI_SPEED_AT_RCA_M_S = math.sqrt(MOON.mu_m3_s2 * (2.0 / _LOI_RCA_M) + _LOI_V_INF_M_S**2)
_LOI_DV_M_S = _LOI_SPEED_AT_RCA_M_S - math.sqrt(MOON.mu_m3_s2 / _LOI_RCA_M)
_LOI_PROPELLANT_KG = _LOI_MASS_KG * (1.0 - math.exp(-_LOI_DV_M_S / _LOI_EXHAUST_VELOCITY_M_S))
_LOI_VEHICLE = Vehicle(
    name="Lunar orbiter of NASA TM-X-66180, 60 s burn",
    gross_mass_kg=_LOI_MASS_KG,
    dry_mass_kg=_LOI_MASS_KG - _LOI_PROPELLANT_KG,
    engine=Engine(
        thrust_n=_LOI_PROPELLANT_KG / _LOI_BURN_S * _LOI_EXHAUST_VELOCITY_M_S,
        exhaust_velocity_m_s=_LOI_EXHAUST_VELOCITY_M_S,
    ),
)
_LOI_INCLINATION_RAD = _deg(88.7)
# On that hyperbola (e = 1.344521), 1800 s before the outbound crossing: hyperbolic Kepler
# equation solved for the anomaly, then r, v and the flight-path angle; argument of periapsis 0,
# so the argument of latitude is the true anomaly (5.1164 rad = -67.2 deg).
_LOI_APPROACH = InitialState(
    altitude_m=1987535.1065595997,
    speed_m_s=1824.2745677383123,
    flight_path_angle_rad=-0.680105969882712,
    inclination_rad=_LOI_INCLINATION_RAD,
    raan_rad=0.0,
    argument_of_latitude_rad=5.116356178353646,
)

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            name="falcon9-leo200",
            description="Falcon-9-like second stage from typical staging (80 km, 2.3 km/s, "
            "25 deg) to a 200 km circular orbit. The default scenario.",
            body=EARTH,
            vehicle=_F9_VEHICLE,
            initial_state=_F9_STAGING,
            target=TargetOrbit(periapsis_altitude_m=200e3, apoapsis_altitude_m=200e3),
            dispersions=_ASCENT_DISPERSIONS,
        ),
        Scenario(
            name="falcon9-leo200-navigation",
            description="falcon9-leo200 flown on a GPS-aided inertial navigation solution: "
            "per axis (radial, along-track, cross-track) a position bias of 5.4, 2.6, 2.6 m and "
            "a Gauss-Markov error (tau 100 s) of 5.4, 2.6, 2.6 m, a velocity bias of 0.05 m/s "
            "and a Gauss-Markov error of 0.1 m/s (1-sigma). Position from the GPS SPS "
            "Performance Standard (2008): 15 m vertical, 9 m horizontal, 95 %; velocity and "
            "tau our choice.",
            body=EARTH,
            vehicle=_F9_VEHICLE,
            initial_state=_F9_STAGING,
            target=TargetOrbit(periapsis_altitude_m=200e3, apoapsis_altitude_m=200e3),
            dispersions=_ASCENT_DISPERSIONS,
            navigation=_GPS_AIDED_NAVIGATION,
        ),
        Scenario(
            name="falcon9-200x400",
            description="Falcon-9-like second stage from typical staging to a 200 x 400 km "
            "orbit, inserted at periapsis.",
            body=EARTH,
            vehicle=_F9_VEHICLE,
            initial_state=_F9_STAGING,
            target=TargetOrbit(periapsis_altitude_m=200e3, apoapsis_altitude_m=400e3),
            dispersions=_ASCENT_DISPERSIONS,
        ),
        Scenario(
            name="centaur-leo185",
            description="Centaur-like stage (single RL10, T/W ~0.35) from Atlas-V-like booster "
            "separation (160 km, 4.6 km/s, 12 deg) to a 185 km circular orbit.",
            body=EARTH,
            vehicle=_CENTAUR_VEHICLE,
            initial_state=_CENTAUR_STAGING,
            target=TargetOrbit(periapsis_altitude_m=185e3, apoapsis_altitude_m=185e3),
            dispersions=_ASCENT_DISPERSIONS,
        ),
        Scenario(
            name="sivb-parking185",
            description="S-IVB-like first burn (Apollo 11 figures) from S-II cutoff (185 km, "
            "6.96 km/s, 0.65 deg) into the 185 km circular parking orbit.",
            body=EARTH,
            vehicle=_SIVB_VEHICLE,
            initial_state=_SIVB_STAGING,
            target=TargetOrbit(periapsis_altitude_m=185e3, apoapsis_altitude_m=185e3),
            dispersions=_ASCENT_DISPERSIONS,
        ),
        Scenario(
            name="loi-tmx66180",
            description="Lunar orbit insertion of NASA TM-X-66180 (Barbieri & Wyatt 1972): "
            "317.37 kg, c_e 2.84 km/s, 60 s burn from a v_inf = 0.834 km/s approach into a "
            "circular orbit of radius 2428.88 km at 88.7 deg inclination.",
            body=MOON,
            vehicle=_LOI_VEHICLE,
            initial_state=_LOI_APPROACH,
            target=TargetOrbit(
                periapsis_altitude_m=_LOI_RCA_M - MOON.radius_m,
                apoapsis_altitude_m=_LOI_RCA_M - MOON.radius_m,
                inclination_rad=_LOI_INCLINATION_RAD,
            ),
            dispersions=_LOI_DISPERSIONS,
        ),
    )
}

# --- Fault tracks (ascent_gym.envs.task.faults) --------------------------------------------
# Falcon-9-like stage losing 35 % of its thrust (and mass flow, Isp held) at a uniform time
# 10-250 s after ignition, every episode. The stage has one engine, so this is a partial loss
# (a chamber-pressure drop), not an engine-out; the model is the one of the S-II centre-engine
# shutdown on Apollo 13 (one J-2 of five, 132 s early; Saturn V Launch Vehicle Flight Evaluation
# Report AS-508). Our choice of fraction and window: the longer burn's gravity loss then takes
# up to ~4.8 t of the stage's ~5.4 t nominal propellant margin (mass-law, 50 episodes), so the
# track is survivable, and 40 % starts to exhaust it.
_F9_THRUST_LOSS = FaultModels(
    thrust_loss_probability=1.0,
    thrust_loss_fraction=0.35,
    thrust_loss_earliest_s=10.0,
    thrust_loss_latest_s=250.0,
)
# Centaur-like stage with a 9 t payload (the nominal burn leaves ~0.7 t of its 20.8 t), whose
# RL10's exhaust velocity (1-sigma 1 %, 4.5 s of Isp) and dry mass (1-sigma 150 kg, ~2 % of
# stage and payload) the guidance does not know. Our choice: pessimistic bounds for an engine
# flown without its acceptance-test calibration and a payload mass known to a few percent.
_CENTAUR_PERFORMANCE = FaultModels(exhaust_velocity_sigma_fraction=0.01, mass_sigma_kg=150.0)
# Falcon-9-like stage whose attitude loop is degraded: the flown attitude lags the command with
# a 16 s time constant, then turns at most 0.005 rad/s (0.29 deg/s). Our choice, with no public
# figure for a degraded loop to take: the lag at which UPFG's ideal-actuator assumption makes it
# fail about a third of its episodes while a law that corrects for the lag still inserts (the
# residual agent over UPFG, ppo-residual-actuator, fails none of 1705). UPFG measured with the
# limit kept (200 dispersed episodes, suite seed 0; median miss, failures): 8 s 0.534 km, 0;
# 12 s 0.575, 1; 14 s 0.569, 5; 16 s 0.785, 69 (p99.73 1.43 km); 20 s 2.22, 200.
# mass-law-tuned fails every episode at each of these lags.
_F9_ACTUATOR = FaultModels(attitude_lag_s=16.0, pitch_rate_limit_rad_s=0.005)
_CENTAUR_HEAVY_PAYLOAD_KG = 9_000.0
_CENTAUR_HEAVY_VEHICLE = Vehicle(
    name="Centaur-like upper stage, 9 t payload",
    gross_mass_kg=_CENTAUR_VEHICLE.gross_mass_kg - _CENTAUR_PAYLOAD_KG + _CENTAUR_HEAVY_PAYLOAD_KG,
    dry_mass_kg=_CENTAUR_VEHICLE.dry_mass_kg - _CENTAUR_PAYLOAD_KG + _CENTAUR_HEAVY_PAYLOAD_KG,
    engine=_CENTAUR_ENGINE,
)
SCENARIOS.update(
    (s.name, s)
    for s in (
        replace(
            SCENARIOS["falcon9-leo200"],
            name="falcon9-leo200-thrust-loss",
            description="falcon9-leo200 with a 35 % thrust loss (mass flow with it, Isp held) "
            "at a uniform time 10-250 s after ignition, every episode: the Apollo 13 S-II "
            "centre-engine shutdown as the model of an engine failure (Saturn V Launch Vehicle "
            "Flight Evaluation Report AS-508).",
            faults=_F9_THRUST_LOSS,
        ),
        replace(
            SCENARIOS["centaur-leo185"],
            name="centaur-leo185-performance",
            description="centaur-leo185 with a 9 t payload (~0.7 t of propellant to spare) and "
            "performance the guidance does not know: exhaust velocity 1-sigma 1 % (RL10A-4-2, "
            "451 s; Aerojet Rocketdyne data sheet) and dry mass 1-sigma 150 kg.",
            vehicle=_CENTAUR_HEAVY_VEHICLE,
            faults=_CENTAUR_PERFORMANCE,
        ),
        replace(
            SCENARIOS["falcon9-leo200"],
            name="falcon9-leo200-actuator",
            description="falcon9-leo200 with a degraded attitude actuator the guidance does not "
            "model: the flown attitude lags the command first-order with a 16 s time constant, "
            "then turns at most 0.005 rad/s (our choice of a degraded loop).",
            faults=_F9_ACTUATOR,
        ),
    )
)

#: The built-in default scenario.
DEFAULT_SCENARIO = "falcon9-leo200"


# --- 3-D presets (Ascent3DEnv-v0): the staging state carries its own plane -----------------
# Kept out of SCENARIOS: the planar task reduces a state to (r, v_r, v_h) and would fly them
# as if the plane were right. All three use the Falcon-9-like stage and staging above, placed
# 20 deg of argument of latitude past the staging plane's ascending node (a north-easterly
# ascent some 500-900 km downrange of the node), and the ascent dispersions (cross-track
# 100 m and 0.5 m/s included).
# ISS: inclination 51.64 deg (NASA, International Space Station facts and figures). The
# 200 x 360 km insertion orbit below the station is our choice; the 0.3 deg low staging
# plane stands for the first stage's guidance error.
_ISS_INCLINATION_RAD = _deg(51.64)
# Cape Canaveral's latitude, 28.5 deg, is the least inclination of a due-east launch from it
# (any launch-site table); the dog-leg raises it by 1.5 deg during the second-stage burn.
_CAPE_INCLINATION_RAD = _deg(28.5)
# Sun-synchronous: about 97.4-97.6 deg at 400-600 km (Vallado, Fundamentals of
# Astrodynamics and Applications, sun-synchronous orbits); 97.5 deg, entered by a 200 x
# 400 km transfer orbit (circularised later, outside the task), with the staging plane's node
# 0.15 deg off.
_SSO_INCLINATION_RAD = _deg(97.5)


def _f9_staging_in(inclination_rad: float, raan_rad: float = 0.0) -> InitialState:
    return InitialState(
        altitude_m=_F9_STAGING.altitude_m,
        speed_m_s=_F9_STAGING.speed_m_s,
        flight_path_angle_rad=_F9_STAGING.flight_path_angle_rad,
        inclination_rad=inclination_rad,
        raan_rad=raan_rad,
        argument_of_latitude_rad=_deg(20.0),
    )


SCENARIOS_3D: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            name="falcon9-iss",
            description="Falcon-9-like second stage from typical staging to a 200 x 360 km "
            "orbit in the ISS plane (51.64 deg), staged 0.3 deg low (51.34 deg). The 3-D "
            "default.",
            body=EARTH,
            vehicle=_F9_VEHICLE,
            initial_state=_f9_staging_in(_ISS_INCLINATION_RAD - _deg(0.3)),
            target=TargetOrbit3D(
                periapsis_altitude_m=200e3,
                apoapsis_altitude_m=360e3,
                inclination_rad=_ISS_INCLINATION_RAD,
            ),
            dispersions=_ASCENT_DISPERSIONS,
        ),
        Scenario(
            name="falcon9-dogleg",
            description="Falcon-9-like second stage staged in a Cape Canaveral due-east "
            "plane (28.5 deg) that must dog-leg to 30.0 deg during the burn, into a 200 km "
            "circular orbit.",
            body=EARTH,
            vehicle=_F9_VEHICLE,
            initial_state=_f9_staging_in(_CAPE_INCLINATION_RAD),
            target=TargetOrbit3D(
                periapsis_altitude_m=200e3,
                apoapsis_altitude_m=200e3,
                inclination_rad=_CAPE_INCLINATION_RAD + _deg(1.5),
            ),
            dispersions=_ASCENT_DISPERSIONS,
        ),
        Scenario(
            name="falcon9-sso",
            description="Falcon-9-like second stage to a 200 x 400 km sun-synchronous "
            "transfer orbit (97.5 deg), staged with the plane's node 0.15 deg off.",
            body=EARTH,
            vehicle=_F9_VEHICLE,
            initial_state=_f9_staging_in(_SSO_INCLINATION_RAD, raan_rad=_deg(-0.15)),
            target=TargetOrbit3D(
                periapsis_altitude_m=200e3,
                apoapsis_altitude_m=400e3,
                inclination_rad=_SSO_INCLINATION_RAD,
            ),
            dispersions=_ASCENT_DISPERSIONS,
        ),
    )
}

SCENARIOS_3D["falcon9-iss-thrust-loss"] = replace(
    SCENARIOS_3D["falcon9-iss"],
    name="falcon9-iss-thrust-loss",
    description="falcon9-iss with the thrust loss of falcon9-leo200-thrust-loss (35 % at a "
    "uniform time 10-250 s after ignition, every episode).",
    faults=_F9_THRUST_LOSS,
)

#: The 3-D task's default scenario.
DEFAULT_SCENARIO_3D = "falcon9-iss"


def scenario_from_name(name: str) -> Scenario:
    """Return the preset called ``name``.

    Raises
    ------
    ValueError
        If there is no such preset; the message lists the presets.
    """
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; presets: {sorted(SCENARIOS)}") from None
