"""Benchmark: AscentEnv-v0 step rates against Gymnasium CartPole-v1, in the same run.

Prints ``gym.make("AscentEnv-v0")``'s ``env.step`` rate (with its default wrappers) and the
native vector env's env-steps per second at 4096 sub-environments, each as a ratio to
``gym.make("CartPole-v1")``'s single-env ``env.step`` rate, plus the peak memory of the
4096-env vector env (Python allocations traced by ``tracemalloc`` while it is built, reset and
stepped, and the process's peak resident set). Targets (issue 4): single env >= 0.4x CartPole,
vector env with 4096 envs >= 8x. Each rate is the best of ``--repeats`` timed runs.

Run: ``python -m ascent_gym.experiments.benchmarks.env_rate [--repeats R]``.
"""

from __future__ import annotations

import argparse
import math
import resource
import time
import tracemalloc

import gymnasium as gym
import numpy as np

import ascent_gym.envs  # noqa: F401  (registers AscentEnv-v0)


def single_rate(env_id: str, action: object, steps: int, repeats: int) -> float:
    """Best-of-``repeats`` env.step calls per second (resetting when an episode ends)."""
    env = gym.make(env_id)
    best = math.inf
    for r in range(repeats):
        env.reset(seed=r)
        t0 = time.perf_counter()
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        best = min(best, time.perf_counter() - t0)
    return steps / best


def vector_rate(num_envs: int, steps: int, repeats: int) -> tuple[float, float]:
    """Env-steps per second of the native vector env, and traced peak memory (MiB)."""
    tracemalloc.start()
    env = gym.make_vec("AscentEnv-v0", num_envs=num_envs, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-0.1, 0.8, (num_envs, 1)).astype(np.float32)
    env.step(actions)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            env.step(actions)
        best = min(best, time.perf_counter() - t0)
    return num_envs * steps / best, peak / 2**20


def main() -> None:
    """Measure and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    cart = single_rate("CartPole-v1", 0, 20_000, args.repeats)
    ascent = single_rate("AscentEnv-v0", np.array([0.3], dtype=np.float32), 20_000, args.repeats)
    vec, traced = vector_rate(4096, 30, args.repeats)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{'what':<40} {'steps/s':>12} {'x CartPole':>11} {'target':>8}")
    print(f"{'CartPole-v1 env.step (gym.make)':<40} {cart:>12,.0f} {1.0:>11.2f} {'':>8}")
    print(
        f"{'AscentEnv-v0 env.step (gym.make)':<40} {ascent:>12,.0f} {ascent / cart:>11.2f} "
        f"{'>= 0.4':>8}"
    )
    print(
        f"{'AscentVectorEnv, 4096 envs (env-steps/s)':<40} {vec:>12,.0f} {vec / cart:>11.2f} "
        f"{'>= 8':>8}"
    )
    print(
        f"peak memory of the 4096-env vector env: {traced:.1f} MiB traced allocations; "
        f"process peak RSS {rss:.0f} MiB (Python, numpy, gymnasium and torch-free imports)"
    )


if __name__ == "__main__":
    main()
