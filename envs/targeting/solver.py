"""The MINMAX damped least-squares iteration of Barbieri & Wyatt, NASA TM-X-66180 (1972).

Given a coast trajectory, an engine and a set of terminal constraints on the orbit after the
burn (:mod:`ascent_gym.envs.targeting.problem`), find the ignition time ``t0`` on the coast and
the thrust direction, held fixed in inertial space for the whole burn, that minimise the
weighted squared distance between the achieved and the desired constraint values.

Iteration (MINMAX)
------------------
The Jacobian ``G = dTheta/dy`` is formed by central differences (step
``cbrt(eps) * max(|y_k|, typical_k)``, scaling with the parameter) and the damped step is
``dy = (G^T W_a G + lambda W_b)^-1 G^T W_a (Theta_D - Theta)`` with ``W_b = diag(1 /
step_scale_k^2)``, ``lambda`` first raised until the step bound ``dy^T W_b dy <= S0`` holds. A step
is accepted only if the performance index ``J = (Theta_D - Theta)^T W_a (Theta_D - Theta)``
decreases; then ``lambda`` is divided by 10, otherwise multiplied by 10 and the step retried.

Two additions to the report's scheme, both compared with it on Table I in
``experiments/benchmarks/targeting_solvers.py``:

* Between central-difference Jacobians, ``G`` is updated by Broyden's rank-one formula from each
  accepted step (``MinmaxSettings.jacobian_update="broyden"``, the default; ``"none"`` is the
  plain scheme), which saves integrations on every row. A fresh central-difference Jacobian is
  formed when a step with an updated one fails, and always to confirm convergence.
* Convergence: every constraint with a tolerance is met and the decrease of ``J`` that the
  linear model promises within the step bound (at the least damping) is below
  ``max(stationary_rtol J, stationary_atol)``; without an objective, meeting the tolerances is
  enough. The least damping, not the current ``lambda``: that may still be large from far-away
  early steps and would promise too little, stopping long burns short of their minimum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ascent_gym.envs.targeting.constraints import (
    Constraint,
    eccentricity_components,
    residual_weights,
)
from ascent_gym.envs.targeting.flight import IntegratedBurn, integrate_burn
from ascent_gym.envs.targeting.problem import (
    CONTROL_NAMES,
    MinmaxSettings,
    TargetingProblem,
    TargetingResult,
)

#: Extra weight of the transverse eccentricity component in a ``min_eccentricity`` term. The
#: periapsis radius of a near-circular orbit, ``p / (1 + |e|)``, is strongly curved in ``e_t``
#: (curvature ~ r / |e_r|), so a Gauss-Newton model of an RCA constraint is only valid once
#: ``e_t`` is near zero. ``e_t`` (the flight-path angle at burnout) costs almost nothing to
#: null on short burns, so weighting it up leaves their minimiser in place but linearises RCA,
#: which cuts their iterations several-fold. Where it does move the minimiser (long burns),
#: :func:`solve` finishes with the unweighted index (see TRANSVERSE_SHARE_LIMIT).
TRANSVERSE_WEIGHT = 100.0
#: Above this share of the weighted index from the extra transverse weight, the two indices
#: disagree at the first-stage solution and :func:`solve` continues with the true one. The
#: short Table I burns stay an order of magnitude below it; the 900 s burn does not.
TRANSVERSE_SHARE_LIMIT = 1e-2
_LAMBDA_FLOOR = 1e-12
#: Relative central-difference step: ``cbrt(eps)`` balances truncation and rounding error.
_EPS3 = np.finfo(float).eps ** (1.0 / 3.0)


def _evaluate(
    problem: TargetingProblem, integrated: IntegratedBurn
) -> tuple[dict[str, float], np.ndarray]:
    """Achieved values and the weighted-problem residual vector (two rows for min e)."""
    assert integrated.elements is not None
    r, v = np.array(integrated.final_state[:3]), np.array(integrated.final_state[3:6])
    mu = problem.mu_m3_s2
    achieved = {c.name: c.value(integrated, r, v, mu) for c in problem.constraints}
    rows: list[float] = []
    for c in problem.constraints:
        if c.name == "min_eccentricity":
            e_r, e_t = eccentricity_components(r, v, mu)
            rows += [-e_r, -e_t]
        else:
            rows.append(c.residual(achieved[c.name]))
    return achieved, np.array(rows)


def residuals(problem: TargetingProblem, controls: np.ndarray) -> np.ndarray | None:
    """Residual rows ``Theta_D - Theta`` of one trajectory integration, or None if infeasible.

    ``controls`` is the full vector (t0, pitch, yaw, pitch rate). ``sqrt(residual_weights) *
    residuals`` is the vector whose squared norm is the performance index ``J``: the form other
    least-squares solvers take, so they can be compared on exactly this model.
    """
    integrated = integrate_burn(problem, np.asarray(controls, dtype=float))
    if not integrated.feasible:
        return None
    return _evaluate(problem, integrated)[1]


def solve(
    problem: TargetingProblem,
    settings: MinmaxSettings | None = None,
    *,
    require_converged: bool = False,
) -> TargetingResult:
    """Run the MINMAX iteration on ``problem``.

    With a ``min_eccentricity`` term it first iterates with the transverse eccentricity
    component weighted by :data:`TRANSVERSE_WEIGHT` (which linearises an RCA constraint
    quickly); if that weight still carries more than :data:`TRANSVERSE_SHARE_LIMIT` of the index
    at the solution, it continues from there with the true, unweighted index, so the solution
    minimises ``e`` itself. Counts and history cover both stages.

    Parameters
    ----------
    problem : TargetingProblem
        What to solve.
    settings : MinmaxSettings, optional
        Iteration knobs; defaults suit both the report's example and ascent burns.
    require_converged : bool
        Raise :class:`~ascent_gym.envs.targeting.problem.TargetingError` (naming the residuals)
        instead of returning an unconverged result.

    Returns
    -------
    TargetingResult
        The solution, or the best point with ``converged=False`` and the reason.
    """
    settings = settings or MinmaxSettings()
    if not any(c.name == "min_eccentricity" for c in problem.constraints):
        result = _iterate(problem, settings, problem.guess, 1.0)
    else:
        first = _iterate(problem, settings, problem.guess, TRANSVERSE_WEIGHT)
        result = first
        if first.converged and _transverse_share(problem, first) > TRANSVERSE_SHARE_LIMIT:
            start = np.array(
                [first.ignition_time_s, first.pitch_rad, first.yaw_rad, first.pitch_rate_rad_s]
            )
            second = _iterate(problem, settings, start, 1.0)
            merged = replace(
                second,
                iterations=first.iterations + second.iterations,
                function_evaluations=first.function_evaluations + second.function_evaluations,
                history=first.history + second.history[1:],
            )
            result = (
                merged
                if second.converged
                else replace(
                    first, reason=f"{first.reason}; the unweighted stage failed: {second.reason}"
                )
            )
    if result.integrated.feasible and result.achieved:
        # Report the true (unweighted) index whichever stage ended the iteration.
        rho = _evaluate(problem, result.integrated)[1]
        result = replace(result, performance_index=float(rho @ (residual_weights(problem) * rho)))
    return result.require_converged() if require_converged else result


def _transverse_share(problem: TargetingProblem, result: TargetingResult) -> float:
    """Fraction of the weighted ``J`` that the extra transverse weight contributes at ``result``."""
    fs = result.integrated.final_state
    _, e_t = eccentricity_components(np.array(fs[:3]), np.array(fs[3:6]), problem.mu_m3_s2)
    scale = next(
        c.scale / math.sqrt(c.weight) for c in problem.constraints if c.name == "min_eccentricity"
    )
    extra = (TRANSVERSE_WEIGHT - 1.0) * (e_t / scale) ** 2
    weighted = result.performance_index  # the first stage's own (weighted) index
    return extra / weighted if weighted > 0 else 0.0


# --- one MINMAX run --------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Setup:
    """What stays fixed during one run: the problem, the knobs and the weighting matrices."""

    problem: TargetingProblem
    settings: MinmaxSettings
    free: list[int]
    w_a: np.ndarray
    w_b: np.ndarray
    typical: np.ndarray
    row_of: list[Constraint]
    objectives: bool


@dataclass(eq=False)
class _State:
    """What one run changes: the current point and its evaluation, the damping, the counters."""

    y: np.ndarray
    integrated: IntegratedBurn
    achieved: dict[str, float]
    rho: np.ndarray
    psi: float
    lam: float
    nfev: int
    history: list[tuple[float, ...]]
    iterations: int = 0
    g: np.ndarray | None = None
    fresh: bool = False
    converged: bool = False
    reason: str = "maximum iterations reached"
    done: bool = False


@dataclass(frozen=True, eq=False)
class _Trial:
    """A point the step led to, kept apart until the index decrease decides on it."""

    y: np.ndarray
    integrated: IntegratedBurn
    achieved: dict[str, float] | None
    rho: np.ndarray | None
    psi: float


def _setup(problem: TargetingProblem, settings: MinmaxSettings, transverse_weight: float) -> _Setup:
    """Index the free controls and build ``W_a`` and ``W_b`` once, as the run only reads them."""
    free = [CONTROL_NAMES.index(f) for f in problem.free]
    scales = np.array(settings.step_scales)[free]
    return _Setup(
        problem=problem,
        settings=settings,
        free=free,
        w_a=np.diag(residual_weights(problem, transverse_weight)),
        w_b=np.diag(1.0 / scales**2),
        typical=np.array(settings.jacobian_typical)[free],
        row_of=[c for c in problem.constraints for _ in range(c.rows)],
        objectives=any(c.is_objective for c in problem.constraints),
    )


def _model(
    problem: TargetingProblem, y_full: np.ndarray
) -> tuple[IntegratedBurn, dict[str, float] | None, np.ndarray | None]:
    """One trajectory integration and its residuals: the model the iteration linearises.

    The caller counts it in ``nfev``, since every call costs an integration.
    """
    integrated = integrate_burn(problem, y_full)
    if not integrated.feasible:
        return integrated, None, None
    achieved, rho = _evaluate(problem, integrated)
    return integrated, achieved, rho


def _constraints_met(setup: _Setup, rho: np.ndarray) -> bool:
    """Whether every row with a tolerance is within it; objectives have no "met" threshold."""
    return all(c.is_objective or abs(r) <= c.scale for c, r in zip(setup.row_of, rho, strict=True))


def _jacobian(setup: _Setup, state: _State) -> np.ndarray | None:
    """Central differences of Theta (= -rho) at the current point; None if a probe is infeasible.

    Central differences err by O(h^2); the step ``cbrt(eps) * max(|y_k|, typical_k)`` balances
    that against rounding and scales with the parameter.
    """
    problem, y = setup.problem, state.y
    g = np.empty((len(state.rho), len(setup.free)))
    for j, k in enumerate(setup.free):
        h = _EPS3 * max(abs(y[k]), setup.typical[j])
        yp, ym = y.copy(), y.copy()
        yp[k] += h
        ym[k] -= h
        if k == 0:  # one-sided at a bound keeps the difference inside the allowed interval
            yp[0] = min(yp[0], problem.ignition_bounds_s[1])
            ym[0] = max(ym[0], problem.ignition_bounds_s[0])
        state.nfev += 1
        _, _, rp = _model(problem, yp)
        state.nfev += 1
        _, _, rm = _model(problem, ym)
        if rp is None or rm is None:
            return None
        g[:, j] = -(rp - rm) / (yp[k] - ym[k])
    return g


def _solve_damped(a: np.ndarray, b: np.ndarray, wb: np.ndarray, lam: float) -> np.ndarray:
    """The damped normal equations, solved by lstsq.

    lstsq gives the minimum-norm step if an undamped system is singular (a control that does
    not act on any residual, e.g. yaw in a planar problem).
    """
    return np.linalg.lstsq(a + lam * wb, b, rcond=None)[0]


def _bounded_step(
    setup: _Setup, state: _State, g: np.ndarray, lam: float
) -> tuple[np.ndarray, float]:
    """Damped step from the current point, with lambda raised until ``dy^T W_b dy <= S0``.

    An ignition time on a bound whose step points outwards is held there (its row and column
    dropped), so neither the step nor the promised decrease counts a move the bound would clip
    away.
    """
    settings, free, rho, y = setup.settings, setup.free, state.rho, state.y
    lo, hi = setup.problem.ignition_bounds_s
    keep = np.ones(len(free), dtype=bool)
    for _ in range(2):
        a = (g.T @ setup.w_a @ g)[np.ix_(keep, keep)]
        b = (g.T @ setup.w_a @ rho)[keep]
        wb = setup.w_b[np.ix_(keep, keep)]
        lam_k = lam
        part = _solve_damped(a, b, wb, lam_k)
        while float(part @ wb @ part) > settings.bound:
            lam_k = max(lam_k * settings.lambda_up, _LAMBDA_FLOOR)
            part = _solve_damped(a, b, wb, lam_k)
        dy = np.zeros(len(free))
        dy[keep] = part
        if (
            free[0] == 0
            and keep[0]
            and ((y[0] <= lo and dy[0] < 0.0) or (y[0] >= hi and dy[0] > 0.0))
        ):
            keep[0] = False
            continue
        return dy, lam_k
    return dy, lam_k


def _converged(setup: _Setup, state: _State) -> bool:
    """Whether the tolerances are met and the linear model promises no worthwhile decrease.

    The promise is judged at the least damping allowed, not at the current lambda, which may
    still be large from far-away early steps and would promise too little.
    """
    assert state.g is not None
    g, rho, psi, settings = state.g, state.rho, state.psi, setup.settings
    dy_best, _ = _bounded_step(setup, state, g, _LAMBDA_FLOOR)
    promised = psi - float((rho - g @ dy_best) @ setup.w_a @ (rho - g @ dy_best))
    return _constraints_met(setup, rho) and promised <= max(
        settings.stationary_rtol * psi, settings.stationary_atol
    )


def _try_step(setup: _Setup, state: _State) -> _Trial | None:
    """Damp the step until it lowers ``J``; None if the budget or the damping runs out first.

    With a Broyden-updated Jacobian the first failure returns at once: a stale ``G`` may be
    why, and refreshing it is cheaper than damping harder.
    """
    problem, settings, free = setup.problem, setup.settings, setup.free
    assert state.g is not None
    while state.nfev < settings.max_function_evaluations:
        dy, state.lam = _bounded_step(setup, state, state.g, state.lam)
        y_try = state.y.copy()
        y_try[free] += dy
        y_try[0] = min(max(y_try[0], problem.ignition_bounds_s[0]), problem.ignition_bounds_s[1])
        state.nfev += 1
        flown_t, achieved_t, rho_t = _model(problem, y_try)
        psi_t = float(rho_t @ setup.w_a @ rho_t) if rho_t is not None else math.inf
        if psi_t < state.psi:
            return _Trial(y_try, flown_t, achieved_t, rho_t, psi_t)
        if not state.fresh:
            return None
        state.lam *= settings.lambda_up
        if state.lam > 1e16:
            return None
    return None


def _no_step(setup: _Setup, state: _State) -> None:
    """No step lowers ``J``: refresh a stale Jacobian if the budget allows, else stop (why)."""
    settings = setup.settings
    if not state.fresh and state.nfev < settings.max_function_evaluations:
        state.g = None
        return
    state.done = True
    state.converged = _constraints_met(setup, state.rho)
    if state.converged:
        state.reason = "constraints met; objective stationary"
    elif state.nfev >= settings.max_function_evaluations:
        state.reason = "maximum function evaluations reached"
    else:
        state.reason = "no step decreases the performance index"


def _accept(setup: _Setup, state: _State, trial: _Trial) -> None:
    """Move to the trial point, update ``G`` by Broyden (no integration) and relax the damping.

    Without an objective, meeting every tolerance is the solution. With one, stationarity is
    judged at the next iteration from the promised decrease: an accepted step's own decrease
    can be small merely because lambda was still large.
    """
    settings = setup.settings
    state.iterations += 1
    step = (trial.y - state.y)[setup.free]
    if settings.jacobian_update == "broyden" and float(step @ step) > 0.0:
        assert trial.rho is not None and state.g is not None
        g = state.g
        state.g = g - np.outer((trial.rho - state.rho) + g @ step, step) / float(step @ step)
        state.fresh = False
    else:
        state.g = None
    assert trial.rho is not None and trial.achieved is not None
    state.y, state.integrated, state.achieved = trial.y, trial.integrated, trial.achieved
    state.rho, state.psi = trial.rho, trial.psi
    state.history.append((*state.y, state.psi))
    state.lam = max(state.lam * settings.lambda_down, _LAMBDA_FLOOR)
    if _constraints_met(setup, state.rho) and not setup.objectives:
        state.done, state.converged, state.reason = True, True, "constraints met"
    elif state.nfev >= settings.max_function_evaluations:
        state.done, state.reason = True, "maximum function evaluations reached"


def _step(setup: _Setup, state: _State) -> None:
    """One pass of the iteration: a Jacobian if needed, the convergence test, then a step."""
    if state.g is None:
        state.g = _jacobian(setup, state)
        state.fresh = True
        if state.g is None:
            state.done = True
            state.reason = "infeasible trajectory inside the finite-difference step"
            return
    if _converged(setup, state):
        if state.fresh:
            stationary = "; objective stationary" if setup.objectives else ""
            state.done, state.converged, state.reason = True, True, "constraints met" + stationary
            return
        state.g = None  # an updated Jacobian only suggests convergence: a fresh one confirms it
        return
    trial = _try_step(setup, state)
    if trial is None:
        _no_step(setup, state)
    else:
        _accept(setup, state, trial)


def _iterate(
    problem: TargetingProblem,
    settings: MinmaxSettings,
    start: np.ndarray,
    transverse_weight: float,
) -> TargetingResult:
    """One MINMAX run from ``start`` (full control vector) with the given ``W_a``."""
    setup = _setup(problem, settings, transverse_weight)
    y = np.array(start, dtype=float)
    integrated, achieved, rho = _model(problem, y)
    if rho is None or achieved is None:
        reason = f"initial guess infeasible: {integrated.reason}"
        return _result(problem, y, integrated, {}, 0, 1, False, reason, math.inf, ())
    psi = float(rho @ setup.w_a @ rho)
    state = _State(y, integrated, achieved, rho, psi, settings.initial_lambda, 1, [(*y, psi)])
    if _constraints_met(setup, rho) and not setup.objectives:
        state.converged, state.reason = True, "constraints met at guess"
    else:
        while state.iterations < settings.max_iterations and not state.done:
            _step(setup, state)
    return _result(
        problem,
        state.y,
        state.integrated,
        state.achieved,
        state.iterations,
        state.nfev,
        state.converged,
        state.reason,
        state.psi,
        tuple(state.history),
    )


def _result(
    problem: TargetingProblem,
    y: np.ndarray,
    integrated: IntegratedBurn,
    achieved: dict[str, float],
    iterations: int,
    nfev: int,
    converged: bool,
    reason: str,
    psi: float,
    history: tuple[tuple[float, ...], ...],
) -> TargetingResult:
    """Package a run's end point, with the residual of every constraint by name."""
    residuals = {
        c.name: (c.target - achieved[c.name] if c.is_objective else c.residual(achieved[c.name]))
        if achieved
        else math.nan
        for c in problem.constraints
    }
    return TargetingResult(
        ignition_time_s=float(y[0]),
        pitch_rad=float(y[1]),
        yaw_rad=float(y[2]),
        pitch_rate_rad_s=float(y[3]),
        direction=integrated.direction,
        integrated=integrated,
        achieved=dict(achieved or {}),
        residuals=residuals,
        iterations=iterations,
        function_evaluations=nfev,
        converged=converged,
        reason=reason,
        performance_index=psi,
        history=history,
    )
