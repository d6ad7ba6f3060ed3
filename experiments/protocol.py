"""The evaluation protocol: one seeded suite of episodes, the same for every policy.

A :class:`Suite` is (scenario, dispersions on/off, episode count, base seed). Episode ``i`` is
reset with the seed ``SeedSequence(seed, spawn_key=(i,)).generate_state(1)[0]``: it depends only
on the suite seed and the index, so every policy flies the same dispersed episodes and a suite
that grows keeps its old ones. :func:`evaluate` is the only episode loop of the project
(besides training; episodes run to cutoff, exhaustion or re-entry, with the step limit raised
to 100 000 so fine control intervals are not truncated): batched policies fly in the native
vector env (which reproduces the single env bit for bit), the others in
``gym.make("AscentEnv-v0")``.

:data:`PROTOCOL_VERSION` changes whenever anything that affects results changes (environment,
seeding, metrics); results of different versions are never compared.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

import ascent_gym.envs  # noqa: F401  (registers AscentEnv-v0)
from ascent_gym.envs.scenario_files import resolve_scenario
from ascent_gym.envs.scenarios import DEFAULT_SCENARIO
from ascent_gym.experiments.metrics import success, summarize

PROTOCOL_VERSION = "1"
#: Largest batch the vector env flies at once.
MAX_BATCH = 512
_M_PER_KM = 1000.0


@dataclass(frozen=True)
class Suite:
    """What every policy is flown on.

    ``control_interval_s`` overrides the scenario's control interval (``None`` keeps it); it
    changes results, so it is part of the suite and of its results files.
    """

    scenario: str = DEFAULT_SCENARIO
    episodes: int = 200
    seed: int = 0
    nominal: bool = False
    control_interval_s: float | None = None

    def __post_init__(self) -> None:
        if (
            isinstance(self.episodes, bool)
            or not isinstance(self.episodes, int)
            or (self.episodes < 1)
        ):
            raise ValueError(f"Suite.episodes = {self.episodes!r} must be a positive integer")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"Suite.seed = {self.seed!r} must be a non-negative integer")
        resolve_scenario(self.scenario)

    def episode_seed(self, index: int) -> int:
        """The reset seed of episode ``index``."""
        return int(np.random.SeedSequence(self.seed, spawn_key=(index,)).generate_state(1)[0])

    def to_json(self) -> dict[str, Any]:
        """The suite as the results file stores it."""
        return {**asdict(self), "protocol_version": PROTOCOL_VERSION}


@dataclass(frozen=True)
class Results:
    """Per-episode records and their summaries."""

    policy: str
    suite: Suite
    episodes: list[dict[str, Any]]
    summary: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The public results document (see the README's 'Results files')."""
        return {
            "policy": self.policy,
            "suite": self.suite.to_json(),
            "summary": self.summary,
            "episodes": self.episodes,
        }


PolicySpec = str | Callable[..., Any]


def resolve_policy(spec: PolicySpec, env: Any, batched: bool) -> Any:
    """Build the policy named by ``spec`` for ``env`` (unwrapped single or vector env).

    Specs: ``mass-law``, ``open-loop``, ``optimal``, ``ppo:PATH`` (an agent folder written by
    :func:`ascent_gym.agents.ppo.export_agent`, loaded without unpickling code) and
    ``python:module:attr`` (a factory called as ``attr(env, batched=...)`` or a policy object).

    A callable spec is a factory ``spec(env, batched=...)`` (how benchmarks fly a policy with
    non-default parameters).

    Raises
    ------
    ValueError
        If the spec cannot be resolved; the message names it.
    """
    if callable(spec):
        return spec(env, batched=batched)
    from ascent_gym.baselines.mass_law import MassLawGuidance
    from ascent_gym.baselines.open_loop import OpenLoopPolicy
    from ascent_gym.baselines.optimal import OptimalPlayback

    builtin: dict[str, Callable[..., Any]] = {
        "mass-law": MassLawGuidance,
        "open-loop": OpenLoopPolicy,
        "optimal": OptimalPlayback,
    }
    if spec in builtin:
        return builtin[spec](env, batched=batched)
    if spec.startswith("ppo:"):
        from ascent_gym.agents.ppo import PPOAgent

        path = spec[len("ppo:") :]
        if not path:
            raise ValueError(f"policy spec {spec!r} needs a path: ppo:PATH")
        return PPOAgent(path, env, batched=batched)
    if spec.startswith("python:"):
        try:
            _, module, attr = spec.split(":", 2)
            target = getattr(importlib.import_module(module), attr)
        except (ValueError, ImportError, AttributeError) as err:
            raise ValueError(f"cannot resolve policy spec {spec!r}: {err}") from None
        # A policy object (it has reset) is used as it is; a class or function is a factory.
        if isinstance(target, type) or not hasattr(target, "reset"):
            return target(env, batched=batched)
        return target
    raise ValueError(
        f"unknown policy spec {spec!r}; use mass-law, open-loop, optimal, ppo:PATH or "
        "python:module:attr"
    )


