"""Benchmark: dynamics-core control-step rate against Gymnasium CartPole-v1, in the same run.

Prints CartPole-v1's ``env.step`` rate (created with ``gym.make``, so with its default wrappers),
the planar core's rate for one control step (1 s interval, default sub-steps, thrusting) on one
state, and state-steps per second for batches of 1024 and 4096 states, each as a ratio to
CartPole. Targets (issue 2): one state >= 0.8x, a batch of 4096 >= 10x.

Run: ``python -m ascent_gym.experiments.benchmarks.dynamics_rate [--seconds S]``.
Each figure is the best of several timed repeats, which suppresses this machine's noise.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

from ascent_gym.envs.physics.dynamics import (
    DEFAULT_SUBSTEPS,
    propagate_planar,
    propagate_planar_batch,
)
from ascent_gym.envs.task.scenarios import DEFAULT_SCENARIO, scenario_from_name


def best_rate(run: Callable[[int], None], n: int, repeats: int) -> float:
    """Best-of-``repeats`` calls per second of ``run(n)``."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        run(n)
        best = min(best, time.perf_counter() - t0)
    return n / best


def cartpole_rate(n_steps: int, repeats: int) -> float:
    """CartPole-v1 env.step calls per second with a fixed action sequence."""
    env = gym.make("CartPole-v1")
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 2, size=n_steps).tolist()

    def run(n: int) -> None:
        for a in actions[:n]:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()

    return best_rate(run, n_steps, repeats)


def core_rate(n_steps: int, repeats: int) -> float:
    """Single-state planar control steps per second (restarting from the initial state)."""
    sc = scenario_from_name(DEFAULT_SCENARIO)
    engine, mu = sc.vehicle.engine, sc.body.mu_m3_s2
    start = sc.initial_planar_state()
    cutoff = sc.cutoff_rule
    cp, sp = math.cos(0.4), math.sin(0.4)

    def run(n: int) -> None:
        state = start
        for k in range(n):
            state = propagate_planar(
                state if k % 300 else start,
                1.0,
                thrust_n=engine.thrust_n,
                mass_flow_kg_s=engine.mass_flow_kg_s,
                dry_mass_kg=sc.vehicle.dry_mass_kg,
                cos_pitch=cp,
                sin_pitch=sp,
                mu_m3_s2=mu,
                cutoff=cutoff,
            ).state

    return best_rate(run, n_steps, repeats)


def batch_rate(batch: int, n_steps: int, repeats: int) -> float:
    """State-steps per second for a batch of ``batch`` dispersed states."""
    sc = scenario_from_name(DEFAULT_SCENARIO)
    engine, mu = sc.vehicle.engine, sc.body.mu_m3_s2
    rng = np.random.default_rng(0)
    states = np.tile(np.asarray(sc.initial_planar_state()), (batch, 1))
    states[:, 2] += rng.normal(0.0, 10.0, batch)
    pitch = rng.uniform(0.2, 0.6, batch)
    cp, sp = np.cos(pitch), np.sin(pitch)
    thrust = engine.thrust_n * (1 + rng.normal(0, 0.01, batch))
    cutoff = sc.cutoff_rule

    def run(n: int) -> None:
        x = states
        for _ in range(n):
            x = propagate_planar_batch(
                x,
                1.0,
                thrust_n=thrust,
                mass_flow_kg_s=engine.mass_flow_kg_s,
                dry_mass_kg=sc.vehicle.dry_mass_kg,
                cos_pitch=cp,
                sin_pitch=sp,
                mu_m3_s2=mu,
                cutoff=cutoff,
            ).states

    return best_rate(run, n_steps, repeats) * batch


def main() -> None:
    """Measure and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    cart = cartpole_rate(20_000, args.repeats)
    one = core_rate(20_000, args.repeats)
    b1k = batch_rate(1024, 100, args.repeats)
    b4k = batch_rate(4096, 50, args.repeats)
    print(
        f"dynamics core: planar RK4, 1 s control interval, {DEFAULT_SUBSTEPS} sub-steps, thrusting"
    )
    print(f"{'what':<34} {'steps/s':>14} {'x CartPole':>11} {'target':>8}")
    print(f"{'CartPole-v1 env.step (gym.make)':<34} {cart:>14,.0f} {1.0:>11.2f} {'':>8}")
    print(f"{'core, one state':<34} {one:>14,.0f} {one / cart:>11.2f} {'>= 0.8':>8}")
    print(f"{'core, batch 1024 (state-steps/s)':<34} {b1k:>14,.0f} {b1k / cart:>11.2f} {'':>8}")
    print(
        f"{'core, batch 4096 (state-steps/s)':<34} {b4k:>14,.0f} {b4k / cart:>11.2f} {'>= 10':>8}"
    )


if __name__ == "__main__":
    main()
