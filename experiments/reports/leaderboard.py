"""The leaderboard: results files rendered as ranked Markdown tables, one per fingerprint.

Rows are ranked by the median insertion error. Every row of one table has the same
``suite.fingerprint`` (the SHA-256 of the resolved scenario, env options and protocol settings,
:func:`~ascent_gym.experiments.evaluation.protocol.suite_identity`), so the policies flew the same
physics
and the same episodes, and the paired column pairs episode by episode only inside a table.
Files whose fingerprints differ are never ranked or paired together: they get tables of their
own, and :func:`paired` refuses them with one line naming both files. Every file is validated
(:func:`~ascent_gym.experiments.evaluation.results_files.read_results`) before it is used.

The README holds the default track's table only: the suite ``Suite()`` (the default scenario,
200 dispersed episodes, suite seed 0, its own control interval) as this package resolves it
now (:func:`default_track_fingerprint`). Never hand-edited: ``ascent leaderboard
[--update-readme]`` regenerates it.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ascent_gym.agents.registry import POLICIES
from ascent_gym.envs.task.files import replace_section
from ascent_gym.experiments.evaluation.identity import fingerprint, short
from ascent_gym.experiments.evaluation.metrics import (
    BOOTSTRAP_RESAMPLES,
    SUCCESS_TOLERANCE_KM,
    paired_comparison,
)
from ascent_gym.experiments.evaluation.results_files import ResultsFileError, read_results
from ascent_gym.experiments.evaluation.suite import PROTOCOL_VERSION
from ascent_gym.experiments.reports.tables import format_table

BEGIN = "<!-- leaderboard:begin -->"
END = "<!-- leaderboard:end -->"
BASELINES = tuple(
    name for name, entry in POLICIES.items() if entry.kind == "baseline" and "ascent" in entry.tasks
)
#: Every row is compared with this policy on identical episodes (paired differences).
PAIRED_REFERENCE = "mass-law"


def _kind(policy: str) -> str:
    if policy in POLICIES:
        return POLICIES[policy].kind
    return "agent" if policy.startswith("ppo:") else "submitted"


def _errors(doc: dict[str, Any]) -> list[float]:
    return [float(e["insertion_error_km"]) for e in doc["episodes"]]


#: Key under which :func:`load` notes where a document was read from (never written).
SOURCE = "_source"


def source(doc: dict[str, Any]) -> str:
    """Where ``doc`` came from: its file, or its policy for a document built in memory."""
    return str(doc.get(SOURCE, f"<{doc['policy']} results>"))


class ResultsMismatchError(ValueError):
    """Two results files that cannot be paired or ranked together (one line, both named)."""


def paired(doc: dict[str, Any], reference: dict[str, Any]) -> dict[str, Any]:
    """Episode-by-episode comparison of two results documents (``paired_comparison``).

    Raises
    ------
    ResultsMismatchError
        If their fingerprints differ (other physics or other episodes) or their episodes do
        not have the same indices and seeds.
    """
    a, b = doc["suite"]["fingerprint"], reference["suite"]["fingerprint"]
    if a != b:
        raise ResultsMismatchError(
            f"cannot pair {source(doc)} with {source(reference)}: different fingerprints "
            f"({short(a)} vs {short(b)}), so not the same physics and episodes"
        )
    keys = [(e["index"], e["seed"]) for e in doc["episodes"]]
    if keys != [(e["index"], e["seed"]) for e in reference["episodes"]]:
        raise ResultsMismatchError(
            f"cannot pair {source(doc)} with {source(reference)}: their episodes differ"
        )
    return paired_comparison(_errors(doc), _errors(reference))


def _paired_cell(doc: dict[str, Any], reference: dict[str, Any] | None) -> str:
    if reference is None or doc is reference:
        return "-"
    cmp = paired(doc, reference)
    lo, hi = cmp["ci95"]
    return (
        f"{cmp['median_difference_km']:+.3f} [{lo:+.3f}, {hi:+.3f}], {cmp['wins']}/{cmp['losses']}"
    )


def _training_notes(documents: list[dict[str, Any]]) -> list[str]:
    """One line per shipped agent on the board: its training budget and wall time."""
    import json

    from ascent_gym.agents.registry import SHIPPED_AGENTS, shipped_agent

    lines = []
    for name in SHIPPED_AGENTS:
        if not any(d["policy"] == name for d in documents):
            continue
        try:
            record = json.loads((shipped_agent(name) / "metadata.json").read_text())["record"]
            lines.append(
                f"`{name}`: PPO, seeds {record['seeds']} x {record['timesteps_per_seed']:,} "
                f"decisions each, {record['wall_s_all_seeds'] / 60:.1f} min of training in all "
                f"({record['hardware_note']}); shipped: seed {record['selected_seed']} at "
                f"{record['selected_checkpoint_timesteps']:,} decisions, chosen on "
                f"{record['selection']['suite']['episodes']} selection episodes (suite seed "
                f"{record['selection']['suite']['seed']}, not the leaderboard's)."
            )
        except (ValueError, KeyError, OSError):
            lines.append(f"`{name}`: no training record in its metadata.")
    return ["Training budget: " + " ".join(lines)] if lines else []


def shipped_policies(scenario: str) -> list[str]:
    """The baselines, and the shipped agents trained on ``scenario`` (agents fly only there)."""
    import json

    from ascent_gym.agents.registry import SHIPPED_AGENTS, shipped_agent

    policies = list(BASELINES)
    for name in SHIPPED_AGENTS:
        try:
            folder = shipped_agent(name)
        except ValueError:
            continue
        meta = json.loads((folder / "metadata.json").read_text(encoding="utf-8"))
        if meta.get("record", {}).get("config", {}).get("scenario") == scenario:
            policies.append(name)
    return policies


def run(
    scenarios: Iterable[str],
    episodes: int,
    seed: int,
    results: str | Path,
    **executor_options: Any,
) -> list[Path]:
    """Evaluate every shipped policy on each scenario's suite; the results files written.

    ``executor_options`` (``executor``, ``address``, ``workers``) go to the protocol's
    :func:`~ascent_gym.experiments.evaluation.protocol.evaluate`.
    """
    from ascent_gym.experiments.evaluation.protocol import evaluate
    from ascent_gym.experiments.evaluation.results_files import results_path, write_results
    from ascent_gym.experiments.evaluation.suite import Suite

    paths = []
    for scenario in scenarios:
        suite = Suite(scenario, episodes, seed)
        for spec in shipped_policies(scenario):
            outcome = evaluate(spec, suite, **executor_options)
            paths.append(write_results(outcome, results_path(results, spec, suite)))
    return paths


class ResultsFilesError(ValueError):
    """Several bad results files: one line per file (``str`` joins them with newlines)."""

    def __init__(self, errors: list[ResultsFileError]) -> None:
        self.errors = errors
        super().__init__("\n".join(str(e) for e in errors))


def load(paths: Iterable[str | Path]) -> list[dict[str, Any]]:
    """Read and validate results files; each document notes its file under :data:`SOURCE`.

    Raises
    ------
    ResultsFilesError
        If any file is refused (every bad file is named, one line each).
    """
    documents, errors = [], []
    for p in paths:
        try:
            doc = read_results(p)
        except ResultsFileError as err:
            errors.append(err)
            continue
        doc[SOURCE] = str(p)
        documents.append(doc)
    if errors:
        raise ResultsFilesError(errors)
    return documents


def default_track_fingerprint() -> str:
    """The fingerprint of the default track (``Suite()``) as this package resolves it now."""
    from ascent_gym.experiments.evaluation.suite import Suite, suite_identity

    return fingerprint(suite_identity(Suite())[0])


def tracks(documents: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Documents grouped by fingerprint, each group sorted by policy.

    Raises
    ------
    ResultsMismatchError
        If one fingerprint holds two files of the same policy (which one ranks?).
    """
    groups: dict[str, list[dict[str, Any]]] = {}
    for doc in documents:
        group = groups.setdefault(doc["suite"]["fingerprint"], [])
        twin = next((d for d in group if d["policy"] == doc["policy"]), None)
        if twin is not None:
            raise ResultsMismatchError(
                f"{source(twin)} and {source(doc)} both hold {doc['policy']!r} on the same "
                "suite; keep one"
            )
        group.append(doc)
    return {k: sorted(v, key=lambda d: d["policy"]) for k, v in groups.items()}


