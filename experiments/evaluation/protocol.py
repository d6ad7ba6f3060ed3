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

import functools
import importlib
import inspect
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import ascent_gym.envs  # noqa: F401  (registers AscentEnv-v0)
from ascent_gym.envs.task.scenario_files import resolve_scenario
from ascent_gym.envs.task.scenarios import DEFAULT_SCENARIO
from ascent_gym.experiments.evaluation.executors import (
    ChunkFailure,
    Chunks,
    check_executor,
    map_chunks,
)
from ascent_gym.experiments.evaluation.identity import fingerprint, to_plain
from ascent_gym.experiments.evaluation.metrics import (
    BOOTSTRAP_RESAMPLES,
    BOOTSTRAP_SEED,
    SUCCESS_TOLERANCE_KM,
    success,
    summarize,
)

PROTOCOL_VERSION = "3"
#: Largest batch the vector env flies at once.
MAX_BATCH = 512
#: Most episodes in one chunk of single-env episodes (a chunk's index list is built when it is
#: submitted; this keeps each one small however large the suite).
MAX_SINGLE_CHUNK = 256
#: Memory one episode costs the evaluating process at its peak, bytes. Measured with
#: ``tracemalloc`` (which numpy reports to) around ``evaluate("mass-law", Suite(episodes=n),
#: executor="serial")``, ``write_results`` and ``read_results`` in one process, after a warm-up
#: suite (Python 3.11): the peak is the write's, which holds the records (0.8 kB each), their
#: JSON document, its text and the validator's summaries: 4.14 kB per episode at n = 4000
#: (slope 4.03 kB from 1000 to 4000, 4.27 kB from 200 to 1000); evaluate alone peaks at 2.5 kB,
#: a read at 2.7 kB. Rounded up to 4.5 KiB (tests/experiments/test_metrics_memory.py re-measures
#: the slope). The bootstrap is drawn in blocks
#: (:data:`~ascent_gym.experiments.evaluation.metrics.BOOTSTRAP_BLOCK`); all at once it peaked at
#: 34 kB
#: per episode.
BYTES_PER_EPISODE = 4608
_M_PER_KM = 1000.0


def episode_seed(suite_seed: int, index: int) -> int:
    """The reset seed of episode ``index`` of a suite seeded ``suite_seed`` (the one scheme)."""
    return int(np.random.SeedSequence(suite_seed, spawn_key=(index,)).generate_state(1)[0])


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
        return episode_seed(self.seed, index)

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
    timing: dict[str, Any] = field(default_factory=dict)
    errors: list[dict[str, Any]] = field(default_factory=list)
    #: The suite's identity as it was flown (:func:`suite_identity`); ``None``: resolve it now.
    identity: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        """The public results document (schema: ``docs/results.md``).

        The suite carries the ``fingerprint`` of the ``identity`` block (the resolved scenario,
        env options and protocol settings, :func:`suite_identity`) and the ignition plan's
        status, so files of different content are never ranked or paired together.
        """
        identity = self.identity if self.identity is not None else suite_identity(self.suite)[0]
        plan = identity["plan"]["status"]
        doc = {
            "policy": self.policy,
            "suite": {
                **self.suite.to_json(),
                "fingerprint": fingerprint(identity),
                "ignition_plan": plan,
            },
            "identity": identity,
            "summary": self.summary,
            "episodes": self.episodes,
            "timing": self.timing,
        }
        if self.errors:
            doc["errors"] = self.errors
        return doc


PolicySpec = str | Callable[..., Any]
#: Agents shipped in ``agents/pretrained/`` (``ascent train`` output), by spec name.
SHIPPED_AGENTS = ("ppo", "ppo-residual")


def shipped_agent_folder(name: str) -> Path:
    """Where shipped agent ``name`` lives (``agents/pretrained/NAME``), present or not."""
    import ascent_gym.agents

    if name not in SHIPPED_AGENTS:
        raise ValueError(f"no shipped agent {name!r}; shipped agents: {list(SHIPPED_AGENTS)}")
    return Path(ascent_gym.agents.__file__).resolve().parent / "pretrained" / name


