import math

import numpy as np
import pytest

from ascent_gym.envs.targeting import solver
from ascent_gym.experiments.benchmarks import targeting_solvers as ts
from ascent_gym.experiments.targeting.loi import loi_problem


@pytest.fixture(scope="module")
def case_5s():
    return ts.benchmark_case("LOI 5 s", loi_problem(5.0))


def test_minmax_on_the_5s_row(case_5s):
    m = case_5s.minmax
    assert m.converged and m.met
    assert m.integrations <= ts.MAX_TABLE_I_INTEGRATIONS
    # The replayed count found MINMAX's final point, before its stopping integrations.
    assert m.to_reference is not None and m.to_reference <= m.integrations
    # Table I, 5 s row: e = 0.0006, pitch -178.50 deg; t0 moves a fraction of a second.
    assert m.residuals["min_eccentricity"] == pytest.approx(0.0006, abs=5e-5)
    assert m.pitch_deg == pytest.approx(-178.50, abs=0.05)
    assert abs(m.t0_shift_s) < 1.0


def test_every_least_squares_variant_runs_on_the_same_minimum(case_5s):
    m = case_5s.minmax
    runs = case_5s.runs[1:]
    assert [r.label for r in runs] == [v.label for v in ts.VARIANTS]
    assert not case_5s.skipped
    for r in runs:
        assert r.met, r.label
        # MINMAX stops on its transverse-weighted first stage here (the weight's share of J is
        # 2e-4, below TRANSVERSE_SHARE_LIMIT), 0.2 % above the unweighted minimum (e 6.01e-4
        # vs 6.00e-4); least_squares minimises the unweighted J directly.
        assert m.performance_index >= r.performance_index * (1 - 1e-9), r.label
        assert r.performance_index == pytest.approx(m.performance_index, rel=5e-3), r.label
        assert r.t0_shift_s == pytest.approx(m.t0_shift_s, abs=0.05), r.label
        assert r.to_reference is not None and r.to_reference <= r.integrations, r.label
        assert r.iterations_inferred == r.label.startswith("lm"), r.label
    by = {r.label: r for r in runs}
    for method in ("lm", "trf"):
        two, three = by[f"{method} x_scale=jac 2pt"], by[f"{method} x_scale=jac 3pt"]
        # Central differences cost 2 n integrations a Jacobian, forward differences n.
        assert three.integrations > two.integrations


def test_counting_residuals_counts_every_call_and_the_first_reach():
    problem = loi_problem(5.0)
    free = ts.free_indices(problem)
    x0 = problem.guess[free]
    f0 = ts.weighted_residuals(problem, problem.guess)
    counter = ts.CountingResiduals(problem, reference_j=float(f0 @ f0))
    np.testing.assert_array_equal(counter(x0), f0)
    assert counter.calls == 1 and counter.first_reach == 1 and counter.first_met is None
    counter(x0 + 1e-3)
    assert counter.calls == 2
    assert counter.best_j <= float(f0 @ f0)


def test_ascent_problem_and_lm_applicability():
    problem = ts.sivb_parking_problem()
    assert problem.free == ("ignition_time", "pitch", "pitch_rate")
    assert problem.ignition_bounds_s == (0.0, 600.0)
    assert solver.residuals(problem, problem.guess) is not None
    assert ts.applicability(problem, ts.Variant("trf", "jac")) == ""
    assert "bounds" in ts.applicability(problem, ts.Variant("lm", "jac"))


def test_verdict_states_both_targets(case_5s):
    text = ts.verdict([case_5s])
    assert "LOI 5 s: (1) PASS" in text
    assert "(2) " in text and "Verdict:" in text
    table = ts.format_case(case_5s)
    assert "MINMAX (targeting.solve)" in table and "to J*" in table
    assert not math.isnan(case_5s.initial_j)
