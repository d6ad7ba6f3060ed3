"""Results files: one JSON document per policy x suite, written atomically, checked on read.

Fields (public API): ``policy``, ``suite`` (``scenario``, ``episodes``, ``seed``, ``nominal``,
``protocol_version``), ``summary`` (``insertion_error_km``, ``periapsis_error_km`` and
``apoapsis_error_km`` each with ``median``, ``iqm``, ``p95``, ``max``, ``ci95`` and the
per-statistic ``*_ci95``; ``success_rate``; ``propellant_used_kg`` with ``median``;
``terminations``), ``episodes`` (per episode: ``index``, ``seed``, ``periapsis_error_km``,
``apoapsis_error_km``, ``insertion_error_km``, ``propellant_used_kg``, ``burn_time_s``,
``termination``, ...), ``timing`` (``executor``, ``workers``, ``chunks``, ``wall_s``,
``episodes_per_s``, ``decision_time_us_median``: how the run went, not what it found) and
``provenance`` (``package_version``, ``git_commit``, ``date``, ``hardware``). Everything but
``timing`` and ``provenance`` is the same whatever executor or worker count produced it.

A campaign in which some episodes raised is written only as a ``*.partial.json`` file with an
``errors`` list; :func:`read_results` refuses it, so it never reaches a leaderboard.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

from ascent_gym.experiments.atomic import write_json_atomic
from ascent_gym.experiments.protocol import PROTOCOL_VERSION, Results

REQUIRED = ("policy", "suite", "summary", "episodes", "timing", "provenance")


def provenance() -> dict[str, str]:
    """Package version, git commit (if in a checkout), UTC date and hardware."""
    try:
        version = metadata.version("ascent-gym")
    except metadata.PackageNotFoundError:
        version = "unknown"
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).resolve().parent,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = "unknown"
    return {
        "package_version": version,
        "git_commit": commit,
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "hardware": f"{platform.machine()} {platform.processor() or ''}".strip()
        + f", Python {platform.python_version()}",
    }


def _finite(value: Any) -> Any:
    """JSON has no inf/NaN: store them as strings ("inf"), documented."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def results_path(folder: str | Path, spec: str, suite: Any) -> Path:
    """The conventional file name of ``spec``'s results on ``suite`` in ``folder``."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in spec)
    kind = "nominal" if suite.nominal else "dispersed"
    return Path(folder) / f"{safe}__{suite.scenario}__{kind}{suite.episodes}__seed{suite.seed}.json"


def write_results(results: Results, path: str | Path) -> Path:
    """Write the results document atomically (temp file + rename)."""
    doc = {**results.to_json(), "provenance": provenance()}
    return write_json_atomic(path, _finite(doc))


def read_results(path: str | Path) -> dict[str, Any]:
    """Read and check a results file.

    Raises
    ------
    ValueError
        If the file is not valid JSON, lacks a field, comes from another protocol version
        (results of different versions are never mixed) or is a partial campaign.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: not a readable results file ({err})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: a results file holds one JSON object")
    missing = [k for k in REQUIRED if k not in doc]
    if missing:
        raise ValueError(f"{path}: missing field(s) {missing}")
    version = doc["suite"].get("protocol_version") if isinstance(doc["suite"], dict) else None
    if version != PROTOCOL_VERSION:
        raise ValueError(
            f"{path}: protocol version {version!r}, this package evaluates with "
            f"{PROTOCOL_VERSION!r}; re-run it rather than mix versions"
        )
    if doc.get("errors"):
        raise ValueError(
            f"{path}: a partial campaign ({len(doc['errors'])} episodes raised); "
            "fix them and re-run rather than rank it"
        )
    return doc