def render(documents: list[dict[str, Any]], *, only_default_track: bool = False) -> str:
    """One ranked table per fingerprint (the default track first), with the method stated.

    With ``only_default_track`` (what goes into the README), only the default track's table.

    Raises
    ------
    ResultsMismatchError
        Two files of one policy on one suite; with ``only_default_track``, no file of it.
    """
    groups = tracks(documents)
    default = default_track_fingerprint()
    if only_default_track:
        if default not in groups:
            raise ResultsMismatchError(
                f"no results of the default track (fingerprint {short(default)}: the default "
                "scenario, 200 dispersed episodes, suite seed 0) among "
                f"{len(documents)} file(s); run 'ascent leaderboard --run' first"
            )
        groups = {default: groups[default]}
    documents = [d for docs in groups.values() for d in docs]

    def order(item: tuple[str, list[dict[str, Any]]]) -> tuple[bool, str]:
        s = item[1][0]["suite"]
        return item[0] != default, str(
            (
                s["scenario"],
                not s["dispersions"],
                s["episodes"],
                s["seed"],
                s.get("control_interval_s"),
            )
        ) + item[0]

    blocks = []
    for fp, docs in sorted(groups.items(), key=order):
        s = docs[0]["suite"]
        scenario, episodes, seed = s["scenario"], s["episodes"], s["seed"]
        interval = s.get("control_interval_s")
        docs = sorted(docs, key=lambda d: float(d["summary"]["insertion_error_km"]["median"]))
        reference = next((d for d in docs if d["policy"] == PAIRED_REFERENCE), None)
        rows = []
        for rank, d in enumerate(docs, 1):
            ins = d["summary"]["insertion_error_km"]
            lo, hi = ins["ci95"]
            rows.append(
                [
                    rank,
                    d["policy"],
                    _kind(d["policy"]),
                    f"{ins['median']:.3f} [{lo:.3f}, {hi:.3f}]",
                    f"{ins['iqm']:.3f}",
                    f"{ins['p95']:.3f}",
                    f"{100 * d['summary']['success_rate']:.1f} %",
                    f"{d['summary']['propellant_used_kg']['median']:.0f}",
                    f"{d['timing']['decision_time_us_median']:.1f}",
                    _paired_cell(d, reference),
                    len(d["episodes"]),
                ]
            )
        kind = "dispersed" if s["dispersions"] else "nominal"
        blocks.append(
            "\n".join(
                [
                    f"**{scenario}**, {episodes} {kind} episodes"
                    + ("" if interval is None else f", {interval:g} s control interval")
                    + f", suite seed {seed}, protocol v{PROTOCOL_VERSION}, fingerprint {short(fp)}"
                    + ("" if s["ignition_plan"] == "converged" else ", no open-loop plan"),
                    "",
                    format_table(
                        [
                            "rank",
                            "policy",
                            "kind",
                            "insertion error median [95% CI] (km)",
                            "IQM (km)",
                            "p95 (km)",
                            "success",
                            "propellant (kg)",
                            "decision (us/step)",
                            f"vs {PAIRED_REFERENCE}: median diff [95% CI] (km), wins/losses",
                            "episodes",
                        ],
                        rows,
                    ),
                ]
            )
        )
    method = (
        "Method: every policy flies the same seeded episodes (episode i reset with "
        "SeedSequence(seed, spawn_key=(i,))). Insertion error = RMS of the periapsis and "
        "apoapsis height errors; success = cutoff with both within "
        f"{SUCCESS_TOLERANCE_KM:g} km; CIs are percentile bootstraps over episodes "
        f"({BOOTSTRAP_RESAMPLES} resamples); IQM = mean of the middle 50 %. Ranked by median. "
        f"The paired column is the median over episodes of (error - {PAIRED_REFERENCE}'s error "
        "on the same episode), with its bootstrap CI (negative: better), and the episodes "
        "each side wins."
    )
    method += (
        " Tables are per fingerprint (the SHA-256 of the resolved scenario, env options and "
        "protocol settings): files with different fingerprints are never ranked or paired "
        "together."
    )
    return "\n\n".join([*blocks, *_training_notes(documents), method])


def update_readme(readme: str | Path, table: str) -> None:
    """Replace the text between the leaderboard markers of ``readme`` (atomic write).

    Raises
    ------
    ValueError
        If the markers are missing or out of order.
    """
    replace_section(readme, BEGIN, END, table)
