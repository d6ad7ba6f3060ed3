"""Benchmark: one Monte Carlo campaign through each executor; identical results, wall times.

Flies ``--episodes`` (default 2000) dispersed mass-law episodes of the default suite through
the ``serial``, ``local`` and ``ray`` executors (chunks of ``--chunk`` episodes), writes the
three results files to ``--out`` and checks they are identical but for their ``timing`` and
``provenance`` blocks; prints wall time, episodes/s and each executor's per-task overhead
(the time to run ``--tasks`` empty tasks, per task). Each executor runs the campaign twice:
the first (cold: worker start-up, imports) is reported apart, the second is the figure. Needs
the ``ray`` extra for the Ray row.

Run: ``python -m ascent_gym.experiments.benchmarks.executors [--episodes N] [--workers W]``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

from ascent_gym.experiments.evaluation.executors import chunked, ensure_ray, map_chunks
from ascent_gym.experiments.evaluation.protocol import evaluate
from ascent_gym.experiments.evaluation.results_files import write_results
from ascent_gym.experiments.evaluation.suite import Suite


def _noop(chunk: list[int]) -> int:
    return len(chunk)


def task_overhead_ms(executor: str, tasks: int, workers: int) -> float:
    """Milliseconds per empty task (the executor's own cost of one chunk)."""
    chunks = chunked(tasks, 1)
    map_chunks(_noop, (), chunks[:workers], executor=executor, workers=workers)  # warm
    t0 = time.perf_counter()
    map_chunks(_noop, (), chunks, executor=executor, workers=workers)
    return 1e3 * (time.perf_counter() - t0) / tasks


def _content(path: Path) -> dict:
    doc = json.loads(path.read_text())
    doc.pop("timing")
    doc.pop("provenance")
    return doc


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=2000)
    parser.add_argument("--chunk", type=int, default=256)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--tasks", type=int, default=200)
    parser.add_argument("--out", default="results/executors")
    args = parser.parse_args()
    suite = Suite(episodes=args.episodes, seed=0)
    out = Path(args.out)
    files = {}
    print(
        f"{args.episodes} dispersed mass-law episodes of {suite.scenario}, chunks of "
        f"{args.chunk}, {args.workers} workers"
    )
    for executor in ("serial", "local", "ray"):
        if executor == "ray":
            try:
                ensure_ray(None, args.workers)
            except ValueError as err:
                print(f"ray: skipped ({err})")
                continue

        def run(executor: str = executor) -> Any:
            return evaluate(
                "mass-law", suite, executor=executor, workers=args.workers, chunk_size=args.chunk
            )

        cold = run().timing["wall_s"]  # first run: worker start-up, imports, plan cache
        results = run()
        files[executor] = write_results(results, out / f"mass-law__{executor}.json")
        overhead = (
            task_overhead_ms(executor, args.tasks, args.workers) if executor != "serial" else 0.0
        )
        t = results.timing
        print(
            f"{executor:>6}: {t['wall_s']:7.2f} s, {t['episodes_per_s']:7.1f} episodes/s, "
            f"{t['chunks']} chunks (first run, cold: {cold:.2f} s); "
            f"per-task overhead {overhead:.2f} ms"
        )
    contents = {k: _content(p) for k, p in files.items()}
    first = next(iter(contents.values()))
    same = all(c == first for c in contents.values())
    print(f"results files {', '.join(str(p) for p in files.values())}: identical = {same}")


if __name__ == "__main__":
    main()
