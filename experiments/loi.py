"""Reproduction of Table I of NASA TM-X-66180 (Barbieri & Wyatt 1972): lunar orbit insertion.

The report targets a 317.37 kg spacecraft (c_e = 2.84 km/s) from an Earth-Moon approach into a
lunar orbit of inclination 88.7 deg and radius of closest approach (RCA) 2428.88 km, minimising
the eccentricity, for burn durations from 5 s to 20 min, with the mass flow "adjusted before
making a computer run so that the thrust magnitude would be sufficient to attain a lunar orbit".

Choices the report leaves open, made here (see also ``envs/scenarios.py``, preset
``loi-tmx66180``):

* Approach: selenocentric hyperbola with v_inf = 834 m/s and periapsis 2428.439 km in the target
  plane; each burn is centred on its outbound crossing of r = RCA (flight-path angle +0.827 deg).
* Target inclination 88.7 deg (the text's constraint); the table's 88.76 reads as a misprint.
* Pitch: from the velocity vector towards the outward in-plane normal, so +-180 deg is
  retrograde; yaw towards the orbit normal (``ascent_gym.envs.targeting``).
* Engine sizing ("budget"): the propellant gives an ideal delta-v equal to the *speed*
  difference ``v(RCA) - v_circ`` at the crossing, which ignores the 0.83 deg rotation of the
  velocity: 0.43 m/s short of the impulsive vector delta-v, and the finite burn loses more.
  ``mdot = propellant / duration``. This is what makes the 5 s row come out as the report's
  (pitch -178.50 deg, e = 0.0006). Each row also gives the *exact* budget, the ideal delta-v at
  which the targeted burn reaches e = 0, and so the finite-burn loss against the impulsive
  delta-v (gravity loss). e grows by about 2 / v_circ = 1.4e-3 per m/s of shortfall.
* Weights and iteration: constraint tolerances 1e-3 deg (inclination) and 10 m (RCA), minimum
  eccentricity as two eccentricity-vector rows, and the default
  :class:`~ascent_gym.envs.targeting.MinmaxSettings` (S0 = 1 with W_b scales 1 s, 0.1 rad,
  0.1 rad; lambda from 1e-3, x10 / x0.1); initial guess t0 = crossing - duration / 2, pitch 180
  deg, yaw 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from ascent_gym.envs.orbits import kepler_propagate
from ascent_gym.envs.scenarios import SCENARIOS, Scenario
from ascent_gym.envs.targeting import (
    Burn,
    Constraint,
    MinmaxSettings,
    TargetingProblem,
    TargetingResult,
    eccentricity_components,
    solve,
)

SCENARIO_NAME = "loi-tmx66180"
RCA_M = 2428.88e3
INCLINATION_RAD = math.radians(88.7)
#: Burn durations reproduced: the report's three Table I rows and one long burn (15 min).
DURATIONS_S = (5.0, 20.0, 60.0, 900.0)


@dataclass(frozen=True)
class ReportRow:
    """One row of the report's Table I (angles in degrees, RCA in km)."""

    burn_duration_s: float
    inclination_deg: float
    rca_km: float
    eccentricity: float
    pitch_deg: float
    yaw_deg: float
    iterations: int


#: Table I of NASA TM-X-66180 as printed (yaw printed ".002"/".003").
TABLE_I = (
    ReportRow(5.0, 88.76, 2428.88, 0.0006, -178.5, 0.002, 8),
    ReportRow(20.0, 88.76, 2428.88, 0.0004, -179.1, 0.002, 7),
    ReportRow(60.0, 88.76, 2428.83, 0.0009, 179.3, 0.003, 4),
)
#: Circular speed at the insertion point printed by the report, km/s; and the speed at
#: periapsis it reports for all three rows.
REPORT_CIRCULAR_SPEED_KM_S = 1.4207
REPORT_PERIAPSIS_SPEED_KM_S = 1.421


def _scenario() -> Scenario:
    return SCENARIOS[SCENARIO_NAME]


def crossing_time_s(scenario: Scenario | None = None) -> float:
    """Time from the coast start to the outbound crossing of r = RCA, s."""
    sc = scenario or _scenario()
    s0 = sc.initial_cartesian_state()
    r0, v0, mu = np.array(s0[:3]), np.array(s0[3:6]), sc.body.mu_m3_s2

    def excess(t: float) -> float:
        return float(np.linalg.norm(kepler_propagate(r0, v0, t, mu)[0])) - RCA_M

    # Periapsis is below RCA: the radius falls, then rises through RCA after periapsis.
    t_peri = brentq(lambda t: float(np.dot(*kepler_propagate(r0, v0, t, mu))), 0.0, 2e4)
    return brentq(excess, t_peri, t_peri + 3600.0, xtol=1e-9)


