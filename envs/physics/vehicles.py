"""Engines and single-stage vehicles: constant thrust, constant exhaust velocity."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ascent_gym.envs.physics.validation import require_range

#: Standard gravity, m/s^2, which converts specific impulse to exhaust velocity
#: (3rd CGPM, 1901; ISO 80000-3).
STANDARD_GRAVITY_M_S2 = 9.80665


@dataclass(frozen=True)
class Engine:
    """A rocket engine of constant thrust and effective exhaust velocity.

    Parameters
    ----------
    thrust_n : float
        Vacuum thrust F, N.
    exhaust_velocity_m_s : float
        Effective exhaust velocity c_e = Isp g0, m/s.
    """

    thrust_n: float
    exhaust_velocity_m_s: float

    def __post_init__(self) -> None:
        require_range("Engine", "thrust_n", self.thrust_n, 0.0, 1e9, low_inclusive=False)
        require_range("Engine", "exhaust_velocity_m_s", self.exhaust_velocity_m_s, 100.0, 1e5)

    @classmethod
    def from_specific_impulse(cls, thrust_n: float, specific_impulse_s: float) -> Engine:
        """Engine from thrust (N) and vacuum specific impulse (s)."""
        return cls(thrust_n, specific_impulse_s * STANDARD_GRAVITY_M_S2)

    @property
    def specific_impulse_s(self) -> float:
        """Vacuum specific impulse, s."""
        return self.exhaust_velocity_m_s / STANDARD_GRAVITY_M_S2

    @property
    def mass_flow_kg_s(self) -> float:
        """Propellant mass flow mdot = F / c_e, kg/s."""
        return self.thrust_n / self.exhaust_velocity_m_s


@dataclass(frozen=True)
class Vehicle:
    """An upper stage (with its payload) flying one burn.

    Parameters
    ----------
    name : str
        Human-readable name.
    gross_mass_kg : float
        Mass at ignition: stage, propellant and payload, kg.
    dry_mass_kg : float
        Mass when the usable propellant is exhausted (stage dry mass, payload and residuals), kg.
        Thrust ends exactly there.
    engine : Engine
        The stage's engine.
    """

    name: str
    gross_mass_kg: float
    dry_mass_kg: float
    engine: Engine

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Vehicle.name must be a non-empty string, got {self.name!r}")
        require_range("Vehicle", "gross_mass_kg", self.gross_mass_kg, 0.0, 1e7, low_inclusive=False)
        require_range(
            "Vehicle",
            "dry_mass_kg",
            self.dry_mass_kg,
            0.0,
            self.gross_mass_kg,
            low_inclusive=False,
            high_inclusive=False,
        )
        if not isinstance(self.engine, Engine):
            raise ValueError(f"Vehicle.engine must be an Engine, got {self.engine!r}")

    @property
    def propellant_mass_kg(self) -> float:
        """Usable propellant, kg."""
        return self.gross_mass_kg - self.dry_mass_kg

    @property
    def burn_time_s(self) -> float:
        """Time to exhaust the propellant at full thrust, s."""
        return self.propellant_mass_kg / self.engine.mass_flow_kg_s

    @property
    def ideal_delta_v_m_s(self) -> float:
        """Tsiolkovsky delta-v c_e ln(m0 / m_dry), m/s."""
        return self.engine.exhaust_velocity_m_s * math.log(self.gross_mass_kg / self.dry_mass_kg)

    def thrust_to_weight(self, gravity_m_s2: float) -> float:
        """Initial thrust-to-weight ratio in a field of ``gravity_m_s2``."""
        return self.engine.thrust_n / (self.gross_mass_kg * gravity_m_s2)