def shipped_agent(name: str) -> Path:
    """The folder of shipped agent ``name``; ``ValueError`` if it is not in this checkout."""
    folder = shipped_agent_folder(name)
    if not (folder / "metadata.json").is_file():
        raise ValueError(f"no shipped agent {name!r} (looked in {folder})")
    return folder


def resolve_policy(spec: PolicySpec, env: Any, batched: bool) -> Any:
    """Build the policy named by ``spec`` for ``env`` (unwrapped single or vector env).

    Specs: ``mass-law`` (the guidance of the mass-law ascent guidance document),
    ``mass-law-tuned`` (with the two documented departures of
    :data:`~ascent_gym.baselines.mass_law.TUNED_SETTINGS`), ``open-loop``, ``optimal``, the
    shipped agents ``ppo`` and ``ppo-residual``, ``ppo:PATH`` (an agent folder written by
    :func:`ascent_gym.agents.ppo.export_agent` or ``ascent import-sb3``, loaded without
    unpickling code) and ``python:module:attr`` (a factory called as
    ``attr(env, batched=...)`` or a policy object; the module is found as ``python -m`` finds
    it, :func:`submitted_policy`).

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
        "mass-law-tuned": MassLawGuidance.tuned,
        "open-loop": OpenLoopPolicy,
        "optimal": OptimalPlayback,
    }
    if spec in builtin:
        return builtin[spec](env, batched=batched)
    if spec in SHIPPED_AGENTS:
        return resolve_policy(f"ppo:{shipped_agent(spec)}", env, batched)
    if spec.startswith("ppo:"):
        from ascent_gym.agents.ppo import PPOAgent

        path = spec[len("ppo:") :]
        if not path:
            raise ValueError(f"policy spec {spec!r} needs a path: ppo:PATH")
        return PPOAgent(path, env, batched=batched)
    if spec.startswith("python:"):
        target = submitted_policy(spec)
        # A policy object (it has reset) is used as it is; a class or function is a factory.
        if isinstance(target, type) or not hasattr(target, "reset"):
            return target(env, batched=batched)
        return target
    raise ValueError(
        f"unknown policy spec {spec!r}; use mass-law, mass-law-tuned, open-loop, optimal, "
        "ppo, ppo-residual, ppo:PATH or "
        "python:module:attr"
    )


def submitted_policy(spec: str) -> Any:
    """The object a ``python:module:attr`` spec names, imported as ``python -m`` would.

    The current directory comes first on ``sys.path`` (as ``python -m`` puts it), so
    ``ascent evaluate python:mypol:policy`` finds ``mypol.py`` in the folder it is run from,
    here and in the local executor's workers (which resolve the spec again, in the same
    folder). Ray workers only see modules installed on, or shipped to, the cluster.

    Raises
    ------
    ValueError
        If the spec is malformed or the module or attribute cannot be imported.
    """
    try:
        _, module, attr = spec.split(":", 2)
        if not module or not attr:
            raise ValueError("expected python:module:attr")
        here = os.getcwd()
        if sys.path[:1] != [here]:
            sys.path.insert(0, here)
        return getattr(importlib.import_module(module), attr)
    except (ValueError, ImportError, AttributeError) as err:
        raise ValueError(f"cannot resolve policy spec {spec!r}: {err}") from None


def declares_batched(target: Any) -> bool:
    """Whether a submitted policy (object, class or factory) says it flies in the vector env.

    It says so with an attribute ``batched = True`` (on the object, class or function) or, for
    a factory, with ``batched=True`` as the default of its ``batched`` parameter. Anything else
    is flown one episode at a time, which every policy supports.
    """
    if getattr(target, "batched", None) is True:
        return True
    if not callable(target):
        return False
    try:
        parameter = inspect.signature(target).parameters.get("batched")
    except (TypeError, ValueError):  # no signature (some builtins)
        return False
    return parameter is not None and parameter.default is True


def _default_batched(spec: PolicySpec) -> bool:
    """``evaluate``'s choice for ``batched=None`` (see :func:`evaluate`)."""
    if callable(spec):
        return declares_batched(spec)
    if spec.startswith("python:"):
        try:
            return declares_batched(submitted_policy(spec))
        except ValueError:  # not importable here: the workers import it, or report why not
            return False
    return True