def crossing_state(scenario: Scenario | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity at the outbound crossing of r = RCA."""
    sc = scenario or _scenario()
    s0 = sc.initial_cartesian_state()
    return kepler_propagate(
        np.array(s0[:3]), np.array(s0[3:6]), crossing_time_s(sc), sc.body.mu_m3_s2
    )


def speed_difference_dv_m_s() -> float:
    """The budget rule: speed at the crossing minus circular speed at RCA, m/s."""
    sc = _scenario()
    _, v = crossing_state(sc)
    return float(np.linalg.norm(v)) - math.sqrt(sc.body.mu_m3_s2 / RCA_M)


def impulsive_dv_m_s() -> float:
    """Impulsive delta-v at the crossing into the circular orbit (vector difference), m/s."""
    sc = _scenario()
    r, v = crossing_state(sc)
    h = np.cross(r, v)
    t_hat = np.cross(h / np.linalg.norm(h), r / np.linalg.norm(r))
    return float(np.linalg.norm(math.sqrt(sc.body.mu_m3_s2 / RCA_M) * t_hat - v))


def loi_problem(
    burn_duration_s: float, budget_dv_m_s: float | None = None, integrator: str = "rk4"
) -> TargetingProblem:
    """The Table I targeting problem for one burn duration and delta-v budget."""
    sc = _scenario()
    m0 = sc.vehicle.gross_mass_kg
    c_e = sc.vehicle.engine.exhaust_velocity_m_s
    dv = speed_difference_dv_m_s() if budget_dv_m_s is None else budget_dv_m_s
    mdot = m0 * (1.0 - math.exp(-dv / c_e)) / burn_duration_s
    return TargetingProblem(
        mu_m3_s2=sc.body.mu_m3_s2,
        coast_state=sc.initial_cartesian_state(),
        burn=Burn(thrust_n=mdot * c_e, mass_flow_kg_s=mdot, duration_s=burn_duration_s),
        constraints=(
            Constraint("inclination_rad", INCLINATION_RAD),
            Constraint("periapsis_radius_m", RCA_M),
            Constraint("min_eccentricity"),
        ),
        ignition_guess_s=crossing_time_s(sc) - 0.5 * burn_duration_s,
        pitch_guess_rad=math.pi,
        rk4_step_s=min(1.0, burn_duration_s / 20.0),
        integrator=integrator,
        min_radius_m=sc.body.radius_m,
    )


def exact_budget_dv_m_s(burn_duration_s: float, settings: MinmaxSettings | None = None) -> float:
    """Ideal delta-v at which the targeted burn reaches e = 0 (radial e-component sign change).

    Raises
    ------
    RuntimeError
        If no sign change is found within 64 m/s above the speed-difference budget.
    """
    base = speed_difference_dv_m_s()

    def radial_e(dv: float) -> float:
        res = solve(loi_problem(burn_duration_s, dv), settings)
        fs = res.flown.final_state
        return eccentricity_components(
            np.array(fs[:3]), np.array(fs[3:6]), _scenario().body.mu_m3_s2
        )[0]

    # A short budget leaves the orbit too fast (e_r > 0, burnout at periapsis). Step up from the
    # speed-difference budget to bracket the sign change; past it, over-braking solutions are
    # far from the guess and need not converge, so the bracket stays as tight as possible.
    low, f_low = base, radial_e(base)
    for extra in (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0):
        high = base + extra
        if radial_e(high) < 0.0 <= f_low:
            return brentq(radial_e, low, high, xtol=1e-4)
        low = high
    raise RuntimeError(f"no exact delta-v budget found within 64 m/s of {base:.3f} m/s")


def table_row(
    burn_duration_s: float, *, integrator: str = "rk4", with_exact_budget: bool = True
) -> dict[str, float | int | bool | str]:
    """Target one duration; return the JSON row (public field names, degrees and km)."""
    problem = loi_problem(burn_duration_s, integrator=integrator)
    res: TargetingResult = solve(problem)
    fs = res.flown.final_state
    mu = problem.mu_m3_s2
    r = np.array(fs[:3])
    p = res.flown.elements.semi_latus_rectum_m if res.flown.elements else math.nan
    row: dict[str, float | int | bool | str] = {
        "burn_duration_s": burn_duration_s,
        "inclination_deg": math.degrees(res.achieved["inclination_rad"]),
        "rca_km": res.achieved["periapsis_radius_m"] / 1e3,
        "eccentricity": res.achieved["min_eccentricity"],
        "pitch_deg": math.degrees(math.remainder(res.pitch_rad, 2 * math.pi)),
        "yaw_deg": math.degrees(res.yaw_rad),
        "iterations": res.iterations,
        "function_evaluations": res.function_evaluations,
        "t0_shift_s": res.ignition_time_s - problem.ignition_guess_s,
        "converged": res.converged,
        "reason": res.reason,
        "periapsis_speed_km_s": math.sqrt(mu * p) / res.achieved["periapsis_radius_m"] / 1e3,
        "mass_flow_kg_s": problem.burn.mass_flow_kg_s,
        "budget_dv_m_s": speed_difference_dv_m_s(),
        "impulsive_dv_m_s": impulsive_dv_m_s(),
        "burnout_radius_km": float(np.linalg.norm(r)) / 1e3,
    }
    if with_exact_budget:
        exact = exact_budget_dv_m_s(burn_duration_s)
        row["exact_dv_m_s"] = exact
        row["gravity_loss_m_s"] = exact - impulsive_dv_m_s()
    return row


def reproduce_table(durations: Sequence[float] = DURATIONS_S, **kwargs: object) -> list[dict]:
    """Rows for each duration (see :func:`table_row`)."""
    return [table_row(d, **kwargs) for d in durations]  # type: ignore[arg-type]


def nominal_solution(burn_duration_s: float = 60.0) -> tuple[TargetingProblem, TargetingResult]:
    """Problem and converged solution of one row (default: the preset's 60 s burn)."""
    problem = loi_problem(burn_duration_s)
    return problem, solve(problem, require_converged=True)
