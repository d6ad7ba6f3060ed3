"""Flying a suite's episodes: the executors' unit of work, records, and agent transport.

:func:`fly_chunk` flies episode indices of a suite through the one episode loop
(:mod:`ascent_gym.envs.task.flight`) on the suite's task: batched policies in waves of up to
:data:`MAX_BATCH` rows, the others one episode at a time; row ``i`` of a wave reproduces the
episode flown alone bit for bit, so both give the same records. Episodes run to cutoff,
exhaustion or re-entry, with a step limit of :data:`MAX_EPISODE_STEPS`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

from ascent_gym.agents.registry import PolicySpec, agent_from_contents, build_policy, read_agent
from ascent_gym.envs.physics.units import M_PER_KM
from ascent_gym.envs.targeting.dispersions import seeded_generator
from ascent_gym.envs.task.flight import fly_batch, fly_episode
from ascent_gym.envs.task.task import AscentTask
from ascent_gym.envs.task.task3d import Ascent3DTask
from ascent_gym.experiments.evaluation.metrics import success, success_3d
from ascent_gym.experiments.evaluation.suite import (
    MAX_EPISODE_STEPS,
    TASK_3D,
    Suite,
    env_options,
    scenario_fingerprint,
)

#: Largest batch flown at once.
MAX_BATCH = 512


def _record(index: int, seed: int, info: dict[str, Any]) -> dict[str, Any]:
    """One episode's record: plain Python numbers (km at this edge, as the keys say).

    Records hold only what the episode determines (no timings), so every executor and worker
    count gives the same records bit for bit; decision timings are in ``Results.timing``.
    A 3-D episode (its ``info`` has ``wedge_rad``) adds the plane columns of
    :data:`PLANE_COLUMNS`, and its success also needs the wedge within its bound.
    """
    pe_km = float(info["periapsis_error_m"]) / M_PER_KM
    ap_km = float(info["apoapsis_error_m"]) / M_PER_KM
    termination = str(info["termination"])
    record = {
        "index": index,
        "seed": seed,
        "periapsis_altitude_km": float(info["periapsis_altitude_m"]) / M_PER_KM,
        "apoapsis_altitude_km": float(info["apoapsis_altitude_m"]) / M_PER_KM,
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
    if "wedge_rad" in info:
        for key, source in PLANE_COLUMNS.items():
            record[key] = float(info[source])
        record["success"] = bool(success_3d(termination, pe_km, ap_km, record["wedge_rad"]))
    return record


#: The plane columns of a 3-D episode's record, and the ``info`` key each one is read from
#: (:mod:`ascent_gym.envs.task.insertion3d`; angles in rad, as there).
PLANE_COLUMNS = {
    "height_error_km": "height_error_km",
    "wedge_rad": "wedge_rad",
    "plane_error_km": "plane_error_km",
    "inclination_error_rad": "inclination_error_rad",
    "node_error_rad": "raan_error_rad",
}


@dataclass
class _Flown:
    """What flying some episodes gave: records, per-episode decision times, failures."""

    records: list[dict[str, Any]] = field(default_factory=list)
    decision_us: list[float] = field(default_factory=list)
    errors: list[dict[str, Any]] = field(default_factory=list)
    #: :func:`scenario_fingerprint` of the scenario the episodes flew ("" before any env).
    scenario: str = ""


def suite_task(suite: Suite) -> AscentTask | Ascent3DTask:
    """The task the episodes of ``suite`` are flown on: the 3-D one for a 3-D scenario."""
    if suite.task == TASK_3D:
        return Ascent3DTask.from_options(**env_options(suite))
    return AscentTask.from_options(**env_options(suite))


def _episode_info(
    task: AscentTask | Ascent3DTask, episode: Any, termination: str | None
) -> dict[str, Any]:
    info = task.step_info(episode)
    info.update(task.outcome(episode, termination or "truncated")[1])
    return info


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
    task = suite_task(suite)
    flown = _Flown(scenario=scenario_fingerprint(task.scenario))
    policy = build_policy(spec, task, batched=False)
    for i in indices:
        seed = suite.episode_seed(i)
        try:
            rng = seeded_generator(seed)
            episode = task.begin(task.start(rng))
            policy.reset()
            flight = fly_episode(
                task, episode, policy, rng, max_steps=MAX_EPISODE_STEPS, trace=trace is not None
            )
        except Exception as err:
            if not catch:
                raise
            flown.errors.append({"index": i, "seed": seed, "error": f"{type(err).__name__}: {err}"})
            continue
        if trace is not None and flight.trace is not None:
            trace.append(flight.trace)
        flown.records.append(_record(i, seed, _episode_info(task, episode, flight.termination)))
        flown.decision_us.append(1e6 * flight.decision_s / max(flight.steps, 1))
    return flown


def trace_episode(spec: PolicySpec, suite: Suite, index: int) -> list[dict[str, Any]]:
    """Every step's ``info`` of episode ``index`` of ``suite`` (for trajectory plots)."""
    trace: list[list[dict[str, Any]]] = []
    _fly_single(spec, suite, [index], trace)
    return trace[0]


def _fly_batched(spec: PolicySpec, suite: Suite, indices: list[int]) -> _Flown:
    """Fly ``indices`` in waves of up to :data:`MAX_BATCH` rows (bit-identical to one by one)."""
    task = suite_task(suite)
    flown = _Flown(scenario=scenario_fingerprint(task.scenario))
    policy = build_policy(spec, task, batched=True)
    for first in range(0, len(indices), MAX_BATCH):
        wave = indices[first : first + MAX_BATCH]
        seeds = [suite.episode_seed(i) for i in wave]
        rngs = [seeded_generator(s) for s in seeds]
        batch = task.batch(len(wave))
        for k, rng in enumerate(rngs):
            task.begin_row(batch, k, task.start(rng))
        policy.reset()
        flight = fly_batch(task, batch, policy, rngs, max_steps=MAX_EPISODE_STEPS)
        for k, termination in enumerate(flight.terminations):
            info = task.row_info(batch, k)
            info.update(task.row_outcome(batch, k, termination or "truncated")[1])
            flown.records.append(_record(wave[k], seeds[k], info))
        per_row = 1e6 * flight.decision_s / max(flight.steps, 1) / len(wave)
        flown.decision_us += [per_row] * len(wave)
    return flown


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
    files = read_agent(spec) if isinstance(spec, str) else None
    return spec if files is None else AgentFiles(*files)


def materialize(spec: PolicySpec | AgentFiles) -> PolicySpec:
    """Worker side of :func:`portable`: a factory that builds the agent from its bytes in memory.

    Nothing is written: a worker leaves no agent copies behind, whatever ends it.
    """
    if not isinstance(spec, AgentFiles):
        return spec
    return functools.partial(_agent_from_files, spec)


def _agent_from_files(files: AgentFiles, task: AscentTask, batched: bool) -> Any:
    return agent_from_contents(files.metadata_json, files.weights, task, batched, files.label)