def _record(index: int, seed: int, info: dict[str, Any]) -> dict[str, Any]:
    """One episode's record: plain Python numbers (km at this edge, as the keys say).

    Records hold only what the episode determines (no timings), so every executor and worker
    count gives the same records bit for bit; decision timings are in ``Results.timing``.
    """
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
    }


#: The step limit every protocol episode runs under (a wrapper setting, not an env option).
MAX_EPISODE_STEPS = 100_000
#: How episode ``i`` of a suite is seeded (part of a results file's identity).
EPISODE_SEEDING = "SeedSequence(suite seed, spawn_key=(i,)).generate_state(1)[0]"


def _env_options(suite: Suite) -> dict[str, Any]:
    return {
        "scenario": suite.scenario,
        "dispersions": not suite.nominal,
        "control_interval_s": suite.control_interval_s,
        "max_episode_steps": MAX_EPISODE_STEPS,
    }


def suite_identity(suite: Suite) -> tuple[dict[str, Any], str]:
    """What the episodes of ``suite`` depend on, fully resolved, and the ignition plan status.

    The identity has three blocks: ``scenario`` (every field of the resolved scenario,
    recursively: a scenario file is read now, so an edited file gives another identity),
    ``environment`` (every other field of the env's resolved
    :class:`~ascent_gym.envs.task.config.AscentConfig`: dispersions on/off, observation noise,
    pitch limit, altitude floor, reward weights, substeps, and any option added later) and
    ``protocol`` (version, episodes, suite seed, nominal flag, step limit, seeding scheme,
    success tolerance, bootstrap settings). Its fingerprint
    (:func:`~ascent_gym.experiments.evaluation.identity.fingerprint`) is what the leaderboard
    groups by.

    A fourth block, ``plan``, is the ignition plan the episodes start from (its status, coast
    time, ignition state, initial pitch and rate, planned burn and the targeter's RK4 step): the
    plan follows from the scenario, but a targeter change or a borderline convergence elsewhere
    would move every episode's start without touching the other blocks.

    The status is ``"converged"`` when the env's open-loop ignition plan converged and
    ``"fallback"`` when the env ignites at the staging state instead.
    """
    from ascent_gym.envs.task.config import make_config
    from ascent_gym.envs.task.ignition import PLAN_RK4_STEP_S, plan_ignition

    options = {k: v for k, v in _env_options(suite).items() if k != "max_episode_steps"}
    config = make_config(options)
    environment = {
        f.name: to_plain(getattr(config, f.name)) for f in fields(config) if f.name != "scenario"
    }
    plan = plan_ignition(config.scenario)
    identity = {
        "scenario": to_plain(config.scenario),
        "environment": environment,
        "protocol": {
            "version": PROTOCOL_VERSION,
            "env_id": "AscentEnv-v0",
            "episodes": suite.episodes,
            "seed": suite.seed,
            "nominal": suite.nominal,
            "max_episode_steps": _env_options(suite)["max_episode_steps"],
            "episode_seeding": EPISODE_SEEDING,
            "success_tolerance_km": SUCCESS_TOLERANCE_KM,
            "bootstrap_resamples": BOOTSTRAP_RESAMPLES,
            "bootstrap_seed": BOOTSTRAP_SEED,
        },
        "plan": {
            "status": plan.status,
            "ignition_time_s": plan.ignition_time_s,
            "ignition_state": list(plan.ignition_state),
            "initial_pitch_rad": plan.initial_pitch_rad,
            "pitch_rate_rad_s": plan.pitch_rate_rad_s,
            "burn_time_s": plan.burn_time_s,
            "rk4_step_s": PLAN_RK4_STEP_S,
        },
    }
    return identity, plan.status


def scenario_fingerprint(scenario: Any) -> str:
    """Fingerprint of a resolved scenario alone (what a chunk flew, checked by :func:`evaluate`)."""
    return fingerprint(to_plain(scenario))


@dataclass
class _Flown:
    """What flying some episodes gave: records, per-episode decision times, failures."""

    records: list[dict[str, Any]] = field(default_factory=list)
    decision_us: list[float] = field(default_factory=list)
    errors: list[dict[str, Any]] = field(default_factory=list)
    #: :func:`scenario_fingerprint` of the scenario the episodes flew ("" before any env).
    scenario: str = ""


