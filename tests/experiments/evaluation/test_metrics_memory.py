"""The blocked bootstrap: the same intervals as all resamples at once, in bounded memory."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from ascent_gym.experiments.evaluation import metrics
from ascent_gym.experiments.evaluation.metrics import (
    BOOTSTRAP_RESAMPLES,
    BOOTSTRAP_SEED,
    paired_comparison,
    percentile,
    summarize,
)


def _summarize_all_at_once(values):
    """The bootstrap as it was before blocking: the whole (resamples, n) matrix at once."""
    x = np.asarray(values, dtype=float)
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    samples = x[rng.integers(0, x.size, size=(BOOTSTRAP_RESAMPLES, x.size))]
    out = {}
    for name, stat in metrics._STATISTICS.items():
        out[name] = stat(x)
        with np.errstate(invalid="ignore"):
            boot = metrics._ROW_STATISTICS[name](samples)
        out[f"{name}_ci95"] = [float(percentile(boot, 2.5)), float(percentile(boot, 97.5))]
    out["ci95"] = out["median_ci95"]
    return out


def _paired_all_at_once(a, b):
    with np.errstate(invalid="ignore"):
        d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    finite = np.where(np.isnan(d), 0.0, d)
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    medians = np.median(finite[rng.integers(0, d.size, size=(BOOTSTRAP_RESAMPLES, d.size))], 1)
    return [float(percentile(medians, 2.5)), float(percentile(medians, 97.5))]


def _data(n: int, seed: int) -> np.ndarray:
    x = np.random.default_rng(seed).lognormal(0.0, 1.5, n)
    x[:: max(1, n // 7)] = np.inf  # escapes: infinite errors are legitimate samples
    return x


@pytest.mark.parametrize("n", [1, 2, 5, 63, 64, 65, 301])
def test_the_blocked_bootstrap_equals_the_all_at_once_one_bit_for_bit(n):
    for x in (_data(n, n), np.random.default_rng(n).normal(3.0, 1.0, n)):
        assert summarize(x) == _summarize_all_at_once(x)  # == on floats: bit for bit
    b = np.random.default_rng(n + 1).lognormal(0.0, 1.0, n)
    b[0] = np.inf
    assert paired_comparison(_data(n, n), b)["ci95"] == _paired_all_at_once(_data(n, n), b)


def test_an_infinite_sample_reaches_the_upper_intervals():
    x = np.concatenate([np.linspace(0.1, 2.0, 90), np.full(10, np.inf)])
    s = summarize(x)
    assert s["max"] == np.inf and s["max_ci95"][1] == np.inf
    assert np.isfinite(s["median_ci95"]).all()
    assert s == _summarize_all_at_once(x)


def test_one_summary_peaks_at_a_few_kilobytes_per_episode():
    n = 4000
    x = np.random.default_rng(0).lognormal(0.0, 1.0, n)
    tracemalloc.start()
    try:
        summarize(x)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # measured 1.8 kB per episode blocked; all at once, 32 kB (index, sample and sorted copies
    # of the whole 2000 x n matrix)
    assert peak / n < 4096, peak / n


def _peak_bytes(n: int, folder) -> int:
    """Peak traced memory of evaluating, writing and reading back a mass-law suite of ``n``."""
    from ascent_gym.experiments.evaluation.protocol import evaluate
    from ascent_gym.experiments.evaluation.results_files import read_results, write_results
    from ascent_gym.experiments.evaluation.suite import Suite

    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        results = evaluate("mass-law", Suite(episodes=n), executor="serial")
        path = write_results(results, folder / f"r{n}.json")
        read_results(path)
        return tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()


@pytest.mark.slow
def test_an_episode_costs_at_most_bytes_per_episode_through_evaluate_write_and_read(tmp_path):
    from ascent_gym.experiments.evaluation.protocol import BYTES_PER_EPISODE

    _peak_bytes(10, tmp_path)  # warm-up: imports and caches are not the episodes' memory
    small, large = _peak_bytes(200, tmp_path), _peak_bytes(1000, tmp_path)
    per_episode = (large - small) / 800
    # one-sided: less memory must pass; the floor only proves the measurement saw the records
    assert 100 < per_episode <= BYTES_PER_EPISODE, per_episode
