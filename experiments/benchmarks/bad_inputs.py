"""Benchmark: a catalogue of bad inputs, and how many of them are handled.

Tries every case of a fixed catalogue (no randomness: the same cases every run) across seven
classes: the single env, the vector env, scenarios built in Python, scenario files, agent
folders, the targeter, results files and the CLI, and prints per class how many were tried
and how many were handled.

"Handled" means one of two things, decided per case in the catalogue:

* an **error case** raised a documented exception type (``ValueError``, ``TypeError``,
  ``RuntimeError`` or a project subclass of them such as ``TargetingError``) with a message of
  one line, raised in this project's own code (or by gymnasium's own checks of ``gym.make``'s
  arguments), not a raw ``json``/``numpy``/``torch`` error
  (``JSONDecodeError``, ``UnicodeDecodeError``, ``KeyError``, ``OverflowError`` and the like
  count as unhandled even though some are ``ValueError`` subclasses); through the CLI: exit
  code 1 with one ``ascent: error:`` line, or argparse's usage error (exit 2), and no traceback;
* an **accepted case** is a documented behaviour that must work (a UTF-8 byte-order mark, a
  numpy integer seed, a list-of-lists covariance, an integer action) and did.

A case that takes longer than :data:`CASE_TIMEOUT_S` counts as unhandled (a hang). The process
caps its address space at 4 GiB above what it holds after its imports, so a case that would
exhaust memory (a ``policy.pt`` linked to ``/dev/zero``) ends in ``MemoryError``, counted as
unhandled, instead of taking the machine down.

``--docs`` writes the table, and the list of any case still unhandled, into
``docs/badinput.md`` between its markers (:func:`write_docs`), so that page shows what this
script measured rather than a hand-kept count; it needs the whole catalogue (no ``--class``).

Run: ``python -m ascent_gym.experiments.benchmarks.bad_inputs [--class C] [--verbose]
[--docs]``.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import dataclasses
import io
import json
import math
import os
import resource
import shutil
import signal
import sys
import tempfile
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

import ascent_gym.agents.ppo as _ppo
import ascent_gym.envs
from ascent_gym.agents.ppo import PPOAgent
from ascent_gym.envs.physics.vehicles import Engine, Vehicle
from ascent_gym.envs.targeting.dispersions import Dispersions
from ascent_gym.envs.task.files import replace_section
from ascent_gym.envs.task.scenario_files import dumps_scenario, load_scenario, scenario_to_dict
from ascent_gym.envs.task.scenarios import DEFAULT_SCENARIO, SCENARIOS, InitialState, TargetOrbit

#: Longest a case may take before it counts as a hang, s.
CASE_TIMEOUT_S = 30
CLASSES = ("env", "vector-env", "scenario", "scenario-file", "agent", "targeter", "results", "cli")
_ROOT = Path(ascent_gym.envs.__file__).resolve().parent.parent
# gymnasium's own checks of gym.make's arguments (TimeLimit's step limit) are documented API
_OWN = (
    *(str(_ROOT / d) for d in ("envs", "baselines", "agents", "experiments")),
    str(Path(gym.__file__).resolve().parent),
)
_DOCUMENTED = (ValueError, TypeError, RuntimeError)
_RAW = (json.JSONDecodeError, UnicodeError, OverflowError)


@dataclass(frozen=True)
class Case:
    """One bad input: ``run(workdir)`` either raises (``accept=False``) or returns truthy."""

    klass: str
    name: str
    run: Callable[[Path], Any]
    accept: bool = False


@dataclass
class Outcome:
    """What a case gave: handled or not, and the one line that says why."""

    case: Case
    handled: bool
    detail: str


class _Hang(BaseException):
    pass


def _alarm(signum: int, frame: Any) -> None:
    raise _Hang


def _raised_here(err: BaseException) -> bool:
    """Whether the innermost frame of ``err``'s traceback is in this project's code."""
    frames = traceback.extract_tb(err.__traceback__)
    return bool(frames) and frames[-1].filename.startswith(_OWN)


def judge(case: Case, workdir: Path) -> Outcome:
    """Run ``case`` and decide whether it was handled (see the module docstring)."""
    signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(CASE_TIMEOUT_S)
    try:
        value = case.run(workdir)
    except _Hang:
        return Outcome(case, False, f"no answer in {CASE_TIMEOUT_S} s")
    except MemoryError:
        return Outcome(case, False, "MemoryError")
    except Exception as err:
        message = str(err)
        line = f"{type(err).__name__}: {message}"
        if case.accept:
            return Outcome(case, False, f"refused a documented input: {line}")
        ok = (
            isinstance(err, _DOCUMENTED)
            and not isinstance(err, _RAW)
            and "\n" not in message.strip()
            and bool(message.strip())
            and _raised_here(err)
        )
        return Outcome(case, ok, line[:300])
    finally:
        signal.alarm(0)
    if case.accept:
        return Outcome(case, bool(value), "accepted" if value else f"accepted wrongly: {value!r}")
    if isinstance(value, _CliResult):
        return Outcome(case, value.handled, value.detail)
    return Outcome(case, False, f"no error (returned {type(value).__name__})")


# --- the single env and the vector env -----------------------------------------------------
_ENVS: dict[str, Any] = {}


def _single() -> Any:
    if "single" not in _ENVS:
        _ENVS["single"] = gym.make("AscentEnv-v0").unwrapped
    env = _ENVS["single"]
    env.reset(seed=0)
    return env


def _vector(n: int = 2) -> Any:
    key = f"vector{n}"
    if key not in _ENVS:
        _ENVS[key] = gym.make_vec(
            "AscentEnv-v0", num_envs=n, vectorization_mode="vector_entry_point"
        )
    env = _ENVS[key]
    env.reset(seed=0)
    return env


_BAD_ACTIONS: dict[str, Any] = {
    "complex": np.array([0.5 + 0.5j]),
    "complex, zero imaginary part": np.array([0.5 + 0j]),
    "string array": np.array(["0.5"]),
    "string": "0.5",
    "object array": np.array([object()]),
    "None": None,
    "dict": {"pitch": 0.5},
    "list of strings": ["a"],
    "bool array": np.array([True]),
    "NaN": np.array([np.nan]),
    "+inf": np.array([np.inf]),
    "-inf": np.array([-np.inf]),
    "shape (2,)": np.array([0.1, 0.2]),
    "shape (1, 1)": np.array([[0.1]]),
    "empty": np.array([]),
    "datetime": np.array([np.datetime64("2020-01-01")]),
    "bytes": np.array([b"1"]),
}
_GOOD_ACTIONS: dict[str, Any] = {
    "integer list": [0],
    "float16": np.array([0.25], dtype=np.float16),
    "1e300 (clipped)": np.array([1e300]),
    "python float list": [0.3],
}


def _step(action: Any) -> Callable[[Path], Any]:
    return lambda _: _single().step(action)


def _vstep(action: Any) -> Callable[[Path], Any]:
    """The bad action as the batch of two (one row per sub-environment) where it is an array."""
    batch = np.stack([action, action]) if isinstance(action, np.ndarray) else action
    return lambda _: _vector().step(batch)


def _fresh_single_step(_: Path) -> Any:
    env = gym.make("AscentEnv-v0").unwrapped
    return env.step(np.array([0.0]))


def _fresh_vector_step(_: Path) -> Any:
    env = gym.make_vec("AscentEnv-v0", num_envs=2, vectorization_mode="vector_entry_point")
    return env.step(np.zeros((2, 1)))


def _after_end(_: Path) -> Any:
    env = _single()
    done = False
    while not done:
        _, _, done, _, _ = env.step(np.array([0.0]))
    return env.step(np.array([0.0]))


def _make(**options: Any) -> Callable[[Path], Any]:
    return lambda _: gym.make("AscentEnv-v0", **options).reset(seed=0)


def _make_vec(**options: Any) -> Callable[[Path], Any]:
    return lambda _: gym.make_vec(
        "AscentEnv-v0", vectorization_mode="vector_entry_point", **options
    ).reset(seed=0)


def _same_episode(seed: Any, reference: int) -> Callable[[Path], bool]:
    def run(_: Path) -> bool:
        a, _ = _single().reset(seed=seed)
        b, _ = _single().reset(seed=reference)
        return bool(np.array_equal(a, b))

    return run


def _vsame_episode(seed: Any, reference: Any) -> Callable[[Path], bool]:
    def run(_: Path) -> bool:
        a, _ = _vector().reset(seed=seed)
        b, _ = _vector().reset(seed=reference)
        return bool(np.array_equal(a, b))

    return run


def env_cases() -> list[Case]:
    cases = [Case("env", f"action: {k}", _step(v)) for k, v in _BAD_ACTIONS.items()]
    cases += [
        Case("env", f"action: {k}", lambda _, v=v: _single().step(v) is not None, accept=True)
        for k, v in _GOOD_ACTIONS.items()
    ]
    cases += [
        Case("env", "step before reset", _fresh_single_step),
        Case("env", "step after the episode ended", _after_end),
        Case("env", "seed np.int64", _same_episode(np.int64(5), 5), accept=True),
        Case("env", "seed np.uint32", _same_episode(np.uint32(5), 5), accept=True),
        Case("env", "seed -1", lambda _: _single().reset(seed=-1)),
        Case("env", "seed 1.5", lambda _: _single().reset(seed=1.5)),
        Case("env", "seed '3'", lambda _: _single().reset(seed="3")),
        Case("env", "seed True", lambda _: _single().reset(seed=True)),
        Case("env", "seed [1]", lambda _: _single().reset(seed=[1])),
        Case("env", "unknown option", _make(no_such_option=1)),
        Case("env", "control_interval_s 0", _make(control_interval_s=0.0)),
        Case("env", "control_interval_s -1", _make(control_interval_s=-1.0)),
        Case("env", "control_interval_s NaN", _make(control_interval_s=math.nan)),
        Case("env", "control_interval_s '1'", _make(control_interval_s="1")),
        Case("env", "control_interval_s 1e-9", _make(control_interval_s=1e-9)),
        Case("env", "max_episode_steps 0", _make(max_episode_steps=0)),
        Case("env", "render_mode 'bogus'", _make(render_mode="bogus")),
        Case("env", "scenario 'no-such-preset'", _make(scenario="no-such-preset")),
        Case("env", "scenario 42", _make(scenario=42)),
        Case("env", "scenario 'missing.toml'", _make(scenario="missing.toml")),
        Case("env", "observation_noise -1", _make(observation_noise=-1.0)),
        Case("env", "dispersions 'yes'", _make(dispersions="yes")),
        Case("env", "reset options not a dict", lambda _: _single().reset(seed=0, options=3)),
    ]
    return cases


def vector_cases() -> list[Case]:
    cases = [
        Case("vector-env", f"action: {k}", _vstep(v))
        for k, v in _BAD_ACTIONS.items()
        if k not in ("shape (2,)", "shape (1, 1)", "empty")
    ]
    cases += [
        Case("vector-env", "actions shape (2,)", lambda _: _vector().step(np.zeros(2))),
        Case("vector-env", "actions shape (3, 1)", lambda _: _vector().step(np.zeros((3, 1)))),
        Case("vector-env", "actions ragged", lambda _: _vector().step([[0.1], [0.1, 0.2]])),
        Case("vector-env", "one NaN row", lambda _: _vector().step(np.array([[0.0], [np.nan]]))),
        Case("vector-env", "step before reset", _fresh_vector_step),
        Case("vector-env", "seed np.int64", _vsame_episode(np.int64(4), 4), accept=True),
        Case(
            "vector-env",
            "seed list of numpy ints",
            _vsame_episode([np.int64(4), np.int32(5)], [4, 5]),
            accept=True,
        ),
        Case("vector-env", "seed list too short", lambda _: _vector().reset(seed=[1])),
        Case("vector-env", "seed list with a string", lambda _: _vector().reset(seed=[1, "x"])),
        Case("vector-env", "seed 2.5", lambda _: _vector().reset(seed=2.5)),
        Case("vector-env", "seed -4", lambda _: _vector().reset(seed=-4)),
        Case(
            "vector-env",
            "reset_mask of wrong shape",
            lambda _: _vector().reset(options={"reset_mask": [True]}),
        ),
        Case("vector-env", "num_envs 0", _make_vec(num_envs=0)),
        Case("vector-env", "num_envs 1.5", _make_vec(num_envs=1.5)),
        Case("vector-env", "num_envs '2'", _make_vec(num_envs="2")),
        Case("vector-env", "render_mode 'human'", _make_vec(num_envs=2, render_mode="human")),
    ]
    return cases


# --- scenarios built in Python --------------------------------------------------------------
_SC = SCENARIOS[DEFAULT_SCENARIO]
_D = _SC.dispersions


def _disp(cov: Any) -> Callable[[Path], Any]:
    return lambda _: Dispersions(
        cov, _D.thrust_sigma_fraction, _D.pitch_sigma_rad, _D.yaw_sigma_rad
    )


def _flies_with(cov: Any) -> Callable[[Path], bool]:
    def run(_: Path) -> bool:
        sc = dataclasses.replace(_SC, dispersions=_disp(cov)(_))
        obs, _info = gym.make("AscentEnv-v0", scenario=sc).reset(seed=1)
        ref, _info = gym.make("AscentEnv-v0").reset(seed=1)
        return bool(np.array_equal(obs, ref))

    return run


def scenario_cases() -> list[Case]:
    cov = [list(r) for r in _D.state_covariance]
    asym = copy.deepcopy(cov)
    asym[0][1] = 1.0
    neg = copy.deepcopy(cov)
    neg[0][0] = -1.0
    nan = copy.deepcopy(cov)
    nan[2][2] = math.nan
    text = [[str(x) for x in r] for r in cov]
    v = _SC.vehicle
    e = v.engine
    return [
        Case("scenario", "list-of-lists covariance", _flies_with(cov), accept=True),
        Case("scenario", "numpy covariance", _flies_with(np.array(cov)), accept=True),
        Case("scenario", "covariance 5 x 5", _disp([r[:5] for r in cov[:5]])),
        Case("scenario", "covariance ragged", _disp([*cov[:5], [1.0]])),
        Case("scenario", "covariance not symmetric", _disp(asym)),
        Case("scenario", "covariance not positive", _disp(neg)),
        Case("scenario", "covariance NaN", _disp(nan)),
        Case("scenario", "covariance of strings", _disp(text)),
        Case("scenario", "covariance None", _disp(None)),
        Case("scenario", "thrust 10**400", lambda _: Engine(10**400, e.exhaust_velocity_m_s)),
        Case("scenario", "thrust -1", lambda _: Engine(-1.0, e.exhaust_velocity_m_s)),
        Case("scenario", "thrust '981e3'", lambda _: Engine("981e3", e.exhaust_velocity_m_s)),
        Case("scenario", "exhaust velocity NaN", lambda _: Engine(e.thrust_n, math.nan)),
        Case(
            "scenario",
            "dry mass above gross",
            lambda _: Vehicle(v.name, v.gross_mass_kg, v.gross_mass_kg * 2, e),
        ),
        Case("scenario", "gross mass 0", lambda _: Vehicle(v.name, 0.0, 0.0, e)),
        Case("scenario", "engine not an Engine", lambda _: Vehicle(v.name, 1e4, 1e3, "merlin")),
        Case("scenario", "flight-path angle 2 rad", lambda _: InitialState(8e4, 2300.0, 2.0)),
        Case("scenario", "altitude -1", lambda _: InitialState(-1.0, 2300.0, 0.1)),
        Case("scenario", "apoapsis below periapsis", lambda _: TargetOrbit(2e5, 1e5)),
        Case("scenario", "inclination 4 rad", lambda _: TargetOrbit(2e5, 2e5, 4.0)),
        Case("scenario", "empty name", lambda _: dataclasses.replace(_SC, name="")),
        Case("scenario", "name 3", lambda _: dataclasses.replace(_SC, name=3)),
        Case("scenario", "cutoff 'bogus'", lambda _: dataclasses.replace(_SC, cutoff="bogus")),
        Case(
            "scenario",
            "control interval 0",
            lambda _: dataclasses.replace(_SC, control_interval_s=0.0),
        ),
        Case("scenario", "body 'earth'", lambda _: dataclasses.replace(_SC, body="earth")),
    ]


# --- scenario files -----------------------------------------------------------------------
_JSON = dumps_scenario(_SC, "json")
_TOML = dumps_scenario(_SC, "toml")


def _file(name: str, content: bytes | str | None = None, link: str | None = None) -> Callable:
    def run(work: Path) -> Any:
        path = work / name
        if link is not None:
            os.symlink(link, path)
        elif isinstance(content, str):
            path.write_text(content, encoding="utf-8")
        elif content is not None:
            path.write_bytes(content)
        return load_scenario(path)

    return run


def _loads_back(name: str, content: bytes) -> Callable[[Path], bool]:
    def run(work: Path) -> bool:
        (work / name).write_bytes(content)
        return load_scenario(work / name) == _SC

    return run


def _edit(change: Callable[[dict], None]) -> str:
    data = scenario_to_dict(_SC)
    change(data)
    return json.dumps(data)


def _set(path: str, value: Any) -> Callable[[dict], None]:
    def change(data: dict) -> None:
        *head, last = path.split(".")
        for key in head:
            data = data[key]
        data[last] = value

    return change


def scenario_file_cases() -> list[Case]:
    j, t = _JSON, _TOML
    utf8 = j.encode()
    at = utf8.index(b"Falcon")
    return [
        Case(
            "scenario-file",
            "JSON with a BOM",
            _loads_back("s.json", b"\xef\xbb\xbf" + j.encode()),
            True,
        ),
        Case(
            "scenario-file",
            "TOML with a BOM",
            _loads_back("s.toml", b"\xef\xbb\xbf" + t.encode()),
            True,
        ),
        Case(
            "scenario-file",
            "invalid UTF-8 (JSON)",
            _file("s.json", utf8[:at] + b"\xff" + utf8[at:]),
        ),
        Case(
            "scenario-file",
            "invalid UTF-8 (TOML)",
            _file("s.toml", t.encode().replace(b"earth", b"ea\xferth")),
        ),
        Case("scenario-file", "UTF-16 file", _file("s.json", j.encode("utf-16"))),
        Case(
            "scenario-file",
            "duplicate JSON key",
            _file(
                "s.json", j.replace('"thrust_n": 981000.0', '"thrust_n": 981000.0, "thrust_n": 1.0')
            ),
        ),
        Case(
            "scenario-file",
            "duplicate TOML key",
            _file(
                "s.toml", t.replace("thrust_n = 981000.0", "thrust_n = 981000.0\nthrust_n = 1.0")
            ),
        ),
        Case(
            "scenario-file",
            "integer 1e309 (JSON)",
            _file("s.json", j.replace('"thrust_n": 981000.0', '"thrust_n": 1' + "0" * 309)),
        ),
        Case(
            "scenario-file",
            "integer of 5000 digits (JSON)",
            _file("s.json", j.replace('"thrust_n": 981000.0', '"thrust_n": 1' + "0" * 5000)),
        ),
        Case(
            "scenario-file",
            "integer 1e309 (TOML)",
            _file("s.toml", t.replace("thrust_n = 981000.0", "thrust_n = 1" + "0" * 309)),
        ),
        Case(
            "scenario-file",
            "integer of 5000 digits (TOML)",
            _file("s.toml", t.replace("thrust_n = 981000.0", "thrust_n = 1" + "0" * 5000)),
        ),
        Case(
            "scenario-file",
            "float 1e400 (JSON: inf)",
            _file("s.json", j.replace('"thrust_n": 981000.0', '"thrust_n": 1e400')),
        ),
        Case(
            "scenario-file",
            "NaN (JSON)",
            _file("s.json", j.replace('"thrust_n": 981000.0', '"thrust_n": NaN')),
        ),
        Case(
            "scenario-file",
            "inf (TOML)",
            _file("s.toml", t.replace("thrust_n = 981000.0", "thrust_n = inf")),
        ),
        Case(
            "scenario-file", "nested 100 000 deep", _file("s.json", "[" * 100_000 + "]" * 100_000)
        ),
        Case("scenario-file", "linked to /dev/zero", _file("s.json", link="/dev/zero")),
        Case(
            "scenario-file",
            "a folder",
            lambda w: (w / "d.json").mkdir() or load_scenario(w / "d.json"),
        ),
        Case("scenario-file", "missing", _file("missing.json")),
        Case("scenario-file", "empty", _file("s.json", "")),
        Case("scenario-file", "2 MB of spaces", _file("s.json", j + " " * 2_000_000)),
        Case("scenario-file", "extension .yaml", _file("s.yaml", j)),
        Case("scenario-file", "JSON array", _file("s.json", "[1, 2]")),
        Case("scenario-file", "JSON string", _file("s.json", '"falcon"')),
        Case("scenario-file", "binary garbage", _file("s.json", bytes(range(256)))),
        Case("scenario-file", "TOML syntax error", _file("s.toml", t.replace("[body]", "[body"))),
        Case("scenario-file", "unknown field", _file("s.json", _edit(_set("vehicle.thrust", 1.0)))),
        Case(
            "scenario-file",
            "missing field",
            _file("s.json", _edit(lambda d: d["vehicle"].pop("dry_mass_kg"))),
        ),
        Case(
            "scenario-file",
            "string for a number",
            _file("s.json", _edit(_set("vehicle.gross_mass_kg", "1e5"))),
        ),
        Case(
            "scenario-file",
            "bool for a number",
            _file("s.json", _edit(_set("vehicle.gross_mass_kg", True))),
        ),
        Case(
            "scenario-file",
            "null for a number",
            _file("s.json", _edit(_set("vehicle.gross_mass_kg", None))),
        ),
        Case(
            "scenario-file",
            "table for a number",
            _file("s.json", _edit(_set("vehicle.gross_mass_kg", {}))),
        ),
        Case(
            "scenario-file", "number for a table", _file("s.json", _edit(_set("vehicle.engine", 3)))
        ),
        Case(
            "scenario-file",
            "covariance ragged",
            _file("s.json", _edit(_set("dispersions.state_covariance", [[1.0], [1.0, 2.0]]))),
        ),
        Case(
            "scenario-file",
            "covariance of strings",
            _file("s.json", _edit(_set("dispersions.state_covariance", [["a"] * 6] * 6))),
        ),
        Case(
            "scenario-file",
            "covariance a number",
            _file("s.json", _edit(_set("dispersions.state_covariance", 1.0))),
        ),
        Case("scenario-file", "name a number", _file("s.json", _edit(_set("name", 3)))),
        Case("scenario-file", "cutoff unknown", _file("s.json", _edit(_set("cutoff", "bogus")))),
        Case(
            "scenario-file",
            "negative altitude",
            _file("s.json", _edit(_set("initial_state.altitude_m", -5.0))),
        ),
    ]


# --- agent folders ------------------------------------------------------------------------
def _agent_dir(work: Path) -> Path:
    from ascent_gym.agents.registry import shipped_agent

    folder = work / "agent"
    shutil.copytree(shipped_agent("ppo"), folder)
    return folder


def _agent(edit: Callable[[Path], None], via: str = "folder") -> Callable[[Path], Any]:
    def run(work: Path) -> Any:
        folder = _agent_dir(work)
        edit(folder)
        if via == "spec":
            from ascent_gym.experiments.evaluation.flights import portable

            return portable(f"ppo:{folder}")
        return PPOAgent(folder, _single())

    return run


def _meta(change: Callable[[dict], None]) -> Callable[[Path], None]:
    def edit(folder: Path) -> None:
        meta = json.loads((folder / "metadata.json").read_text())
        change(meta)
        (folder / "metadata.json").write_text(json.dumps(meta))

    return edit


def _weights(
    data: bytes | None = None, link: str | None = None, size: int | None = None
) -> Callable:
    def edit(folder: Path) -> None:
        path = folder / "policy.pt"
        path.unlink()
        if link:
            os.symlink(link, path)
        elif size is not None:
            with open(path, "wb") as handle:
                handle.truncate(size)
        elif data is not None:
            path.write_bytes(data)

    return edit


class _Payload:
    def __reduce__(self) -> tuple:
        return (print, ("pickled code ran",))


def _pickled(folder: Path) -> None:
    buffer = io.BytesIO()
    torch.save({"x": _Payload()}, buffer)
    (folder / "policy.pt").write_bytes(buffer.getvalue())


def _arch(**fields: Any) -> Callable[[dict], None]:
    return lambda m: m["architecture"].update(fields)


def agent_cases() -> list[Case]:
    raw = (_ROOT / "agents" / "pretrained" / "ppo" / "policy.pt").read_bytes()
    cases = [
        Case("agent", "shipped agent", lambda w: _agent(lambda f: None)(w) is not None, True),
        Case("agent", "policy.pt -> /dev/zero", _agent(_weights(link="/dev/zero"))),
        Case(
            "agent",
            "policy.pt -> /dev/zero (ppo: spec)",
            _agent(_weights(link="/dev/zero"), "spec"),
        ),
        Case(
            "agent",
            "policy.pt 1 byte over the limit",
            _agent(_weights(size=getattr(_ppo, "MAX_WEIGHTS_BYTES", 64 << 20) + 1)),
        ),
        Case("agent", "policy.pt missing", _agent(_weights())),
        Case(
            "agent",
            "policy.pt a folder",
            _agent(lambda f: (f / "policy.pt").unlink() or (f / "policy.pt").mkdir()),
        ),
        Case("agent", "policy.pt empty", _agent(_weights(b""))),
        Case("agent", "policy.pt truncated", _agent(_weights(raw[: len(raw) // 2]))),
        Case("agent", "policy.pt random bytes", _agent(_weights(os.urandom(4096)))),
        Case("agent", "policy.pt with pickled code", _agent(_pickled)),
        Case("agent", "metadata.json missing", _agent(lambda f: (f / "metadata.json").unlink())),
        Case(
            "agent",
            "metadata.json -> /dev/zero",
            _agent(
                lambda f: (
                    (f / "metadata.json").unlink() or os.symlink("/dev/zero", f / "metadata.json")
                )
            ),
        ),
        Case(
            "agent",
            "metadata.json not JSON",
            _agent(lambda f: (f / "metadata.json").write_text("{")),
        ),
        Case(
            "agent",
            "metadata.json invalid UTF-8",
            _agent(lambda f: (f / "metadata.json").write_bytes(b'{"a": "\xff"}')),
        ),
        Case(
            "agent",
            "metadata.json nested 100 000 deep",
            _agent(lambda f: (f / "metadata.json").write_text("[" * 100_000 + "]" * 100_000)),
        ),
        Case(
            "agent",
            "metadata.json a list",
            _agent(lambda f: (f / "metadata.json").write_text("[]")),
        ),
        Case("agent", "format unknown", _agent(_meta(lambda m: m.update(format="other")))),
        Case("agent", "architecture missing", _agent(_meta(lambda m: m.pop("architecture")))),
        Case(
            "agent",
            "net_arch [4096, 4096] (33 M parameters)",
            _agent(_meta(_arch(net_arch=[4096, 4096]))),
        ),
        Case("agent", "net_arch [10**9]", _agent(_meta(_arch(net_arch=[10**9])))),
        Case("agent", "net_arch 100 layers", _agent(_meta(_arch(net_arch=[8] * 100)))),
        Case("agent", "net_arch [-1]", _agent(_meta(_arch(net_arch=[-1])))),
        Case("agent", "net_arch '64'", _agent(_meta(_arch(net_arch="64")))),
        Case(
            "agent",
            "net_arch {'pi': [10**7]}",
            _agent(_meta(_arch(net_arch={"pi": [10**7], "vf": [8]}))),
        ),
        Case("agent", "observation_size 7", _agent(_meta(_arch(observation_size=7)))),
        Case("agent", "observation_size 10**12", _agent(_meta(_arch(observation_size=10**12)))),
        Case("agent", "action_size 2", _agent(_meta(_arch(action_size=2)))),
        Case("agent", "activation unknown", _agent(_meta(_arch(activation="gelu")))),
        Case("agent", "weights of another architecture", _agent(_meta(_arch(net_arch=[32, 32])))),
        Case("agent", "normalization missing", _agent(_meta(lambda m: m.pop("normalization")))),
        Case(
            "agent",
            "normalization.mean short",
            _agent(_meta(lambda m: m["normalization"].update(mean=[0.0]))),
        ),
        Case(
            "agent",
            "normalization.var negative",
            _agent(_meta(lambda m: m["normalization"].update(var=[-1.0] * 8))),
        ),
        Case(
            "agent",
            "normalization.clip 'x'",
            _agent(_meta(lambda m: m["normalization"].update(clip="x"))),
        ),
        Case("agent", "residual_scale -1", _agent(_meta(lambda m: m.update(residual_scale=-1.0)))),
        Case(
            "agent",
            "decision_interval_s 'x'",
            _agent(_meta(lambda m: m.update(decision_interval_s="x"))),
        ),
    ]
    return cases


# --- the targeter -------------------------------------------------------------------------
def _problem() -> Any:
    from ascent_gym.envs.task.ignition import ascent_problem

    return ascent_problem(_SC, 0.3, -1e-3)


def _replace_problem(**fields: Any) -> Callable[[Path], Any]:
    return lambda _: dataclasses.replace(_problem(), **fields)


def _solve_with(**settings: Any) -> Callable[[Path], Any]:
    def run(_: Path) -> Any:
        from ascent_gym.envs.targeting.problem import MinmaxSettings
        from ascent_gym.envs.targeting.solver import solve

        return solve(_problem(), MinmaxSettings(**settings), require_converged=True)

    return run


def targeter_cases() -> list[Case]:
    from ascent_gym.envs.targeting.constraints import Constraint
    from ascent_gym.envs.targeting.problem import Burn
    from ascent_gym.experiments.targeting.target_campaign import monte_carlo

    def mc(n: Any) -> Callable[[Path], Any]:
        def run(_: Path) -> Any:
            from ascent_gym.envs.task.ignition import plan_ignition

            plan = plan_ignition(_SC)
            return monte_carlo(plan.problem, plan.result, _D, n, 0, executor="serial")

        return run

    burn = _problem().burn
    return [
        Case("targeter", "no constraints", _replace_problem(constraints=())),
        Case("targeter", "unknown constraint", lambda _: Constraint("apoapsis_height", 1.0)),
        Case("targeter", "constraint target NaN", lambda _: Constraint("radius_m", math.nan)),
        Case("targeter", "negative tolerance", lambda _: Constraint("radius_m", 1.0, -1.0)),
        Case("targeter", "objective with a target", lambda _: Constraint("min_eccentricity", 1.0)),
        Case("targeter", "free control unknown", _replace_problem(free=("throttle",))),
        Case("targeter", "free controls repeated", _replace_problem(free=("pitch", "pitch"))),
        Case("targeter", "integrator 'euler'", _replace_problem(integrator="euler")),
        Case("targeter", "rk4 step 0", _replace_problem(rk4_step_s=0.0)),
        Case("targeter", "rk4 step NaN", _replace_problem(rk4_step_s=math.nan)),
        Case("targeter", "ignition guess outside bounds", _replace_problem(ignition_guess_s=-5.0)),
        Case("targeter", "burn thrust 0", lambda _: Burn(0.0, 1.0, duration_s=10.0)),
        Case("targeter", "burn mass flow -1", lambda _: Burn(1e5, -1.0, duration_s=10.0)),
        Case("targeter", "burn duration and cutoff", lambda _: Burn(1e5, 1.0, 10.0, burn.cutoff)),
        Case(
            "targeter",
            "burn longer than the propellant",
            _replace_problem(burn=Burn(burn.thrust_n, burn.mass_flow_kg_s, duration_s=1e5)),
        ),
        Case("targeter", "settings max_iterations 0", _solve_with(max_iterations=0)),
        Case("targeter", "settings max_iterations -3", _solve_with(max_iterations=-3)),
        Case("targeter", "settings bound 0", _solve_with(bound=0.0)),
        Case(
            "targeter", "settings step_scales zero", _solve_with(step_scales=(0.0, 0.0, 0.0, 0.0))
        ),
        Case("targeter", "settings step_scales short", _solve_with(step_scales=(1.0,))),
        Case("targeter", "settings jacobian_update 'bogus'", _solve_with(jacobian_update="bogus")),
        Case("targeter", "settings lambda_up NaN", _solve_with(lambda_up=math.nan)),
        Case("targeter", "Monte Carlo 0 samples", mc(0)),
        Case("targeter", "Monte Carlo -5 samples", mc(-5)),
        Case("targeter", "Monte Carlo 2.5 samples", mc(2.5)),
    ]


# --- results files ------------------------------------------------------------------------
_RESULTS: dict[str, Any] = {}


def _valid_results() -> dict[str, Any]:
    if "doc" not in _RESULTS:
        from ascent_gym.experiments.evaluation.protocol import evaluate
        from ascent_gym.experiments.evaluation.results_files import write_results
        from ascent_gym.experiments.evaluation.suite import Suite

        results = evaluate("mass-law", Suite(episodes=8, seed=1), executor="serial")
        with tempfile.TemporaryDirectory() as tmp:
            path = write_results(results, Path(tmp) / "r.json")
            _RESULTS["doc"] = json.loads(path.read_text())
    return copy.deepcopy(_RESULTS["doc"])


def _results(
    content: Callable[[], bytes | str] | None = None,
    edit: Callable[[dict], None] | None = None,
    name: str = "r.json",
    link: str | None = None,
) -> Callable[[Path], Any]:
    def run(work: Path) -> Any:
        folder = work / "results"
        folder.mkdir()
        path = folder / name
        if link:
            os.symlink(link, path)
        elif edit is not None:
            doc = _valid_results()
            edit(doc)
            path.write_text(json.dumps(doc))
        elif content is not None:
            data = content()
            path.write_bytes(data.encode() if isinstance(data, str) else data)
        return _cli(["leaderboard", "--results", str(folder)])(work)

    return run


def _summary(key: str, value: Any) -> Callable[[dict], None]:
    return lambda d: d["summary"]["insertion_error_km"].update({key: value})


def results_cases() -> list[Case]:
    def valid_text() -> str:
        return json.dumps(_valid_results())

    return [
        Case("results", "not JSON", _results(lambda: "{")),
        Case("results", "empty", _results(lambda: "")),
        Case("results", "a JSON list", _results(lambda: "[]")),
        Case("results", "invalid UTF-8", _results(lambda: b'{"policy": "\xff"}')),
        Case("results", "with a BOM", _results(lambda: b"\xef\xbb\xbf" + valid_text().encode())),
        Case("results", "linked to /dev/zero", _results(link="/dev/zero")),
        Case("results", "nested 100 000 deep", _results(lambda: "[" * 100_000 + "]" * 100_000)),
        Case("results", "missing summary", _results(edit=lambda d: d.pop("summary"))),
        Case("results", "suite a string", _results(edit=lambda d: d.update(suite="x"))),
        Case("results", "summary a list", _results(edit=lambda d: d.update(summary=[]))),
        Case("results", "episodes a number", _results(edit=lambda d: d.update(episodes=3))),
        Case(
            "results",
            "protocol version 0",
            _results(edit=lambda d: d["suite"].update(protocol_version="0")),
        ),
        Case("results", "median forged to 1e-4 km", _results(edit=_summary("median", 1e-4))),
        Case("results", "median a string", _results(edit=_summary("median", "small"))),
        Case(
            "results",
            "median NaN",
            _results(lambda: valid_text().replace('"median": ', '"median": NaN, "x": ', 1)),
        ),
        Case(
            "results", "CI not bracketing the median", _results(edit=_summary("ci95", [5.0, 6.0]))
        ),
        Case("results", "CI of one number", _results(edit=_summary("ci95", [1.0]))),
        Case(
            "results",
            "success rate 1.5",
            _results(edit=lambda d: d["summary"].update(success_rate=1.5)),
        ),
        Case(
            "results",
            "an episode's error edited",
            _results(edit=lambda d: d["episodes"][0].update(insertion_error_km=99.0)),
        ),
        Case(
            "results",
            "an episode missing a key",
            _results(edit=lambda d: d["episodes"][0].pop("termination")),
        ),
        Case(
            "results",
            "duplicate key",
            _results(lambda: valid_text().replace('{"policy": ', '{"policy": "x", "policy": ', 1)),
        ),
        Case(
            "results", "a partial campaign", _results(lambda: valid_text(), name="r.partial.json")
        ),
        Case(
            "results",
            "episodes count not the suite's",
            _results(edit=lambda d: d["suite"].update(episodes=9)),
        ),
    ]


# --- the CLI ------------------------------------------------------------------------------
@dataclass(frozen=True)
class _CliResult:
    handled: bool
    detail: str


def _cli(argv: list[str], expect_code: tuple[int, ...] = (1, 2)) -> Callable[[Path], _CliResult]:
    def run(work: Path) -> _CliResult:
        from ascent_gym.experiments import cli

        out, err = io.StringIO(), io.StringIO()
        with (
            contextlib.redirect_stdout(out),
            contextlib.redirect_stderr(err),
            contextlib.chdir(work),
        ):
            try:
                code = cli.main([a.replace("WORK", str(work)) for a in argv])
            except SystemExit as exit_:  # argparse
                code = int(exit_.code or 0)
        lines = err.getvalue().strip().splitlines()
        last = lines[-1] if lines else ""
        if code == 1:
            ok = len(lines) == 1 and last.startswith("ascent: error:")
        elif code == 2:
            ok = bool(lines) and lines[0].startswith("usage:") and ": error:" in last
        else:
            ok = False
        ok = ok and code in expect_code and "Traceback" not in err.getvalue()
        return _CliResult(ok, f"exit {code}: {last[:250]}")

    return run


def cli_cases() -> list[Case]:
    bad_file = "WORK/bad.json"

    def with_bad_file(argv: list[str]) -> Callable[[Path], _CliResult]:
        def run(work: Path) -> _CliResult:
            (work / "bad.json").write_text('{"name": 3}')
            return _cli(argv)(work)

        return run

    ev = ["evaluate"]
    return [
        Case("cli", "evaluate unknown spec", _cli([*ev, "no-such-policy"])),
        Case("cli", "evaluate ppo: without a path", _cli([*ev, "ppo:"])),
        Case("cli", "evaluate ppo:missing-folder", _cli([*ev, "ppo:WORK/nothing"])),
        Case("cli", "evaluate python:no_module:x", _cli([*ev, "python:no_such_module_x:f"])),
        Case("cli", "evaluate python:os:missing", _cli([*ev, "python:os:no_such_attribute"])),
        Case("cli", "evaluate python:os (no attr)", _cli([*ev, "python:os"])),
        Case("cli", "evaluate --episodes 0", _cli([*ev, "mass-law", "--episodes", "0"])),
        Case("cli", "evaluate --episodes -5", _cli([*ev, "mass-law", "--episodes", "-5"])),
        Case("cli", "evaluate --episodes 1e9", _cli([*ev, "mass-law", "--episodes", "1e9"])),
        Case(
            "cli", "evaluate --episodes 10**12", _cli([*ev, "mass-law", "--episodes", str(10**12)])
        ),
        Case("cli", "evaluate --seed -1", _cli([*ev, "mass-law", "--seed", "-1"])),
        Case("cli", "evaluate --workers 0", _cli([*ev, "mass-law", "--workers", "0"])),
        Case("cli", "evaluate --executor bogus", _cli([*ev, "mass-law", "--executor", "bogus"])),
        Case("cli", "evaluate --address with local", _cli([*ev, "mass-law", "--address", "auto"])),
        Case("cli", "evaluate --json in /proc", _cli([*ev, "mass-law", "--json", "/proc/x.json"])),
        Case("cli", "evaluate --json a folder", _cli([*ev, "mass-law", "--json", "WORK"])),
        Case(
            "cli",
            "evaluate --json under a file",
            _cli([*ev, "mass-law", "--json", "/dev/null/x.json"]),
        ),
        Case(
            "cli",
            "evaluate --scenario missing file",
            _cli([*ev, "mass-law", "--scenario", "WORK/no.toml"]),
        ),
        Case(
            "cli",
            "evaluate --scenario bad file",
            with_bad_file([*ev, "mass-law", "--scenario", bad_file]),
        ),
        Case(
            "cli",
            "evaluate --scenario unknown preset",
            _cli([*ev, "mass-law", "--scenario", "mars-leo"]),
        ),
        Case("cli", "scenarios --export unknown", _cli(["scenarios", "--export", "nope"])),
        Case("cli", "scenarios --format yaml", _cli(["scenarios", "--format", "yaml"])),
        Case("cli", "target unknown case", _cli(["target", "nope"])),
        Case(
            "cli",
            "target --monte-carlo 0",
            _cli(["target", "falcon9-leo200", "--monte-carlo", "0"]),
        ),
        Case(
            "cli",
            "target --json in /proc",
            _cli(["target", "falcon9-leo200", "--json", "/proc/x.json"]),
        ),
        Case(
            "cli",
            "target --plot in /proc",
            _cli(["target", "falcon9-leo200", "--monte-carlo", "2", "--plot", "/proc/x.png"]),
        ),
        Case("cli", "target bad scenario file", with_bad_file(["target", bad_file])),
        Case("cli", "leaderboard empty folder", _cli(["leaderboard", "--results", "WORK"])),
        Case("cli", "leaderboard missing folder", _cli(["leaderboard", "--results", "WORK/none"])),
        Case(
            "cli",
            "leaderboard --update-readme in /proc",
            _cli(["leaderboard", "--results", "WORK", "--update-readme", "/proc/README.md"]),
        ),
        Case("cli", "plot empty folder", _cli(["plot", "--results", "WORK"])),
        Case("cli", "train unknown agent", _cli(["train", "sac"])),
        Case("cli", "train --timesteps 0", _cli(["train", "ppo", "--timesteps", "0"])),
        Case("cli", "train --n-envs 0", _cli(["train", "ppo", "--n-envs", "0"])),
        Case("cli", "no command", _cli([])),
        Case("cli", "unknown command", _cli(["fly"])),
    ]


CATALOGUE: dict[str, Callable[[], list[Case]]] = {
    "env": env_cases,
    "vector-env": vector_cases,
    "scenario": scenario_cases,
    "scenario-file": scenario_file_cases,
    "agent": agent_cases,
    "targeter": targeter_cases,
    "results": results_cases,
    "cli": cli_cases,
}


def run(classes: tuple[str, ...] = CLASSES) -> list[Outcome]:
    """Judge every case of ``classes``, each in a fresh temporary folder."""
    outcomes = []
    for klass in classes:
        for case in CATALOGUE[klass]():
            with tempfile.TemporaryDirectory() as tmp:
                outcomes.append(judge(case, Path(tmp)))
    return outcomes


def table(outcomes: list[Outcome]) -> str:
    """Tried and handled per class, as a Markdown table."""
    from ascent_gym.experiments.reports.tables import format_table

    rows = []
    for klass in CLASSES:
        mine = [o for o in outcomes if o.case.klass == klass]
        if mine:
            rows.append([klass, len(mine), sum(o.handled for o in mine)])
    rows.append(["all", len(outcomes), sum(o.handled for o in outcomes)])
    return format_table(["class", "tried", "handled"], rows)


DOCS_PAGE = Path(__file__).resolve().parents[2] / "docs" / "badinput.md"
BEGIN = "<!-- bad-input table: generated by experiments/benchmarks/bad_inputs.py --docs -->"
END = "<!-- end of generated table -->"


def docs_text(outcomes: list[Outcome]) -> str:
    """The generated section of the docs page: a summary line, the table, the unhandled cases."""
    bad = [o for o in outcomes if not o.handled]
    lines = [
        f"{len(outcomes)} cases tried, {len(outcomes) - len(bad)} handled "
        "(`python -m ascent_gym.experiments.benchmarks.bad_inputs --docs`).",
        "",
        table(outcomes),
        "",
    ]
    if bad:
        lines.append("Still unhandled:")
        lines.append("")
        lines += [f"- {o.case.klass} `{o.case.name}`: {o.detail}" for o in bad]
    else:
        lines.append("No case is unhandled.")
    return "\n".join(lines)


def write_docs(text: str, page: Path = DOCS_PAGE) -> None:
    """Replace the generated section of ``page`` (between the markers) with ``text``."""
    replace_section(page, BEGIN, END, text)


def _cap_memory(extra_bytes: int = 4 << 30) -> None:
    with contextlib.suppress(OSError, ValueError):
        size = int(Path("/proc/self/statm").read_text().split()[0]) * resource.getpagesize()
        resource.setrlimit(resource.RLIMIT_AS, (size + extra_bytes, resource.RLIM_INFINITY))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--class",
        dest="klass",
        action="append",
        choices=CLASSES,
        help="only these classes (repeatable)",
    )
    parser.add_argument(
        "--verbose", action="store_true", help="list every case, not only the unhandled"
    )
    parser.add_argument(
        "--docs",
        action="store_true",
        help=f"also write the table into {DOCS_PAGE.name} (the whole catalogue only)",
    )
    args = parser.parse_args(argv)
    if args.docs and args.klass:
        parser.error("--docs writes the whole catalogue's table: leave out --class")
    torch.set_num_threads(1)
    gym.logger.min_level = 40  # the cases' own warnings are not what is measured
    _cap_memory()
    outcomes = run(tuple(args.klass or CLASSES))
    print(table(outcomes))
    print()
    for o in outcomes:
        if args.verbose or not o.handled:
            mark = "ok " if o.handled else "BAD"
            print(f"{mark} {o.case.klass:13s} {o.case.name}: {o.detail}")
    if args.docs:
        write_docs(docs_text(outcomes))
        print(f"wrote the table into {DOCS_PAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