def _record(index: int, seed: int, info: dict[str, Any], decision_s: float) -> dict[str, Any]:
    """One episode's record: plain Python numbers (km at this edge, as the keys say)."""
    pe_km = float(info["periapsis_error_m"]) / _M_PER_KM
    ap_km = float(info["apoapsis_error_m"]) / _M_PER_KM
    termination = str(info["termination"])
    return {
        "index": index,
        "seed": seed,
        "periapsis_altitude_km": float(info["periapsis_altitude_m"]) / _M_PER_KM,
        "apoapsis_altitude_km": float(info["apoapsis_altitude_m"]) / _M_PER_KM,
        "periapsis_error_km": pe_km,
        "apoapsis_error_km": ap_km,
        "insertion_error_km": float(info["insertion_error_km"]),
        "eccentricity": float(info["eccentricity"]),
        "propellant_used_kg": float(info["propellant_used_kg"]),
        "burn_time_s": float(info["burn_time_s"]),
        "final_radial_speed_m_s": float(info["radial_speed_m_s"]),
        "termination": termination,
        "success": bool(success(termination, pe_km, ap_km)),
        "decision_time_us": decision_s * 1e6,
    }


def _env_options(suite: Suite) -> dict[str, Any]:
    return {
        "scenario": suite.scenario,
        "dispersions": not suite.nominal,
        "control_interval_s": suite.control_interval_s,
        "max_episode_steps": 100_000,
    }


