"""Benchmark and study of the mass-law guidance against the open-loop plan and the optimum.

Prints, measured in this run:

1. Nominal insertion on every ascent preset for the mass-law guidance, the open-loop targeted
   burn and the optimal playback: height errors, final radial speed, burn time, propellant and
   the excess over the optimum.
2. The mass-law under each preset's dispersions (guidance knowing the true current mass but
   only the nominal thrust and exhaust velocity): median and 95th percentile of each height
   error over ``--episodes`` episodes (seeds 0..N-1 of the vector env).
3. Which inputs the error comes from: the control interval (1, 0.5, 0.1 s), the terminal
   switch time (5, 10, 20 s), the inner-loop period (0.5, 1, 2 s) and the quadrature rule
   (3 vs 8 points), nominal and dispersed, on the default scenario.
4. Guidance cost: microseconds per inner-loop update and per outer-loop call on one state, and
   a batch of 4096 updates.
5. The optimum: indirect burn time against the direct method (30-segment piecewise-linear
   pitch, SLSQP) and the bilinear tangent law's largest pitch distance from the optimum.

Run: ``python -m ascent_gym.experiments.benchmarks.guidance [--episodes N]``.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import ascent_gym.envs  # noqa: F401  (registers AscentEnv-v0)
from ascent_gym.baselines.mass_law import _ARRAY, MassLawGuidance, mass_law_update
from ascent_gym.baselines.open_loop import OpenLoopPolicy
from ascent_gym.baselines.optimal import (
    OptimalPlayback,
    fit_bilinear_tangent,
    optimal_from_plan,
    solve_direct,
)
from ascent_gym.envs.scenarios import SCENARIOS

ASCENT = ("falcon9-leo200", "falcon9-200x400", "centaur-leo185", "sivb-parking185")
POLICIES: dict[str, Callable[..., Any]] = {
    "mass-law": MassLawGuidance,
    "open-loop": OpenLoopPolicy,
    "optimal": OptimalPlayback,
}


def nominal(name: str, make: Callable[..., Any], **options: Any) -> dict[str, Any]:
    """One undispersed episode; the end-of-episode info."""
    env = gym.make(
        "AscentEnv-v0", scenario=name, dispersions=False, max_episode_steps=100_000, **options
    )
    policy = make(env.unwrapped)
    obs, _ = env.reset(seed=0)
    policy.reset()
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            return info


def dispersed(
    name: str, episodes: int, control_interval_s: float = 1.0, **guidance: Any
) -> tuple[np.ndarray, np.ndarray]:
    """Periapsis and apoapsis errors (m) of ``episodes`` dispersed mass-law episodes."""
    env = gym.make_vec(
        "AscentEnv-v0",
        num_envs=episodes,
        vectorization_mode="vector_entry_point",
        scenario=name,
        control_interval_s=control_interval_s,
        max_episode_steps=100_000,
    )
    policy = MassLawGuidance(env, batched=True, **guidance)
    obs, _ = env.reset(seed=0)
    done = np.zeros(episodes, dtype=bool)
    pe, ap = np.zeros(episodes), np.zeros(episodes)
    while not done.all():
        obs, _, terminated, truncated, info = env.step(policy(obs))
        for i in np.flatnonzero((terminated | truncated) & ~done):
            done[i] = True
            pe[i], ap[i] = info["periapsis_error_m"][i], info["apoapsis_error_m"][i]
    return pe, ap


def _km(x: float) -> str:
    return f"{x / 1e3:+.4f}"


def _stats(pe: np.ndarray, ap: np.ndarray) -> str:
    a, b = np.abs(pe) / 1e3, np.abs(ap) / 1e3
    return (
        f"|pe| median {np.median(a):.3f} p95 {np.percentile(a, 95):.3f} km, "
        f"|ap| median {np.median(b):.3f} p95 {np.percentile(b, 95):.3f} km"
    )


def cost() -> None:
    """Microseconds per inner-loop update and outer-loop call."""
    sc = SCENARIOS["falcon9-leo200"]
    e = sc.vehicle.engine
    args = (
        60_000.0,
        e.mass_flow_kg_s,
        e.exhaust_velocity_m_s,
        5_000.0,
        300.0,
        190e3,
        sc.target.periapsis_altitude_m,
        sc.target.apoapsis_altitude_m,
        sc.body.radius_m,
        sc.body.mu_m3_s2,
    )
    n = 5000
    t0 = time.perf_counter()
    for _ in range(n):
        mass_law_update(*args)
    update_us = (time.perf_counter() - t0) / n * 1e6
    batch = 4096
    rng = np.random.default_rng(0)
    arrays = (
        rng.uniform(40e3, 100e3, batch),
        *args[1:3],
        rng.uniform(3e3, 7e3, batch),
        rng.uniform(0, 500, batch),
        rng.uniform(150e3, 200e3, batch),
        *args[6:],
    )
    t0 = time.perf_counter()
    for _ in range(20):
        mass_law_update(*arrays, 3, _ARRAY)
    batch_ms = (time.perf_counter() - t0) / 20 * 1e3
    env = gym.make("AscentEnv-v0")
    policy = MassLawGuidance(env.unwrapped, update_interval_s=1e9)  # outer loop only
    obs, _ = env.reset(seed=0)
    policy(obs)
    t0 = time.perf_counter()
    for _ in range(n):
        policy(obs)
    outer_us = (time.perf_counter() - t0) / n * 1e6
    print(f"inner-loop update, one state (floats): {update_us:.1f} us (target < 50 us)")
    print(f"inner-loop update, batch of 4096 (numpy): {batch_ms:.2f} ms (target < 20 ms)")
    print(f"outer-loop call through the policy (decode + law + action): {outer_us:.1f} us")


def main() -> None:
    """Run every part and print it."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    print("1. Nominal insertion (errors in km, propellant excess over the optimal playback)")
    print(
        f"{'scenario':<16} {'policy':<10} {'pe':>8} {'ap':>8} {'v_r m/s':>8} {'burn s':>9} "
        f"{'propellant kg':>13} {'excess':>9}"
    )
    for name in ASCENT:
        infos = {label: nominal(name, make) for label, make in POLICIES.items()}
        best = infos["optimal"]["propellant_used_kg"]
        for label, info in infos.items():
            excess = 100 * (info["propellant_used_kg"] / best - 1)
            print(
                f"{name:<16} {label:<10} {_km(info['periapsis_error_m']):>8} "
                f"{_km(info['apoapsis_error_m']):>8} {info['radial_speed_m_s']:>8.4f} "
                f"{info['burn_time_s']:>9.3f} {info['propellant_used_kg']:>13.1f} "
                f"{excess:>+8.4f}%"
            )
    print(f"\n2. Mass-law under dispersions, {args.episodes} episodes (target: p95 < 0.5 km)")
    for name in ASCENT:
        print(f"{name:<16} {_stats(*dispersed(name, args.episodes))}")
    name = "falcon9-leo200"
    print(f"\n3. Knobs on {name}: nominal errors (km) | dispersed statistics")
    studies: list[tuple[str, dict[str, Any], float]] = [
        ("seed defaults (1 s interval, 10 s switch, 1 Hz, 3-point)", {}, 1.0),
        ("control interval 0.5 s", {}, 0.5),
        ("control interval 0.1 s", {}, 0.1),
        ("terminal switch 5 s", {"terminal_switch_s": 5.0}, 1.0),
        ("terminal switch 20 s", {"terminal_switch_s": 20.0}, 1.0),
        ("inner loop 2 Hz", {"update_interval_s": 0.5}, 0.5),
        ("inner loop 0.5 Hz", {"update_interval_s": 2.0}, 1.0),
        ("8-point quadrature", {"quadrature_points": 8}, 1.0),
    ]
    for label, kwargs, dt in studies:
        info = nominal(
            name, lambda env, kw=kwargs: MassLawGuidance(env, **kw), control_interval_s=dt
        )
        print(
            f"{label:<56} pe {_km(info['periapsis_error_m'])} ap "
            f"{_km(info['apoapsis_error_m'])} | "
            f"{_stats(*dispersed(name, args.episodes // 2, dt, **kwargs))}"
        )
    print("\n4. Guidance cost")
    cost()
    print("\n5. Optimum: indirect vs direct burn time, bilinear tangent fit")
    for name in ("falcon9-leo200", "sivb-parking185"):
        sc = SCENARIOS[name]
        indirect = optimal_from_plan(sc)
        direct, _, _ = solve_direct(sc)
        _, deviation = fit_bilinear_tangent(indirect)
        print(
            f"{name:<16} indirect {indirect.burn_time_s:.6f} s, direct {direct:.6f} s "
            f"(diff {direct - indirect.burn_time_s:+.2e} s, target < 1e-3); bilinear tangent "
            f"max pitch error {math.degrees(deviation):.3f} deg"
        )


if __name__ == "__main__":
    main()
