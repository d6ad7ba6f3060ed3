"""Benchmark: the MINMAX targeter against ``scipy.optimize.least_squares`` on the same model.

Method
------
Every solver sees the same problem and the same model: the free controls of the problem
(``problem.free``, indices into :data:`ascent_gym.envs.targeting.problem.CONTROL_NAMES`),
starting at
``problem.guess``, and the weighted residual vector
``sqrt(residual_weights(problem)) * residuals(problem, controls)`` (a constant vector of
:data:`INFEASIBLE_RESIDUAL` where the trajectory is infeasible), whose squared norm is MINMAX's
performance index ``J``. The problems are the four lunar-orbit-insertion rows of
:mod:`ascent_gym.experiments.targeting.loi` (5, 20, 60 s: the report's Table I; 900 s: a long burn)
and one
ascent burn (S-IVB first burn to a 185 km parking orbit, cutoff rule, free pitch rate).

* MINMAX: :func:`ascent_gym.envs.targeting.solver.solve` with the project's settings (default
for the
  insertion problems; ``step_scales=(20, 0.1, 0.1, 1e-3)`` for the ascent). Its iterations are
  ``result.iterations`` and its integrations ``result.function_evaluations`` (central-difference
  Jacobians included).
* ``least_squares`` with ``method="lm"`` and ``method="trf"``, each with ``x_scale=1.0`` (no
  scaling; passed explicitly, since scipy >= 1.16 defaults ``lm`` to ``"jac"``) and
  ``x_scale="jac"``: four variants, each with the default ``jac="2-point"`` (forward
  differences) and again with ``jac="3-point"`` (central differences, like MINMAX). Default
  tolerances. Bounds on ``t0`` are given where the problem has them (``trf`` only: ``lm`` takes
  no bounds, and needs at least as many residuals as unknowns, so it sits the ascent out).
  Iterations are ``njev``; scipy reports none for ``lm`` with finite differences, so there it is
  inferred as ``(integrations - nfev) / (probes per Jacobian)`` and marked ``~``.

Integrations are counted by a wrapper around the residual function that counts every call,
finite-difference probes included; for MINMAX, by wrapping ``solver.integrate_burn`` for the
duration of the solve (cross-checked against ``function_evaluations``) and replaying the
recorded controls through the same wrapper afterwards (uncounted, untimed). The wrapper tracks the
best ``J`` seen; the key figure, ``to J*``, is the number of integrations after which a solver has
first evaluated a point with ``J <= J*`` (to 1e-9 relative), ``J*`` being MINMAX's final ``J``. For
MINMAX itself that is when it first evaluated its final point (or a probe as good), before the
integrations it spends confirming that it has stopped. ``to met`` is the same count for the
first point that meets every constraint tolerance (objectives have none). Residuals are in
natural units (inclination in deg, radii and semi-major axis in m, and the achieved eccentricity
``e`` for ``min_eccentricity``), with the ignition-time shift from the guess (``t0`` is weakly
observable from (i, RCA, e)), the final pitch and the wall time of the solve (one run each:
timings are indicative).

Run: ``python -m ascent_gym.experiments.benchmarks.targeting_solvers [--no-ascent]``
(under 10 s on one core).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import OptimizeResult, least_squares

from ascent_gym.envs.targeting import solver
from ascent_gym.envs.targeting.constraints import Constraint, residual_weights
from ascent_gym.envs.targeting.flight import IntegratedBurn
from ascent_gym.envs.targeting.problem import (
    CONTROL_NAMES,
    Burn,
    MinmaxSettings,
    TargetingProblem,
    TargetingResult,
)
from ascent_gym.envs.task.scenarios import SCENARIOS
from ascent_gym.experiments.benchmarks.machine import require_counts
from ascent_gym.experiments.targeting.loi import DURATIONS_S, loi_problem

#: Weighted residual returned, per row, for an infeasible trajectory: far above any ``J`` a
#: feasible point of these problems has (the worst guess has ``J`` ~ 4e8, this gives ~ 1e12).
INFEASIBLE_RESIDUAL = 1e6
#: ``J <= J* (1 + REACH_RTOL)`` counts as reaching ``J*``: MINMAX's ``J`` and the same point's
#: squared residual norm differ in the last bits, which would otherwise decide the comparison.
REACH_RTOL = 1e-9
#: Table I rows, on which the targets are stated.
TABLE_I_DURATIONS_S = (5.0, 20.0, 60.0)
#: Target: MINMAX converges within this many integrations on each Table I row.
MAX_TABLE_I_INTEGRATIONS = 60
#: MINMAX settings of the ascent problem.
ASCENT_SETTINGS = MinmaxSettings(step_scales=(20.0, 0.1, 0.1, 1e-3))
ASCENT_SCENARIO = "sivb-parking185"

_STATUS = {
    -1: "bad input",
    0: "max nfev",
    1: "gtol",
    2: "ftol",
    3: "xtol",
    4: "ftol+xtol",
}
_LABELS = {
    "inclination_rad": "di deg",
    "periapsis_radius_m": "drp m",
    "semi_major_axis_m": "da m",
    "min_eccentricity": "e",
}


@dataclass(frozen=True)
class Variant:
    """One ``least_squares`` configuration.

    Parameters
    ----------
    method : str
        ``"lm"`` or ``"trf"``.
    x_scale : str or float
        ``"jac"`` or ``1.0`` (no scaling).
    jac : str
        ``"2-point"`` (scipy's default) or ``"3-point"``.
    """

    method: str
    x_scale: str | float
    jac: str = "2-point"

    @property
    def label(self) -> str:
        """Short name for the tables."""
        scale = "jac" if self.x_scale == "jac" else "1"
        return f"{self.method} x_scale={scale} {self.jac[0]}pt"


#: The four variants of the brief, each with forward (2-point) then central (3-point) differences.
VARIANTS = tuple(
    Variant(method, x_scale, jac)
    for jac in ("2-point", "3-point")
    for method in ("lm", "trf")
    for x_scale in (1.0, "jac")
)


@dataclass(frozen=True)
class Run:
    """Outcome of one solver on one problem.

    Attributes
    ----------
    label : str
        Solver name.
    converged : bool
        The solver's own verdict (MINMAX ``converged``; ``least_squares`` ``success``).
    met : bool
        Every constraint with a tolerance is within it at the final point.
    stop : str
        Why it stopped (MINMAX reason, shortened; ``least_squares`` status).
    iterations : int
        MINMAX accepted steps; ``least_squares`` Jacobian evaluations.
    iterations_inferred : bool
        ``iterations`` was inferred from the call count (``lm``).
    integrations : int
        Trajectory integrations, finite-difference probes included.
    to_reference : int or None
        Integrations until a point with ``J <= J*`` (MINMAX's final ``J``) was first evaluated;
        None if never, or (MINMAX) if the count could not be taken.
    to_met : int or None
        Integrations until a point meeting every tolerance was first evaluated; None if never.
    performance_index : float
        Final ``J``.
    residuals : dict
        Final residual per constraint, natural units (``e`` itself for ``min_eccentricity``).
    t0_shift_s : float
        Final ignition time minus the guess, s.
    pitch_deg : float
        Final pitch in (-180, 180], deg.
    wall_s : float
        Wall time of the solve, s.
    infeasible : int
        Integrations that returned an infeasible trajectory.
    """

    label: str
    converged: bool
    met: bool
    stop: str
    iterations: int
    iterations_inferred: bool
    integrations: int
    to_reference: int | None
    to_met: int | None
    performance_index: float
    residuals: dict[str, float]
    t0_shift_s: float
    pitch_deg: float
    wall_s: float
    infeasible: int = 0


@dataclass
class Case:
    """All runs on one problem.

    Attributes
    ----------
    name : str
        Problem name.
    problem : TargetingProblem
        The problem.
    initial_j : float
        ``J`` at the guess.
    runs : list of Run
        MINMAX first, then the ``least_squares`` variants that apply.
    skipped : list of str
        Variants that do not apply, with the reason.
    """

    name: str
    problem: TargetingProblem
    initial_j: float
    runs: list[Run] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)

    @property
    def minmax(self) -> Run:
        """The MINMAX run."""
        return self.runs[0]

    @property
    def table_i(self) -> bool:
        """Whether this is one of the report's Table I rows."""
        return self.name in {_loi_name(d) for d in TABLE_I_DURATIONS_S}


def _loi_name(duration_s: float) -> str:
    return f"LOI {duration_s:g} s"


def sivb_parking_problem() -> TargetingProblem:
    """The S-IVB first burn into the 185 km parking orbit, free t0, pitch and pitch rate."""
    sc = SCENARIOS[ASCENT_SCENARIO]
    engine, body = sc.vehicle.engine, sc.body
    rp = sc.target.periapsis_radius_m(body)
    ra = sc.target.apoapsis_radius_m(body)
    return TargetingProblem(
        mu_m3_s2=body.mu_m3_s2,
        coast_state=sc.initial_cartesian_state(),
        burn=Burn(
            engine.thrust_n,
            engine.mass_flow_kg_s,
            cutoff=sc.cutoff_rule,
            max_duration_s=sc.vehicle.burn_time_s,
        ),
        constraints=(
            Constraint("periapsis_radius_m", rp),
            Constraint("semi_major_axis_m", 0.5 * (rp + ra)),
        ),
        ignition_guess_s=0.0,
        pitch_guess_rad=0.4,
        pitch_rate_guess_rad_s=-1.5e-3,
        free=("ignition_time", "pitch", "pitch_rate"),
        ignition_bounds_s=(0.0, 600.0),
        min_radius_m=body.radius_m,
    )


def free_indices(problem: TargetingProblem) -> list[int]:
    """Indices of the free controls in the full vector (t0, pitch, yaw, pitch rate)."""
    return [CONTROL_NAMES.index(f) for f in problem.free]


def full_controls(problem: TargetingProblem, x: np.ndarray) -> np.ndarray:
    """The full control vector with the free entries set to ``x``."""
    y = problem.guess.astype(float)
    y[free_indices(problem)] = x
    return y


def weighted_residuals(problem: TargetingProblem, controls: np.ndarray) -> np.ndarray:
    """``sqrt(W_a) * (Theta_D - Theta)`` at full ``controls``; a large constant if infeasible."""
    sw = np.sqrt(residual_weights(problem))
    rho = solver.residuals(problem, controls)
    return np.full(sw.shape, INFEASIBLE_RESIDUAL) if rho is None else sw * rho


class CountingResiduals:
    """The ``least_squares`` residual function, counting calls and tracking the best ``J``.

    Parameters
    ----------
    problem : TargetingProblem
        The problem.
    reference_j : float
        ``J*``: the call count at which ``J <= J*`` is first seen is kept in ``first_reach``;
        the count at which every tolerance is first met, in ``first_met``.
    """

    def __init__(self, problem: TargetingProblem, reference_j: float) -> None:
        self.problem = problem
        self.reference_j = reference_j
        self.sqrt_w = np.sqrt(residual_weights(problem))
        self.calls = 0
        self.infeasible = 0
        self.best_j = math.inf
        self.first_reach: int | None = None
        self.first_met: int | None = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Weighted residuals at free controls ``x`` (one trajectory integration)."""
        self.calls += 1
        rho = solver.residuals(self.problem, full_controls(self.problem, x))
        if rho is None:
            self.infeasible += 1
            return np.full(self.sqrt_w.shape, INFEASIBLE_RESIDUAL)
        f = self.sqrt_w * rho
        j = float(f @ f)
        self.best_j = min(self.best_j, j)
        if self.first_reach is None and j <= self.reference_j * (1.0 + REACH_RTOL):
            self.first_reach = self.calls
        if self.first_met is None and tolerances_met(self.problem, rho):
            self.first_met = self.calls
        return f


def tolerances_met(problem: TargetingProblem, rho: np.ndarray) -> bool:
    """Whether every constraint with a tolerance is within it (objectives have none)."""
    rows = [c for c in problem.constraints for _ in range(c.rows)]
    return all(c.is_objective or abs(r) <= c.scale for c, r in zip(rows, rho, strict=True))


def natural_residuals(problem: TargetingProblem, controls: np.ndarray) -> tuple[dict, bool]:
    """Residual per constraint in natural units, and whether every tolerance is met.

    Angles in deg, lengths in m; ``min_eccentricity`` gives the achieved ``e``.
    """
    rho = solver.residuals(problem, controls)
    if rho is None:
        return {c.name: math.nan for c in problem.constraints}, False
    out: dict[str, float] = {}
    k = 0
    for c in problem.constraints:
        rows = rho[k : k + c.rows]
        k += c.rows
        if c.name == "min_eccentricity":
            out[c.name] = float(math.hypot(*rows))
        else:
            out[c.name] = math.degrees(rows[0]) if c.name.endswith("_rad") else float(rows[0])
    return out, tolerances_met(problem, rho)


@contextlib.contextmanager
def _counting_integrations() -> Iterator[list[np.ndarray]]:
    """Record the controls of every ``integrate_burn`` call the solver makes inside the block."""
    calls: list[np.ndarray] = []
    original = solver.integrate_burn

    def counted(problem: TargetingProblem, controls: np.ndarray) -> IntegratedBurn:
        calls.append(np.array(controls, dtype=float))
        return original(problem, controls)

    solver.integrate_burn = counted
    try:
        yield calls
    finally:
        solver.integrate_burn = original


def _shorten(reason: str) -> str:
    return reason.replace("constraints met", "met").replace("objective stationary", "stationary")


def _timed(solve: Callable[[], object], repeats: int) -> tuple[object, float]:
    """The first call's result and the best wall time of ``repeats`` calls."""
    best, first = math.inf, None
    for k in range(max(1, repeats)):
        start = time.perf_counter()
        out = solve()
        best = min(best, time.perf_counter() - start)
        first = out if k == 0 else first
    return first, best


def run_minmax(
    problem: TargetingProblem, settings: MinmaxSettings | None = None, repeats: int = 1
) -> tuple[Run, TargetingResult]:
    """Solve with MINMAX; the run and the full result (wall time: best of ``repeats``)."""
    with _counting_integrations() as calls:
        start = time.perf_counter()
        res = solver.solve(problem, settings)
        wall = time.perf_counter() - start
    if repeats > 1:
        wall = min(wall, _timed(lambda: solver.solve(problem, settings), repeats - 1)[1])
    y = np.array([res.ignition_time_s, res.pitch_rad, res.yaw_rad, res.pitch_rate_rad_s])
    # Replay MINMAX's evaluations through the counter (uncounted, untimed) for "to J*" and
    # "to met"; skipped if the recorded calls are not MINMAX's own count.
    replay = CountingResiduals(problem, res.performance_index)
    if len(calls) == res.function_evaluations:
        free = free_indices(problem)
        for c in calls:
            replay(c[free])
    resid, met = natural_residuals(problem, y)
    run = Run(
        label="MINMAX (targeting.solve)",
        converged=res.converged,
        met=met,
        stop=_shorten(res.reason),
        iterations=res.iterations,
        iterations_inferred=False,
        integrations=res.function_evaluations,
        to_reference=replay.first_reach,
        to_met=replay.first_met,
        performance_index=res.performance_index,
        residuals=resid,
        t0_shift_s=res.ignition_time_s - problem.ignition_guess_s,
        pitch_deg=math.degrees(math.remainder(res.pitch_rad, 2.0 * math.pi)),
        wall_s=wall,
    )
    return run, res


def _bounds(problem: TargetingProblem) -> tuple[np.ndarray, np.ndarray]:
    free = free_indices(problem)
    lo = np.full(len(free), -np.inf)
    hi = np.full(len(free), np.inf)
    if 0 in free:
        lo[free.index(0)], hi[free.index(0)] = problem.ignition_bounds_s
    return lo, hi


def applicability(problem: TargetingProblem, variant: Variant) -> str:
    """'' if ``variant`` applies to ``problem``, else why not."""
    if variant.method != "lm":
        return ""
    why = []
    lo, hi = _bounds(problem)
    if np.isfinite(lo).any() or np.isfinite(hi).any():
        why.append("lm takes no bounds (t0 is bounded)")
    if len(residual_weights(problem)) < len(problem.free):
        why.append("lm needs at least as many residuals as unknowns")
    return "; ".join(why)


def run_least_squares(
    problem: TargetingProblem, variant: Variant, reference_j: float, repeats: int = 1
) -> Run:
    """Solve with one ``least_squares`` variant, counting integrations against ``J*``.

    The counts are those of the first solve; the wall time is the best of ``repeats``.
    """
    counters: list[CountingResiduals] = []
    free = free_indices(problem)

    def solve() -> OptimizeResult:
        counters.append(CountingResiduals(problem, reference_j))
        return least_squares(
            counters[-1],
            problem.guess[free].astype(float),
            jac=variant.jac,
            bounds=_bounds(problem),
            method=variant.method,
            x_scale=variant.x_scale,
        )

    res, wall = _timed(solve, repeats)
    assert isinstance(res, OptimizeResult)
    fun = counters[0]
    probes = len(free) * (2 if variant.jac == "3-point" else 1)
    inferred = res.njev is None
    iterations = (fun.calls - res.nfev) // probes if inferred else int(res.njev)
    y = full_controls(problem, res.x)
    resid, met = natural_residuals(problem, y)
    return Run(
        label=variant.label,
        converged=bool(res.success),
        met=met,
        stop=f"{res.status} {_STATUS.get(res.status, '?')}",
        iterations=int(iterations),
        iterations_inferred=inferred,
        integrations=fun.calls,
        to_reference=fun.first_reach,
        to_met=fun.first_met,
        performance_index=float(res.fun @ res.fun),
        residuals=resid,
        t0_shift_s=float(y[0] - problem.ignition_guess_s),
        pitch_deg=math.degrees(math.remainder(float(y[1]), 2.0 * math.pi)),
        wall_s=wall,
        infeasible=fun.infeasible,
    )


def benchmark_case(
    name: str,
    problem: TargetingProblem,
    settings: MinmaxSettings | None = None,
    variants: Sequence[Variant] = VARIANTS,
    repeats: int = 1,
) -> Case:
    """MINMAX, then every applicable ``least_squares`` variant, on one problem.

    Wall times are the best of ``repeats`` solves.
    """
    f0 = weighted_residuals(problem, problem.guess)
    case = Case(name, problem, float(f0 @ f0))
    minmax, _ = run_minmax(problem, settings, repeats)
    case.runs.append(minmax)
    for v in variants:
        why = applicability(problem, v)
        if why:
            case.skipped.append(f"{v.label}: {why}")
        else:
            case.runs.append(run_least_squares(problem, v, minmax.performance_index, repeats))
    return case


def format_case(case: Case) -> str:
    """The table of one problem."""
    names = [c.name for c in case.problem.constraints]
    head = (
        f"{'solver':<26} {'conv':>4} {'met':>3} {'stop':<16} {'iter':>4} {'integ':>5} "
        f"{'to J*':>5} {'to met':>6} {'J':>13} "
        + " ".join(f"{_LABELS.get(n, n):>10}" for n in names)
        + f" {'dt0 s':>9} {'pitch deg':>10} {'wall ms':>8}"
    )
    ref = case.minmax.performance_index
    lines = [
        f"== {case.name}: free {', '.join(case.problem.free)}; J at guess {case.initial_j:.4g};"
        f" J* = MINMAX final J = {ref:.8g}",
        head,
        "-" * len(head),
    ]
    for r in case.runs:
        it = f"~{r.iterations}" if r.iterations_inferred else str(r.iterations)
        reach = _reach(r)
        to_met = "never" if r.to_met is None else str(r.to_met)
        vals = " ".join(_fmt_residual(n, r.residuals[n]) for n in names)
        lines.append(
            f"{r.label:<26} {_yn(r.converged):>4} {_yn(r.met):>3} {r.stop[:16]:<16} {it:>4} "
            f"{r.integrations:>5} {reach:>5} {to_met:>6} {r.performance_index:>13.8g} {vals} "
            f"{r.t0_shift_s:>+9.4f} {r.pitch_deg:>10.4f} {1e3 * r.wall_s:>8.1f}"
        )
    lines += [f"   n/a  {s}" for s in case.skipped]
    infeasible = [f"{r.label} ({r.infeasible})" for r in case.runs if r.infeasible]
    if infeasible:
        lines.append("   infeasible integrations: " + ", ".join(infeasible))
    return "\n".join(lines)


def _yn(flag: bool) -> str:
    return "yes" if flag else "no"


def _fmt_residual(name: str, value: float) -> str:
    if name == "min_eccentricity":
        return f"{value:>10.6f}"
    return f"{value:>+10.2e}" if name.endswith("_rad") else f"{value:>+10.4f}"


def _least_squares_runs(case: Case, jac: str | None = None) -> list[Run]:
    return [r for r in case.runs[1:] if jac is None or r.label.endswith(jac)]


def _reach(r: Run) -> str:
    return "never" if r.to_reference is None else str(r.to_reference)


def _reaches_first(r: Run, m: Run) -> bool:
    """Whether ``r`` reached J* in no more integrations than MINMAX (``m``) did."""
    ref = m.integrations if m.to_reference is None else m.to_reference
    return r.to_reference is not None and r.to_reference <= ref


def _moves_more(r: Run, m: Run) -> bool:
    """Whether ``r`` moved t0 clearly further than MINMAX (10% and 1 ms)."""
    return abs(r.t0_shift_s) > 1.1 * abs(m.t0_shift_s) + 1e-3


def verdict(cases: Sequence[Case]) -> str:
    """Targets and a short verdict, computed from the runs."""
    out: list[str] = [
        f"Targets (Table I rows): (1) MINMAX converges in <= {MAX_TABLE_I_INTEGRATIONS} "
        "integrations; (2) MINMAX needs fewer integrations than least_squares to reach J* "
        "(MINMAX counted to the first evaluation of its final point; a tie is a fail)."
    ]
    for c in (c for c in cases if c.table_i):
        m = c.minmax
        ok1 = m.converged and m.integrations <= MAX_TABLE_I_INTEGRATIONS
        ls = _least_squares_runs(c)
        beaten = [r.label for r in ls if _reaches_first(r, m)]
        out.append(
            f"  {c.name}: (1) {'PASS' if ok1 else 'FAIL'}: {m.integrations} integrations, "
            f"converged {_yn(m.converged)}. (2) {'PASS' if not beaten else 'FAIL'}: MINMAX "
            f"{m.to_reference}; least_squares " + ", ".join(f"{r.label} {_reach(r)}" for r in ls)
        )
    out += ["", "Verdict:", "  " + _summary(cases)]
    out += ["  " + _case_verdict(c) for c in cases]
    return "\n".join(out)


def _summary(cases: Sequence[Case]) -> str:
    """One paragraph over all cases."""
    text: list[str] = []
    for jac, what in (
        ("2pt", "forward differences (scipy's default)"),
        ("3pt", "central differences (like MINMAX)"),
    ):
        faster = [
            c.name
            for c in cases
            if any(_reaches_first(r, c.minmax) for r in _least_squares_runs(c, jac))
        ]
        slower = [c.name for c in cases if c.name not in faster]
        text.append(
            f"With {what}, the best least_squares variant reaches J* in no more integrations "
            f"than MINMAX on {_names(faster)}; MINMAX is first on {_names(slower)}."
        )
    failed = sorted({r.label for c in cases for r in _least_squares_runs(c) if not r.met})
    if failed:
        where = [c.name for c in cases if any(not r.met for r in _least_squares_runs(c))]
        text.append(
            f"Variants that end with a tolerance unmet somewhere ({_names(where)}): "
            f"{', '.join(failed)}; MINMAX meets every tolerance on every case: "
            f"{_yn(all(c.minmax.met for c in cases))}."
        )
    lower = [c.name for c in cases if _lower(c)]
    if lower:
        text.append(f"least_squares ends at a lower J than MINMAX on {_names(lower)}.")
    more = [c.name for c in cases if any(_moves_more(r, c.minmax) for r in _least_squares_runs(c))]
    text.append(f"least_squares moves t0 clearly further than MINMAX on {_names(more)}.")
    return " ".join(text)


def _names(names: Sequence[str]) -> str:
    return ", ".join(names) if names else "none"


def _lower(c: Case) -> list[Run]:
    m = c.minmax
    return [
        r for r in _least_squares_runs(c) if r.performance_index < m.performance_index * (1 - 1e-3)
    ]


def _case_verdict(c: Case) -> str:
    m = c.minmax
    parts = [
        f"{c.name}: MINMAX stops after {m.integrations} integrations (J* first at "
        f"{'?' if m.to_reference is None else m.to_reference})."
    ]
    for jac in ("2pt", "3pt"):
        runs = _least_squares_runs(c, jac)
        if not runs:
            continue
        reached = [r for r in runs if r.to_reference is not None]
        s = f" {jac}: {len(reached)}/{len(runs)} variants reach J*"
        if reached:
            best = min(reached, key=lambda r: r.to_reference or 0)
            s += f", fastest {best.label} at {best.to_reference}"
            s += f" (stops at {best.integrations})"
        parts.append(s + ".")
    met = [r for r in _least_squares_runs(c) if r.to_met is not None]
    if met:
        best = min(met, key=lambda r: r.to_met or 0)
        parts.append(
            f" Tolerances first met: MINMAX at {m.to_met}, least_squares fastest at "
            f"{best.to_met} ({best.label})."
        )
    lower = _lower(c)
    if lower:
        best = min(lower, key=lambda r: r.performance_index)
        pct = 100 * (1 - best.performance_index / m.performance_index)
        parts.append(
            f" Lower final J than MINMAX: {best.performance_index:.6g} ({pct:.1f}% lower, "
            f"{best.label}; {len(lower)}/{len(_least_squares_runs(c))} variants)"
            + (
                "; MINMAX stops as soon as every tolerance is met (no objective here)."
                if not any(k.is_objective for k in c.problem.constraints)
                else "."
            )
        )
    worse = [
        r.label for r in _least_squares_runs(c) if r.performance_index > 2 * m.performance_index
    ]
    if worse:
        parts.append(f" Ending above twice MINMAX's J: {', '.join(worse)}.")
    shifts = [abs(r.t0_shift_s) for r in _least_squares_runs(c)]
    if shifts:
        more = sum(_moves_more(r, m) for r in _least_squares_runs(c))
        parts.append(
            f" |t0 shift|: MINMAX {abs(m.t0_shift_s):.3f} s, least_squares "
            f"{min(shifts):.3f}-{max(shifts):.3f} s ({more}/{len(shifts)} clearly further)."
        )
    return "".join(parts)


def run_all(
    durations: Sequence[float] = DURATIONS_S, ascent: bool = True, repeats: int = 1
) -> list[Case]:
    """Every case: the insertion rows, then (optionally) the ascent."""
    solver.residuals(loi_problem(5.0), loi_problem(5.0).guess)  # warm-up, untimed
    cases = [benchmark_case(_loi_name(d), loi_problem(d), repeats=repeats) for d in durations]
    if ascent:
        cases.append(
            benchmark_case(
                "ascent sivb-parking185", sivb_parking_problem(), ASCENT_SETTINGS, repeats=repeats
            )
        )
    return cases


def main(argv: Sequence[str] | None = None) -> None:
    """Run the comparison and print the tables, targets and verdict."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--durations", type=float, nargs="+", default=list(DURATIONS_S), help="LOI burns, s"
    )
    parser.add_argument("--no-ascent", action="store_true", help="skip the ascent problem")
    parser.add_argument("--repeats", type=int, default=3, help="wall time: best of N solves")
    args = parser.parse_args(argv)
    require_counts(parser, args, "repeats")
    start = time.perf_counter()
    cases = run_all(args.durations, ascent=not args.no_ascent, repeats=args.repeats)
    print(
        "MINMAX vs scipy.optimize.least_squares, same model and weights.\n"
        "integ: trajectory integrations, finite-difference probes included; to J*: "
        "integrations until J <= MINMAX's final J was first evaluated; to met: until every "
        "tolerance was first met;\niter: MINMAX steps or least_squares njev (~: inferred for "
        "lm); conv: the solver's own verdict; met: every tolerance met at the end; 2pt/3pt: "
        f"forward/central differences;\nwall: best of {args.repeats} solves.\n"
    )
    for c in cases:
        print(format_case(c))
        print()
    print(verdict(cases))
    print(f"\ntotal runtime {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