def _fly_single(
    spec: PolicySpec,
    suite: Suite,
    indices: list[int],
    trace: list[list[dict[str, Any]]] | None = None,
    catch: bool = False,
) -> _Flown:
    """Fly episodes one at a time; with ``trace``, also keep every step's info.

    With ``catch``, an episode that raises is recorded in ``errors`` (index, seed, error) and
    the next one is flown.
    """
    env = gym.make("AscentEnv-v0", **_env_options(suite))
    flown = _Flown(scenario=scenario_fingerprint(env.unwrapped.config.scenario))
    policy = resolve_policy(spec, env.unwrapped, batched=False)
    for i in indices:
        seed = suite.episode_seed(i)
        try:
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
        except Exception as err:
            if not catch:
                raise
            flown.errors.append({"index": i, "seed": seed, "error": f"{type(err).__name__}: {err}"})
            continue
        if truncated and not terminated:
            info = {**info, **_truncated_end(env.unwrapped, info)}
        if trace is not None:
            trace.append(steps_info)
        flown.records.append(_record(i, seed, info))
        flown.decision_us.append(1e6 * spent / steps)
    return flown


def fly_episode(spec: PolicySpec, suite: Suite, index: int) -> list[dict[str, Any]]:
    """Every step's ``info`` of episode ``index`` of ``suite`` (for trajectory plots)."""
    trace: list[list[dict[str, Any]]] = []
    _fly_single(spec, suite, [index], trace)
    return trace[0]


def _truncated_end(env: Any, info: dict[str, Any]) -> dict[str, Any]:
    """End-of-episode values for an episode cut by the step limit."""
    from ascent_gym.envs.task.episode import end_of_episode

    state = (
        env.config.scenario.body.radius_m + info["altitude_m"],
        info["downrange_rad"],
        info["radial_speed_m_s"],
        info["horizontal_speed_m_s"],
        info["mass_kg"],
    )
    _, end = end_of_episode(env.config, state, info["time_s"], "truncated")
    return end


def _fly_batched(spec: PolicySpec, suite: Suite, indices: list[int]) -> _Flown:
    """Fly ``indices`` in waves of the vector env (bit-identical to the single env)."""
    n = min(MAX_BATCH, len(indices))
    env = gym.make_vec(
        "AscentEnv-v0", num_envs=n, vectorization_mode="vector_entry_point", **_env_options(suite)
    )
    flown = _Flown(scenario=scenario_fingerprint(env.config.scenario))
    policy = resolve_policy(spec, env, batched=True)
    for start in range(0, len(indices), n):
        wave = indices[start : start + n]
        count = len(wave)
        seeds = [suite.episode_seed(i) for i in wave] + [0] * (n - count)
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
        flown.records += [_record(wave[k], seeds[k], ended[k]) for k in range(count)]
        flown.decision_us += [1e6 * spent / steps / n] * count
    return flown


def _unbatch(info: dict[str, Any], k: int, terminated: bool, env: Any) -> dict[str, Any]:
    single = {
        key: value[k]
        for key, value in info.items()
        if not key.startswith("_") and not isinstance(value, dict)
    }
    if not terminated:
        single.update(_truncated_end(env, single))
    return single


def fly_chunk(spec: PolicySpec, suite: Suite, batched: bool, indices: list[int]) -> _Flown:
    """The executors' unit of work: episodes ``indices`` of ``suite``, failures isolated.

    A batched flight that raises is flown again one episode at a time (bit-identical), so a
    failure is reported with the index of the episode that raised and the chunk's other
    episodes are kept.
    """
    spec = materialize(spec)
    if batched:
        try:
            return _fly_batched(spec, suite, indices)
        except Exception:
            pass
    return _fly_single(spec, suite, indices, catch=True)


@dataclass(frozen=True)
class AgentFiles:
    """A ``ppo:PATH`` agent as data (its two files' contents), so it travels to any worker.

    ``label`` is the folder it was read from (what error messages name).
    """

    label: str
    metadata_json: str
    weights: bytes


