"""Benchmark and study of the mass-law guidance against the open-loop plan and the optimum.

Prints, measured in this run:

1. Nominal insertion on every ascent preset for the mass-law guidance (the document's, and
   ``mass-law-tuned``: A1 at the current radius and a 5 s terminal switch), the open-loop
   targeted burn and the optimal playback: height errors, final radial speed, burn time,
   propellant and the excess over the optimum.
2. Both mass-law variants under each preset's dispersions (guidance knowing the true current
   mass but only the nominal thrust and exhaust velocity): median and 95th percentile of each
   height error over ``--episodes`` episodes of the protocol's suite (seed 0).
3. Which inputs the error comes from: the control interval (1, 0.5, 0.1 s), the terminal
   switch time (2, 3, 5, 10, 20 s), the inner-loop period (0.5, 1, 2 s), the quadrature rule
   (3 vs 8 points), the radius of A1 (target periapsis vs current) and the burn-time reading of
   [5]/[6] (final pitch vs third pass), nominal and dispersed,
   on the default scenario and on the lofted centaur-leo185, with the propellant excess.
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
from typing import Any

import gymnasium as gym
import numpy as np

import ascent_gym.envs  # noqa: F401  (registers AscentEnv-v0)
from ascent_gym.baselines.mass_law import (
    _ARRAY,
    TUNED_SETTINGS,
    MassLawGuidance,
    mass_law_update,
)
from ascent_gym.baselines.optimal import (
    fit_bilinear_tangent,
    optimal_from_plan,
    solve_direct,
)
from ascent_gym.envs.scenarios import SCENARIOS
from ascent_gym.experiments.protocol import PolicySpec, Suite, evaluate

ASCENT = ("falcon9-leo200", "falcon9-200x400", "centaur-leo185", "sivb-parking185")
POLICIES = ("mass-law", "mass-law-tuned", "open-loop", "optimal")


def nominal(name: str, spec: PolicySpec, control_interval_s: float | None = None) -> dict[str, Any]:
    """One undispersed episode through the protocol; its record (km, as the protocol's)."""
    suite = Suite(name, episodes=1, nominal=True, control_interval_s=control_interval_s)
    return evaluate(spec, suite, batched=False).episodes[0]


def mass_law(**guidance: Any) -> Any:
    """A protocol factory for the mass-law guidance with non-default parameters."""

    def factory(env: Any, batched: bool) -> MassLawGuidance:
        return MassLawGuidance(env, batched=batched, **guidance)

    return factory


def dispersed(
    name: str, episodes: int, control_interval_s: float | None = None, **guidance: Any
) -> tuple[np.ndarray, np.ndarray]:
    """Periapsis and apoapsis errors (km) of ``episodes`` dispersed mass-law episodes."""
    suite = Suite(name, episodes=episodes, control_interval_s=control_interval_s)
    records = evaluate(mass_law(**guidance), suite, batched=True).episodes
    return (
        np.array([r["periapsis_error_km"] for r in records]),
        np.array([r["apoapsis_error_km"] for r in records]),
    )


def _km(x: float) -> str:
    return f"{x:+.4f}"


def _stats(pe: np.ndarray, ap: np.ndarray) -> str:
    a, b = np.abs(pe), np.abs(ap)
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
    for _ in range(10):  # a mid-flight observation: one that reads t = 0 again is a restart
        obs, *_ = env.step(np.zeros(1, dtype=np.float32))
    policy(obs)
    t0 = time.perf_counter()
    for _ in range(n):
        policy(obs)
    outer_us = (time.perf_counter() - t0) / n * 1e6
    print(f"inner-loop update, one state (floats): {update_us:.1f} us (target < 50 us)")
    print(f"inner-loop update, batch of 4096 (numpy): {batch_ms:.2f} ms (target < 20 ms)")
    print(f"outer-loop call through the policy (decode + law + action): {outer_us:.1f} us")


def knobs(name: str, episodes: int) -> None:
    """Section 3 on one scenario: each knob alone, nominal and dispersed, with the excess."""
    best = nominal(name, "optimal")["propellant_used_kg"]
    print(f"\n3. Knobs on {name}: nominal errors (km), propellant excess | dispersed statistics")
    studies: list[tuple[str, dict[str, Any], float]] = [
        ("document defaults (1 s interval, 10 s switch, 1 Hz, 3-point)", {}, 1.0),
        ("control interval 0.5 s", {}, 0.5),
        ("control interval 0.1 s", {}, 0.1),
        ("terminal switch 2 s", {"terminal_switch_s": 2.0}, 1.0),
        ("terminal switch 3 s", {"terminal_switch_s": 3.0}, 1.0),
        ("terminal switch 5 s", {"terminal_switch_s": 5.0}, 1.0),
        ("terminal switch 20 s", {"terminal_switch_s": 20.0}, 1.0),
        ("inner loop 2 Hz", {"update_interval_s": 0.5}, 0.5),
        ("inner loop 0.5 Hz", {"update_interval_s": 2.0}, 1.0),
        ("8-point quadrature", {"quadrature_points": 8}, 1.0),
        ("A1 at the current radius", {"gravity_radius": "current"}, 1.0),
        ("burn time of [5]/[6] from the third pass", {"burn_time": "third-pass"}, 1.0),
        ("tuned: current radius and 5 s switch", dict(TUNED_SETTINGS), 1.0),
    ]
    for label, kwargs, dt in studies:
        info = nominal(name, mass_law(**kwargs), control_interval_s=dt)
        excess = 100 * (info["propellant_used_kg"] / best - 1)
        print(
            f"{label:<56} pe {_km(info['periapsis_error_km'])} ap "
            f"{_km(info['apoapsis_error_km'])} {excess:+.4f}% | "
            f"{_stats(*dispersed(name, episodes, dt, **kwargs))}"
        )


def main() -> None:
    """Run every part and print it."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    print("1. Nominal insertion (errors in km, propellant excess over the optimal playback)")
    print(
        f"{'scenario':<16} {'policy':<15} {'pe':>8} {'ap':>8} {'v_r m/s':>8} {'burn s':>9} "
        f"{'propellant kg':>13} {'excess':>9}"
    )
    for name in ASCENT:
        infos = {label: nominal(name, label) for label in POLICIES}
        best = infos["optimal"]["propellant_used_kg"]
        for label, info in infos.items():
            excess = 100 * (info["propellant_used_kg"] / best - 1)
            print(
                f"{name:<16} {label:<15} {_km(info['periapsis_error_km']):>8} "
                f"{_km(info['apoapsis_error_km']):>8} {info['final_radial_speed_m_s']:>8.4f} "
                f"{info['burn_time_s']:>9.3f} {info['propellant_used_kg']:>13.1f} "
                f"{excess:>+8.4f}%"
            )
    print(f"\n2. Mass-law under dispersions, {args.episodes} episodes (target: p95 < 0.5 km)")
    for name in ASCENT:
        for label, guidance in (("mass-law", {}), ("mass-law-tuned", TUNED_SETTINGS)):
            print(f"{name:<16} {label:<15} {_stats(*dispersed(name, args.episodes, **guidance))}")
    for name in ("falcon9-leo200", "centaur-leo185"):
        knobs(name, args.episodes)
    print("\n4. Guidance cost")
    cost()
    print("\n5. Optimum: indirect vs direct burn time, bilinear tangent fit")
    for name in ASCENT:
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
