"""Targeting Monte Carlo campaigns on an executor (serial, local processes or Ray).

The samples of :func:`ascent_gym.envs.targeting.monte_carlo.run_monte_carlo` are independent and
seeded
per index, so chunks of sample indices fly anywhere and the merged records equal a serial run.
"""

from __future__ import annotations

from dataclasses import replace

from ascent_gym.envs.physics.validation import require_positive_int
from ascent_gym.envs.targeting.dispersions import Dispersions
from ascent_gym.envs.targeting.monte_carlo import MonteCarloResult, run_monte_carlo
from ascent_gym.envs.targeting.problem import TargetingProblem, TargetingResult
from ascent_gym.experiments.evaluation.executors import ChunkFailure, chunked, map_chunks

#: Samples per task: a sample costs ~1 ms, so a chunk amortises Ray's ~1 ms task overhead.
CHUNK_SAMPLES = 250


def _fly_samples(
    problem: TargetingProblem,
    solution: TargetingResult,
    dispersions: Dispersions,
    n_samples: int,
    base_seed: int,
    indices: list[int],
) -> MonteCarloResult:
    return run_monte_carlo(problem, solution, dispersions, n_samples, base_seed, indices)


def monte_carlo(
    problem: TargetingProblem,
    solution: TargetingResult,
    dispersions: Dispersions,
    n_samples: int,
    base_seed: int = 0,
    *,
    executor: str = "local",
    address: str | None = None,
    workers: int | None = None,
) -> MonteCarloResult:
    """``run_monte_carlo`` (:mod:`ascent_gym.envs.targeting.monte_carlo`) on ``executor``.

    Raises
    ------
    ValueError
        As ``run_monte_carlo`` does (unconverged plan, no samples), or naming the samples of a
        chunk that raised.
    """
    if not solution.converged:
        raise ValueError(f"Monte Carlo needs a converged plan; targeting says: {solution.reason}")
    require_positive_int("n_samples", n_samples)
    chunks = chunked(n_samples, CHUNK_SAMPLES)
    outcomes = map_chunks(
        _fly_samples,
        (problem, solution, dispersions, n_samples, base_seed),
        chunks,
        executor=executor,
        address=address,
        workers=workers,
    )
    failed = [o for o in outcomes if isinstance(o, ChunkFailure)]
    if failed:
        items = failed[0].items
        raise ValueError(f"samples {items[0]}..{items[-1]} raised: {failed[0].error}")
    records = tuple(r for o in outcomes for r in o.records)
    return replace(outcomes[0], records=records)