def portable(spec: PolicySpec) -> PolicySpec | AgentFiles:
    """``ppo:PATH`` and shipped agents as :class:`AgentFiles` (workers need not see the path)."""
    if isinstance(spec, str) and (spec in SHIPPED_AGENTS or spec.startswith("ppo:")):
        if spec == "ppo:":
            raise ValueError(f"policy spec {spec!r} needs a path: ppo:PATH")
        from ascent_gym.agents.ppo import read_agent_files

        folder = shipped_agent(spec) if spec in SHIPPED_AGENTS else Path(spec[4:])
        try:  # size-checked before reading (a policy.pt linked to /dev/zero is refused)
            return AgentFiles(str(folder), *read_agent_files(folder))
        except ValueError as err:
            raise ValueError(f"policy spec {spec!r}: cannot read the agent ({err})") from None
    return spec


def materialize(spec: PolicySpec | AgentFiles) -> PolicySpec:
    """Worker side of :func:`portable`: a factory that builds the agent from its bytes in memory.

    Nothing is written: a worker leaves no agent copies behind, whatever ends it.
    """
    if not isinstance(spec, AgentFiles):
        return spec
    return functools.partial(_agent_from_files, spec)


def _agent_from_files(files: AgentFiles, env: Any, batched: bool) -> Any:
    from ascent_gym.agents.ppo import PPOAgent

    return PPOAgent.from_contents(
        files.metadata_json, files.weights, env, batched=batched, label=files.label
    )


class EvaluationError(RuntimeError):
    """Some episodes raised; ``results`` keeps every other episode, ``errors`` names them."""

    def __init__(self, results: Results) -> None:
        self.results = results
        first = results.errors[0]
        super().__init__(
            f"{len(results.errors)} of {results.suite.episodes} episodes raised (episode "
            f"{first['index']}: {first['error']}); the other episodes' results are kept"
        )


def _workers_used(executor: str, requested: int) -> int:
    if executor == "serial":
        return 1
    if executor == "ray":  # the cluster's CPUs, whoever started it
        import ray

        return int(ray.cluster_resources().get("CPU", requested))
    return requested