def _fly_single(
    spec: PolicySpec,
    suite: Suite,
    indices: range | list[int] | None = None,
    trace: list[list[dict[str, Any]]] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Fly episodes one at a time; with ``trace``, also keep every step's info."""
    env = gym.make("AscentEnv-v0", **_env_options(suite))
    policy = resolve_policy(spec, env.unwrapped, batched=False)
    records = []
    for i in range(suite.episodes) if indices is None else indices:
        seed = suite.episode_seed(i)
        obs, info = env.reset(seed=seed)
        policy.reset(seed=seed)
        steps_info = [info]
        spent, steps = 0.0, 0
        while True:
            t0 = time.perf_counter()
            action = policy(obs)
            spent += time.perf_counter() - t0
            steps += 1
            obs, _, terminated, truncated, info = env.step(action)
            if trace is not None:
                steps_info.append(info)
            if terminated or truncated:
                break
        if truncated and not terminated:
            info = {**info, **_truncated_end(env.unwrapped, info)}
        if trace is not None:
            trace.append(steps_info)
        records.append(_record(i, seed, info, spent / steps))
        if progress is not None:
            progress(len(records), suite.episodes)
    return records


def fly_episode(spec: PolicySpec, suite: Suite, index: int) -> list[dict[str, Any]]:
    """Every step's ``info`` of episode ``index`` of ``suite`` (for trajectory plots)."""
    trace: list[list[dict[str, Any]]] = []
    _fly_single(spec, suite, [index], trace)
    return trace[0]


def _truncated_end(env: Any, info: dict[str, Any]) -> dict[str, Any]:
    """End-of-episode values for an episode cut by the step limit."""
    from ascent_gym.envs.episode import end_of_episode

    state = (
        env.config.scenario.body.radius_m + info["altitude_m"],
        info["downrange_rad"],
        info["radial_speed_m_s"],
        info["horizontal_speed_m_s"],
        info["mass_kg"],
    )
    _, end = end_of_episode(env.config, state, info["time_s"], "truncated")
    return end


def _fly_batched(
    spec: PolicySpec, suite: Suite, progress: Callable[[int, int], None] | None = None
) -> list[dict[str, Any]]:
    n = min(MAX_BATCH, suite.episodes)
    env = gym.make_vec(
        "AscentEnv-v0", num_envs=n, vectorization_mode="vector_entry_point", **_env_options(suite)
    )
    policy = resolve_policy(spec, env, batched=True)
    records: list[dict[str, Any]] = []
    for start in range(0, suite.episodes, n):
        count = min(n, suite.episodes - start)
        seeds = [suite.episode_seed(start + k) for k in range(count)] + [0] * (n - count)
        obs, _ = env.reset(seed=seeds)
        policy.reset()
        done = np.zeros(n, dtype=bool)
        done[count:] = True  # padding sub-environments of the last wave are ignored
        ended: dict[int, dict[str, Any]] = {}
        spent, steps = 0.0, 0
        while not done.all():
            t0 = time.perf_counter()
            actions = policy(obs)
            spent += time.perf_counter() - t0
            steps += 1
            obs, _, terminated, truncated, info = env.step(actions)
            for k in np.flatnonzero((terminated | truncated) & ~done):
                done[k] = True
                ended[int(k)] = _unbatch(info, int(k), bool(terminated[k]), env)
        per_episode = spent / steps / n
        records += [_record(start + k, seeds[k], ended[k], per_episode) for k in range(count)]
        if progress is not None:
            progress(len(records), suite.episodes)
    return records


def _unbatch(info: dict[str, Any], k: int, terminated: bool, env: Any) -> dict[str, Any]:
    single = {
        key: value[k]
        for key, value in info.items()
        if not key.startswith("_") and not isinstance(value, dict)
    }
    if not terminated:
        single.update(_truncated_end(env, single))
    return single


def _fly_chunk(spec: PolicySpec, suite: Suite, indices: list[int]) -> list[dict[str, Any]]:
    """Worker entry point: one chunk of episodes in a fresh process."""
    return _fly_single(spec, suite, indices)


def evaluate(
    spec: PolicySpec,
    suite: Suite,
    *,
    batched: bool | None = None,
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> Results:
    """Fly ``spec`` on every episode of ``suite``; per-episode records and summaries.

    ``batched=None`` uses the vector env for the built-in baselines (all batched) and the
    single env for ``python:`` policies. A non-batched policy can fly on ``workers`` processes
    (chunks of episode indices, results re-ordered by index, so the records do not depend on
    the worker count); the vector env already runs a batch on one core faster than processes
    would (200 mass-law episodes in about 1 s). ``progress(done, total)`` is called as episodes
    finish (per episode or chunk, or per wave of the vector env).
    """
    if batched is None:
        batched = isinstance(spec, str) and not spec.startswith("python:")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers = {workers!r} must be a positive integer")
    if workers > 1 and not isinstance(spec, str):
        raise ValueError("worker processes need a policy spec string (a factory does not travel)")
    if batched:
        records = _fly_batched(spec, suite, progress)
    elif workers == 1:
        records = _fly_single(spec, suite, progress=progress)
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        size = max(1, -(-suite.episodes // (4 * workers)))
        chunks = [
            list(range(i, min(i + size, suite.episodes))) for i in range(0, suite.episodes, size)
        ]
        records = []
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(_fly_chunk, spec, suite, c) for c in chunks]
            for future in as_completed(futures):
                records += future.result()
                if progress is not None:
                    progress(len(records), suite.episodes)
        records.sort(key=lambda r: r["index"])
    label = spec if isinstance(spec, str) else getattr(spec, "__name__", repr(spec))
    return Results(label, suite, records, summarize_records(records))


def summarize_records(records: list[dict[str, Any]]) -> dict[str, Any]:
    """The summary block of a results document."""

    def column(key: str) -> np.ndarray:
        return np.array([r[key] for r in records], dtype=float)

    return {
        "insertion_error_km": summarize(column("insertion_error_km")),
        "periapsis_error_km": summarize(np.abs(column("periapsis_error_km"))),
        "apoapsis_error_km": summarize(np.abs(column("apoapsis_error_km"))),
        "success_rate": float(np.mean([r["success"] for r in records])),
        "propellant_used_kg": {"median": float(np.median(column("propellant_used_kg")))},
        "decision_time_us": {"median": float(np.median(column("decision_time_us")))},
        "terminations": {
            t: sum(r["termination"] == t for r in records)
            for t in sorted({r["termination"] for r in records})
        },
    }
