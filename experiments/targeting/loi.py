"""Reproduction of Table I of NASA TM-X-66180 (Barbieri & Wyatt 1972): lunar orbit insertion.

The report targets a 317.37 kg spacecraft (c_e = 2.84 km/s) from an Earth-Moon approach into a
lunar orbit of inclination 88.7 deg and radius of closest approach (RCA) 2428.88 km, minimising
the eccentricity, for burn durations from 5 s to 20 min, with the mass flow "adjusted before
making a computer run so that the thrust magnitude would be sufficient to attain a lunar orbit".

Choices the report leaves open, made here (see also ``envs/task/scenarios.py``, preset
``loi-tmx66180``):

* Approach: selenocentric hyperbola with v_inf = 834 m/s and periapsis 2428.439 km in the target
  plane; each burn is placed on its outbound crossing of r = RCA (flight-path angle +0.827 deg),
  the impulsive point: its delta-v, not its duration, centred there (below).
* Target inclination 88.7 deg (the text's constraint); the table's 88.76 reads as a misprint.
* Pitch: from the velocity vector towards the outward in-plane normal, so +-180 deg is
  retrograde; yaw towards the orbit normal (``ascent_gym.envs.targeting.attitude``).
* Engine sizing ("budget"): the propellant gives an ideal delta-v equal to the *speed*
  difference ``v(RCA) - v_circ`` at the crossing, which ignores the 0.83 deg rotation of the
  velocity: 0.43 m/s short of the impulsive vector delta-v, and the finite burn loses more.
  ``mdot = propellant / duration``. This is what makes the 5 s row come out as the report's
  (pitch -178.50 deg, e = 0.0006). Each row also gives the *exact* budget, the ideal delta-v at
  which the targeted burn reaches e = 0, and so the finite-burn loss against the impulsive
  delta-v (gravity loss). e grows by about 2 / v_circ = 1.4e-3 per m/s of shortfall.
* Weights and iteration: constraint tolerances 1e-3 deg (inclination) and 10 m (RCA), minimum
  eccentricity as two eccentricity-vector rows, and the default
  :class:`~ascent_gym.envs.targeting.problem.MinmaxSettings` (S0 = 1 with W_b scales 10 s, 0.1
  rad,
  0.1 rad; lambda from 1e-3, x10 / x0.1); initial guess pitch 180 deg, yaw 0 and the ignition
  time below.

The ignition-time guess and the report's "0.4 s"
------------------------------------------------
The report says t0 "never varied by more than 0.4 seconds from the initial guess" in all cases,
and not how the guess was made. Centring the burn's *duration* on the impulsive point (the
r = RCA crossing ``t_c``), ``t0 = t_c - T / 2`` (``ignition_guess="midpoint"``), is not where the
minimum lies. With a constant mass flow the acceleration ``F / m(t)`` grows through the burn (by
the mass ratio, 1.304 on every row: the engine is sized to the same delta-v), so the delta-v
arrives late. In a uniform field a fixed-direction burn changes the final position and velocity
exactly as an impulse of its ideal delta-v at the acceleration-weighted mean time
``t0 + f T``, ``f = 1 / mu - 1 / ln(1 / (1 - mu))`` with ``mu`` the propellant fraction
(:func:`impulse_centroid_fraction`; ``f -> 1/2 + mu / 12`` for a small one); the field's
gradient over the burn adds terms of order ``(n T)^2``, ``n = v_c / RCA``. So the minimum centres
the *delta-v* on the impulsive point, ``t0 ~ t_c - f T`` with ``f = 0.52212``, which is
``(f - 1/2) T = 0.0221 T`` before the midpoint guess: 0.11, 0.44 and 1.33 s on the 5, 20 and
60 s rows, past 0.4 s for any burn longer than 18 s. That distance, not a wandering iteration,
is the t0 shift from the midpoint guess; the reproduction therefore guesses ``t0 = t_c - f T``
(``ignition_guess="impulse_centroid"``, the default of :func:`table_row`,
:func:`exact_budget_dv_m_s` and :func:`nominal_solution`, so of ``ascent target loi``), from
which t0 moves by less than the report's 0.4 s on every Table I row, to the same minimum (the
shifts from both guesses, against an independent minimum, are tabled in ``docs/tablei.md``).

Our 15 min row (not in Table I) is past the first-order argument (``n T = 0.53`` rad): its
minimum lies 17.8 s before the impulse-centroid guess (37.7 s before the midpoint one), so the
report's "in all cases", which covers burns up to 20 min whose rows it does not print, does not
hold here for either guess. :func:`loi_problem` keeps ``"midpoint"`` as its default: the
targeter's tests and solver benchmark (``tests/envs/test_targeting.py``,
``experiments/benchmarks/targeting_solvers.py``) use it as a case where t0 has to move.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from ascent_gym.envs.physics.orbits import kepler_propagate
from ascent_gym.envs.physics.units import M_PER_KM
from ascent_gym.envs.targeting.constraints import Constraint, eccentricity_components
from ascent_gym.envs.targeting.problem import (
    Burn,
    MinmaxSettings,
    TargetingProblem,
    TargetingResult,
)
from ascent_gym.envs.targeting.solver import solve
from ascent_gym.envs.task.scenarios import SCENARIOS, Scenario

SCENARIO_NAME = "loi-tmx66180"
RCA_M = 2428.88e3
INCLINATION_RAD = math.radians(88.7)
#: Burn durations reproduced: the report's three Table I rows and one long burn (15 min).
DURATIONS_S = (5.0, 20.0, 60.0, 900.0)
#: Conventions for the ignition-time guess (module docstring): centre the burn's delta-v
#: (acceleration-weighted mean time) or its duration on the r = RCA crossing.
IGNITION_GUESSES = ("impulse_centroid", "midpoint")
#: The report's bound on the ignition-time shift from the initial guess, s.
REPORT_T0_SHIFT_BOUND_S = 0.4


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


def impulse_centroid_fraction(propellant_fraction: float) -> float:
    """Acceleration-weighted mean time of a constant-mass-flow burn, as a fraction of its length.

    A burn's delta-v arrives late because the mass falls: ``a = F / (m0 - mdot t)``. Its mean
    time ``int t a dt / int a dt`` is where an impulse of the same delta-v gives the same final
    state in a uniform field, so it is the point to put on the impulsive solution.

    Parameters
    ----------
    propellant_fraction : float
        ``mu = mdot T / m0``, in [0, 1).

    Returns
    -------
    float
        ``f = 1 / mu - 1 / ln(1 / (1 - mu))`` (1/2 for an impulse, -> 1 as ``mu`` -> 1).

    Raises
    ------
    ValueError
        If ``mu`` is outside [0, 1).
    """
    mu = propellant_fraction
    if not 0.0 <= mu < 1.0:
        raise ValueError(f"propellant_fraction = {mu!r} must be in [0, 1)")
    if mu < 1e-3:  # 1 / mu - 1 / L cancels; its series is exact to ~1e-11 here
        return 0.5 + mu / 12.0 + mu * mu / 24.0
    return 1.0 / mu - 1.0 / -math.log1p(-mu)


def ignition_guess_s(burn: Burn, mass_kg: float, convention: str = "impulse_centroid") -> float:
    """Initial ignition-time guess of a Table I row, s from the coast start.

    ``"impulse_centroid"`` puts the burn's acceleration-weighted mean time on the r = RCA crossing
    (``t_c - f T``, :func:`impulse_centroid_fraction`), where the minimum lies to first order;
    ``"midpoint"`` puts the burn's middle there (``t_c - T / 2``), 0.0221 T after it.

    Raises
    ------
    ValueError
        For an unknown convention or a burn without a duration.
    """
    if convention not in IGNITION_GUESSES:
        raise ValueError(f"ignition guess {convention!r}: one of {IGNITION_GUESSES}")
    if burn.duration_s is None:
        raise ValueError("ignition_guess_s needs a burn of known duration")
    t_c, duration = crossing_time_s(), burn.duration_s
    if convention == "midpoint":
        return t_c - 0.5 * duration
    fraction = impulse_centroid_fraction(burn.mass_flow_kg_s * duration / mass_kg)
    return t_c - fraction * duration


def loi_problem(
    burn_duration_s: float,
    budget_dv_m_s: float | None = None,
    integrator: str = "rk4",
    ignition_guess: str = "midpoint",
) -> TargetingProblem:
    """The Table I targeting problem for one burn duration and delta-v budget.

    ``ignition_guess`` is one of :data:`IGNITION_GUESSES`; the default ``"midpoint"`` is the
    targeter's tests' and benchmark's case, :func:`table_row` uses ``"impulse_centroid"``.
    """
    sc = _scenario()
    m0 = sc.vehicle.gross_mass_kg
    c_e = sc.vehicle.engine.exhaust_velocity_m_s
    dv = speed_difference_dv_m_s() if budget_dv_m_s is None else budget_dv_m_s
    mdot = m0 * (1.0 - math.exp(-dv / c_e)) / burn_duration_s
    burn = Burn(thrust_n=mdot * c_e, mass_flow_kg_s=mdot, duration_s=burn_duration_s)
    return TargetingProblem(
        mu_m3_s2=sc.body.mu_m3_s2,
        coast_state=sc.initial_cartesian_state(),
        burn=burn,
        constraints=(
            Constraint("inclination_rad", INCLINATION_RAD),
            Constraint("periapsis_radius_m", RCA_M),
            Constraint("min_eccentricity"),
        ),
        ignition_guess_s=ignition_guess_s(burn, m0, ignition_guess),
        pitch_guess_rad=math.pi,
        rk4_step_s=min(1.0, burn_duration_s / 20.0),
        integrator=integrator,
        min_radius_m=sc.body.radius_m,
    )


def exact_budget_dv_m_s(
    burn_duration_s: float,
    settings: MinmaxSettings | None = None,
    ignition_guess: str = "impulse_centroid",
) -> float:
    """Ideal delta-v at which the targeted burn reaches e = 0 (radial e-component sign change).

    Raises
    ------
    RuntimeError
        If no sign change is found within 64 m/s above the speed-difference budget.
    """
    base = speed_difference_dv_m_s()

    def radial_e(dv: float) -> float:
        res = solve(loi_problem(burn_duration_s, dv, ignition_guess=ignition_guess), settings)
        fs = res.integrated.final_state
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
    burn_duration_s: float,
    *,
    integrator: str = "rk4",
    with_exact_budget: bool = True,
    ignition_guess: str = "impulse_centroid",
) -> dict[str, float | int | bool | str]:
    """Target one duration; return the JSON row (public field names, degrees and km).

    ``t0_shift_s`` is the move from the row's own guess (``ignition_guess``, the report's "0.4
    s" quantity); ``t0_from_midpoint_s`` and ``t0_from_impulse_centroid_s`` measure the same
    solution from both conventions, and ``t0_from_crossing_s`` from the r = RCA crossing.
    """
    problem = loi_problem(burn_duration_s, integrator=integrator, ignition_guess=ignition_guess)
    res: TargetingResult = solve(problem)
    fs = res.integrated.final_state
    mu, m0 = problem.mu_m3_s2, problem.coast_state[6]
    r = np.array(fs[:3])
    p = res.integrated.elements.semi_latus_rectum_m if res.integrated.elements else math.nan
    row: dict[str, float | int | bool | str] = {
        "burn_duration_s": burn_duration_s,
        "inclination_deg": math.degrees(res.achieved["inclination_rad"]),
        "rca_km": res.achieved["periapsis_radius_m"] / M_PER_KM,
        "eccentricity": res.achieved["min_eccentricity"],
        "pitch_deg": math.degrees(math.remainder(res.pitch_rad, 2 * math.pi)),
        "yaw_deg": math.degrees(res.yaw_rad),
        "iterations": res.iterations,
        "function_evaluations": res.function_evaluations,
        "ignition_guess": ignition_guess,
        "t0_shift_s": res.ignition_time_s - problem.ignition_guess_s,
        "t0_from_midpoint_s": res.ignition_time_s - ignition_guess_s(problem.burn, m0, "midpoint"),
        "t0_from_impulse_centroid_s": res.ignition_time_s
        - ignition_guess_s(problem.burn, m0, "impulse_centroid"),
        "t0_from_crossing_s": res.ignition_time_s - crossing_time_s(),
        "converged": res.converged,
        "reason": res.reason,
        "periapsis_speed_km_s": math.sqrt(mu * p) / res.achieved["periapsis_radius_m"] / M_PER_KM,
        "mass_flow_kg_s": problem.burn.mass_flow_kg_s,
        "budget_dv_m_s": speed_difference_dv_m_s(),
        "impulsive_dv_m_s": impulsive_dv_m_s(),
        "burnout_radius_km": float(np.linalg.norm(r)) / M_PER_KM,
    }
    if with_exact_budget:
        exact = exact_budget_dv_m_s(burn_duration_s, ignition_guess=ignition_guess)
        row["exact_dv_m_s"] = exact
        row["gravity_loss_m_s"] = exact - impulsive_dv_m_s()
    return row


def reproduce_table(durations: Sequence[float] = DURATIONS_S, **kwargs: object) -> list[dict]:
    """Rows for each duration (see :func:`table_row`)."""
    return [table_row(d, **kwargs) for d in durations]  # type: ignore[arg-type]


def nominal_solution(
    burn_duration_s: float = 60.0, ignition_guess: str = "impulse_centroid"
) -> tuple[TargetingProblem, TargetingResult]:
    """Problem and converged solution of one row (default: the preset's 60 s burn)."""
    problem = loi_problem(burn_duration_s, ignition_guess=ignition_guess)
    return problem, solve(problem, require_converged=True)