def _chunk_size(episodes: int, batched: bool, workers: int) -> int:
    if batched:  # the vector env is fast on one core: split only campaigns of many waves
        return min(MAX_BATCH, max(256, -(-episodes // workers)))
    return max(1, min(MAX_SINGLE_CHUNK, -(-episodes // (4 * workers))))


def _physical_memory_bytes() -> int | None:
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):  # pragma: no cover (not POSIX)
        return None


def check_episode_memory(episodes: int) -> None:
    """Refuse, before anything runs, a suite whose records cannot fit in this machine's memory.

    The chunks of a suite stream (:class:`~ascent_gym.experiments.evaluation.executors.Chunks`:
    nothing is
    built up front), but every episode's record is kept until the results file is written, at
    about :data:`BYTES_PER_EPISODE` each. A suite that would need more than the physical memory
    here (10^9 episodes: about 4.6 TB) fails now with one line rather than after days of flying.

    Raises
    ------
    ValueError
        Naming the episode count, the memory it needs and the memory there is.
    """
    total = _physical_memory_bytes()
    need = episodes * BYTES_PER_EPISODE
    if total is not None and need > total:
        raise ValueError(
            f"a suite of {episodes} episodes keeps about {need / 2**30:.0f} GiB of episode "
            f"records in memory until its results file is written, more than this machine's "
            f"{total / 2**30:.0f} GiB; fly fewer episodes (at most {total // BYTES_PER_EPISODE})"
        )


def evaluate(
    spec: PolicySpec,
    suite: Suite,
    *,
    batched: bool | None = None,
    executor: str = "local",
    address: str | None = None,
    workers: int | None = None,
    chunk_size: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Results:
    """Fly ``spec`` on every episode of ``suite``; per-episode records and summaries.

    ``batched=None`` uses the vector env for the built-in baselines and agents (all batched)
    and for submitted (``python:`` or callable) policies that declare themselves batched
    (:func:`declares_batched`), the single env for the other submitted ones; both give the same
    records. The executor (``"serial"``, ``"local"``
    processes, ``"ray"``; :mod:`ascent_gym.experiments.evaluation.executors`) maps chunks of episode
    indices to :func:`fly_chunk`; records are re-ordered by index, so every executor, worker
    count and chunk size gives the same records. ``workers`` defaults to the cores here (the
    cluster's for Ray). A batched chunk is at least 256 episodes: the vector env flies 200
    mass-law episodes in about 1 s on one core, less than starting worker processes costs.
    A callable spec (a factory) does not travel to other processes and always runs here.
    ``progress(done, total)`` is called as chunks finish.

    Raises
    ------
    EvaluationError
        If any episode raised; its ``results`` hold the other episodes and the errors.
    ValueError
        If the suite's records would not fit in memory (:func:`check_episode_memory`).
    """
    check_executor(executor, workers)
    check_episode_memory(suite.episodes)
    identity, _ = suite_identity(suite)  # what the episodes must fly, fixed before they do
    expected_scenario = fingerprint(identity["scenario"])
    if batched is None:
        batched = _default_batched(spec)
    if callable(spec):
        if executor == "ray":
            raise ValueError(
                "the ray executor needs a policy spec string (a factory does not travel)"
            )
        executor = "serial"
    n_workers = workers or os.cpu_count() or 1
    size = chunk_size or _chunk_size(suite.episodes, batched, n_workers)
    chunks = Chunks(suite.episodes, size)  # built one at a time, as they are submitted
    done = [0]

    def tick(outcome: _Flown | ChunkFailure) -> None:
        if isinstance(outcome, ChunkFailure):
            done[0] += len(outcome.items)
        else:
            done[0] += len(outcome.records) + len(outcome.errors)
        if progress is not None:
            progress(done[0], suite.episodes)

    # only a spec that leaves this process needs to carry its agent's bytes (map_chunks runs a
    # lone local chunk here)
    travels = executor == "ray" or (executor == "local" and len(chunks) > 1)
    started = time.perf_counter()
    outcomes = map_chunks(
        fly_chunk,
        (portable(spec) if travels else spec, suite, batched),
        chunks,
        executor=executor,
        address=address,
        workers=workers,
        progress=tick,
    )
    wall = time.perf_counter() - started
    if executor == "local" and len(chunks) == 1:
        executor = "serial"  # what map_chunks did: one chunk runs here, no pool
    flown = _Flown()
    for chunk, outcome in zip(chunks, outcomes, strict=True):
        if isinstance(outcome, _Flown):
            if outcome.scenario and outcome.scenario != expected_scenario:
                raise ValueError(
                    f"scenario {suite.scenario!r} changed while the suite was flown (episodes "
                    f"{chunk[0]}-{chunk[-1]} flew another version of it); nothing was written, "
                    "run it again"
                )
            flown.records += outcome.records
            flown.decision_us += outcome.decision_us
            flown.errors += outcome.errors
        else:  # the chunk failed before flying (e.g. the policy could not be built)
            flown.errors += [
                {"index": i, "seed": suite.episode_seed(i), "error": outcome.error} for i in chunk
            ]
    order = np.argsort([r["index"] for r in flown.records], kind="stable")
    records = [flown.records[k] for k in order]
    errors = sorted(flown.errors, key=lambda e: e["index"])
    label = spec if isinstance(spec, str) else getattr(spec, "__name__", repr(spec))
    timing = {
        "executor": executor,
        "workers": _workers_used(executor, n_workers),
        "chunks": len(chunks),
        "wall_s": wall,
        "episodes_per_s": suite.episodes / wall if wall > 0 else math.inf,
        "decision_time_us_median": float(np.median(flown.decision_us))
        if flown.decision_us
        else math.nan,
    }
    if all(isinstance(o, ChunkFailure) for o in outcomes):  # nothing flew: a bad spec
        raise ValueError(f"policy {label!r}: {outcomes[0].error}")
    summary = summarize_records(records) if records else {}
    results = Results(label, suite, records, summary, timing, errors, identity)
    if errors:
        raise EvaluationError(results)
    return results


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
        "terminations": {
            t: sum(r["termination"] == t for r in records)
            for t in sorted({r["termination"] for r in records})
        },
    }
