"""The leaderboard: results files rendered as ranked Markdown tables, one per fingerprint.

Rows are ranked by the median insertion error; beside the median, IQM and p95 every table
shows the certification columns: the p99.73 of the insertion error, the failures ``k / n`` and
the failure rate with its one-sided 90 % Clopper-Pearson upper bound
(:func:`~ascent_gym.experiments.evaluation.metrics.certification`, computed from the
episodes, so results files written before those columns existed rank too). Every row of one
table has the same ``suite.fingerprint`` (the SHA-256 of the resolved scenario, env options and
protocol settings, :func:`~ascent_gym.experiments.evaluation.protocol.suite_identity`), so the
policies flew the same physics and the same episodes, and the paired column pairs episode by
episode only inside a table.
Files whose fingerprints differ are never ranked or paired together: they get tables of their
own, and :func:`paired` refuses them with one line naming both files. Every file is validated
(:func:`~ascent_gym.experiments.evaluation.results_files.read_results`) before it is used.

The README holds the tracks' tables (:data:`TRACKS`): the planar default track, the suite
``Suite()`` (the default scenario, 200 dispersed episodes, suite seed 0, its own control
interval) as this package resolves it now (:func:`default_track_fingerprint`), then the 3-D
track (``falcon9-iss``, 200 dispersed episodes, suite seed 0), whose table adds the plane
columns. Each track pairs its rows with its own reference policy and flies its own number of
episodes: fault and uncertainty tracks at least :data:`CERTIFICATION_EPISODES`. Never hand-edited:
``ascent leaderboard [--run] [--update-readme]`` regenerates it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ascent_gym.agents.registry import POLICIES
from ascent_gym.envs.task.files import replace_section
from ascent_gym.envs.task.insertion3d import SUCCESS_WEDGE_RAD
from ascent_gym.envs.task.scenarios import DEFAULT_SCENARIO, DEFAULT_SCENARIO_3D
from ascent_gym.experiments.evaluation.identity import fingerprint, short
from ascent_gym.experiments.evaluation.metrics import (
    BOOTSTRAP_RESAMPLES,
    CERTIFICATION_EPISODES,
    CERTIFICATION_RELIABILITY,
    CONFIDENCE,
    SUCCESS_TOLERANCE_KM,
    TAIL_PERCENTILE,
    TAIL_QUANTILE_MIN_EPISODES,
    certification,
    paired_comparison,
)
from ascent_gym.experiments.evaluation.results_files import ResultsFileError, read_results
from ascent_gym.experiments.evaluation.suite import (
    PLANAR_TASK,
    PROTOCOL_VERSION,
    TASK_3D,
    Suite,
    identity_task,
    resolve_suite_scenario,
    scenario_task,
    suite_identity,
)
from ascent_gym.experiments.reports.tables import format_table

BEGIN = "<!-- leaderboard:begin -->"
END = "<!-- leaderboard:end -->"
BASELINES = tuple(name for name, entry in POLICIES.items() if entry.kind == "baseline")
#: Episodes of a track that is not a certification campaign (the published tracks' size).
TRACK_EPISODES = 200
#: Marks a p99.73 taken on fewer than ``TAIL_QUANTILE_MIN_EPISODES`` episodes (not an estimate).
TAIL_MARK = "*"


def needs_certification(scenario: str) -> bool:
    """Whether ``scenario`` (a preset or a file) is a fault or uncertainty scenario.

    It is where its ``faults`` differ from their type's default (every model off) or it names
    a ``navigation`` error model (``None``: perfect navigation); its track is then scored on a
    certification-size campaign (:data:`CERTIFICATION_EPISODES`).
    """
    sc = resolve_suite_scenario(scenario)
    faults = getattr(sc, "faults", None)
    faulty = faults is not None and faults != type(faults)()
    return faulty or getattr(sc, "navigation", None) is not None


@dataclass(frozen=True)
class Track:
    """A leaderboard track: a scenario and a suite size, and the policy its rows are paired with.

    ``references`` lists the reference policy by preference: the first one registered is used
    (a track can name a policy that is still to come, and the one to use meanwhile).
    ``episodes`` is the suite size the track is flown and published at; a fault or uncertainty
    track (:func:`needs_certification`) needs at least :data:`CERTIFICATION_EPISODES`, so that
    its failure rate's upper bound can certify (zero failures bound it at 0.135 %).

    Raises
    ------
    ValueError
        On construction, if ``episodes`` or ``seed`` is out of range, or a fault or
        uncertainty track has fewer than :data:`CERTIFICATION_EPISODES` episodes.
    """

    scenario: str
    references: tuple[str, ...]
    episodes: int = TRACK_EPISODES
    seed: int = 0
    #: The scenario whose shipped agents also fly this track: a fault track perturbs a nominal
    #: scenario, and how the agents trained there fare under the fault is what it measures.
    agents_of: str | None = None
    #: Policies left out of this track, each with the reason (a one-line refusal it raises).
    excluded: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        if isinstance(self.episodes, bool) or not isinstance(self.episodes, int):
            raise ValueError(f"Track.episodes must be an integer, got {self.episodes!r}")
        if self.episodes < 1 or self.seed < 0:
            raise ValueError(
                f"Track({self.scenario!r}): episodes = {self.episodes} must be >= 1 and "
                f"seed = {self.seed} >= 0"
            )
        if self.episodes < CERTIFICATION_EPISODES and needs_certification(self.scenario):
            raise ValueError(
                f"Track({self.scenario!r}) flies faults or navigation errors: it is a "
                f"certification track and needs episodes >= {CERTIFICATION_EPISODES}, got "
                f"{self.episodes}"
            )

    @property
    def reference(self) -> str:
        """The registered policy every row of this track is paired with."""
        return next((n for n in self.references if n in POLICIES), self.references[-1])

    @property
    def task(self) -> str:
        """The task the track is flown on (planar or 3-D)."""
        return scenario_task(self.scenario)

    def suite(self) -> Suite:
        """The suite the track's policies fly."""
        return Suite(self.scenario, self.episodes, self.seed)

    def fingerprint(self) -> str:
        """The track's fingerprint as this package resolves it now."""
        return fingerprint(suite_identity(self.suite())[0])


#: The README's tracks, in order: the planar default track, the 3-D track, then the fault and
#: uncertainty tracks at certification size. The nominal tracks pair with the mass-law
#: document's law (mass-law-yaw on the 3-D task: its pitch with a linear yaw program); the fault
#: tracks pair with UPFG, the strongest analytic law there, so that their paired column says
#: whether anything beats the best guidance under the fault. A track is one line here.
TRACKS = (
    Track(DEFAULT_SCENARIO, ("mass-law",)),
    Track(DEFAULT_SCENARIO_3D, ("mass-law-yaw", "upfg")),
    Track(
        "falcon9-leo200-thrust-loss", ("upfg",), CERTIFICATION_EPISODES, agents_of=DEFAULT_SCENARIO
    ),
    Track(
        "centaur-leo185-performance",
        ("upfg",),
        CERTIFICATION_EPISODES,
        excluded=(
            (
                "optimal-open-loop",
                "its indirect shooting does not converge from this heavier stage's ignition plan "
                "(the direct method finds an 888 s optimum; a known limitation of the shooting's "
                "starting guesses)",
            ),
        ),
    ),
    Track(
        "falcon9-leo200-navigation", ("upfg",), CERTIFICATION_EPISODES, agents_of=DEFAULT_SCENARIO
    ),
    Track("falcon9-leo200-actuator", ("upfg",), CERTIFICATION_EPISODES, agents_of=DEFAULT_SCENARIO),
    Track(
        "falcon9-iss-thrust-loss", ("upfg",), CERTIFICATION_EPISODES, agents_of=DEFAULT_SCENARIO_3D
    ),
)
#: The nominal tracks (the README's tables) and the fault and uncertainty tracks (their own
#: page, docs/fault_tracks.md: seven tables would make the README a results log).
NOMINAL_TRACKS = tuple(t for t in TRACKS if not needs_certification(t.scenario))
FAULT_TRACKS = tuple(t for t in TRACKS if needs_certification(t.scenario))
#: The planar track's reference (every planar row is compared with it on identical episodes).
PAIRED_REFERENCE = TRACKS[0].reference


def reference_for(task: str, track: Track | None = None) -> str:
    """The paired reference of a table of ``task``: ``track``'s, if the table is a track's.

    A table that is no track's (another scenario or size) pairs with the first track of its
    task.
    """
    if track is not None:
        return track.reference
    return next(t.reference for t in TRACKS if t.task == task)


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
            cloning = record.get("behaviour_cloning")
            how = (
                "PPO"
                if cloning is None
                else f"PPO warm-started by behaviour cloning of {cloning['options']['expert']} "
                f"(DAgger, {cloning['options']['dagger_rounds']} rounds)"
            )
            lines.append(
                f"`{name}`: {how}, seeds {record['seeds']} x {record['timesteps_per_seed']:,} "
                f"decisions each, {record['wall_s_all_seeds'] / 60:.1f} min of training in all "
                f"({record['hardware_note']}); shipped: seed {record['selected_seed']} at "
                f"{record['selected_checkpoint_timesteps']:,} decisions, chosen on "
                f"{record['selection']['suite']['episodes']} selection episodes (suite seed "
                f"{record['selection']['suite']['seed']}, not the leaderboard's)."
            )
        except (ValueError, KeyError, OSError):
            lines.append(f"`{name}`: no training record in its metadata.")
    return ["Training budget: " + " ".join(lines)] if lines else []


def shipped_policies(scenario: str, agents_of: str | None = None) -> list[str]:
    """The baselines that fly ``scenario``'s task, and the shipped agents trained on it.

    A baseline is flown where its registry entry says it flies (planar, 3-D or both); an
    agent only on the scenario it was trained on, or on ``agents_of``'s (a fault track's
    nominal scenario, :attr:`Track.agents_of`).
    """
    import json

    from ascent_gym.agents.registry import SHIPPED_AGENTS, shipped_agent
    from ascent_gym.experiments.evaluation.flights import suite_task

    task = suite_task(Suite(scenario, episodes=1))
    policies = [name for name in BASELINES if POLICIES[name].flies(task)]
    for name in SHIPPED_AGENTS:
        try:
            folder = shipped_agent(name)
        except ValueError:
            continue
        meta = json.loads((folder / "metadata.json").read_text(encoding="utf-8"))
        trained_on = meta.get("record", {}).get("config", {}).get("scenario")
        if trained_on in (scenario, agents_of) and POLICIES[name].flies(task):
            policies.append(name)
    return policies


def track_suites(
    scenarios: Iterable[str] | None = None,
    episodes: int | None = None,
    seed: int | None = None,
) -> list[Suite]:
    """The suites ``ascent leaderboard --run`` flies: each track (or scenario named) at its size.

    ``scenarios`` defaults to every track's; a scenario that is a track's flies that track's
    episodes and seed, another from suite seed 0, :data:`CERTIFICATION_EPISODES` episodes if
    it is a fault or uncertainty scenario and :data:`TRACK_EPISODES` if not. ``episodes`` and
    ``seed``, where given, override them for every suite (a quick look, not the tracks).
    """
    names = [t.scenario for t in TRACKS] if scenarios is None else list(scenarios)
    suites = []
    for name in names:
        track = next((t for t in TRACKS if t.scenario == name), None)
        if track is None:
            size = CERTIFICATION_EPISODES if needs_certification(name) else TRACK_EPISODES
            track = Track(name, ("mass-law",), size)
        suites.append(
            Suite(
                name,
                track.episodes if episodes is None else episodes,
                track.seed if seed is None else seed,
            )
        )
    return suites


def run(suites: Iterable[Suite], results: str | Path, **executor_options: Any) -> list[Path]:
    """Evaluate every shipped policy on each suite (:func:`track_suites`); the files written.

    ``executor_options`` (``executor``, ``address``, ``workers``) go to the protocol's
    :func:`~ascent_gym.experiments.evaluation.protocol.evaluate`.
    """
    from ascent_gym.experiments.evaluation.protocol import evaluate
    from ascent_gym.experiments.evaluation.results_files import results_path, write_results

    paths = []
    for suite in suites:
        track = next((t for t in TRACKS if t.scenario == suite.scenario), None)
        agents_of = None if track is None else track.agents_of
        excluded = {} if track is None else dict(track.excluded)
        for spec in shipped_policies(suite.scenario, agents_of):
            if spec in excluded:
                print(f"{spec} is left out of the {suite.scenario} track: {excluded[spec]}")
                continue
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


def _planar_row(d: dict[str, Any]) -> list[Any]:
    ins = d["summary"]["insertion_error_km"]
    lo, hi = ins["ci95"]
    return [
        d["policy"],
        _kind(d["policy"]),
        f"{ins['median']:.3f} [{lo:.3f}, {hi:.3f}]",
        f"{ins['iqm']:.3f}",
        f"{ins['p95']:.3f}",
    ]


def _plane_cells(d: dict[str, Any]) -> list[str]:
    """Wedge median and p95 (deg) and plane-error median (km) of a 3-D document."""
    wedge, plane = d["summary"]["wedge_rad"], d["summary"]["plane_error_km"]
    return [
        f"{math.degrees(wedge['median']):.2e}",
        f"{math.degrees(wedge['p95']):.2e}",
        f"{plane['median']:.3f}",
    ]


_PLANE_HEADERS = ["wedge median (deg)", "wedge p95 (deg)", "plane error median (km)"]


def _percent(rate: float) -> str:
    """A rate in percent to three significant figures (0.135 %, 1.14 %, 87.5 %)."""
    return f"{100 * rate:.3g} %"


def certification_of(d: dict[str, Any]) -> dict[str, Any]:
    """The certification figures of a results document, computed from its episodes.

    The episodes are validated on read, so a file written before the summary held a
    ``certification`` block gives the same numbers as one written after; one path serves both.
    """
    episodes = d["episodes"]
    return certification(
        [float(e["insertion_error_km"]) for e in episodes], [bool(e["success"]) for e in episodes]
    )


def _tail_cell(cert: dict[str, Any]) -> str:
    """The p99.73 (km), marked with :data:`TAIL_MARK` when too few episodes estimate it."""
    tail = f"{cert['insertion_error_p99_73_km']:.3f}"
    return tail if cert["tail_is_estimate"] else tail + TAIL_MARK


def _failure_cells(cert: dict[str, Any]) -> list[str]:
    """Failures ``k / n`` and the failure rate with its 90 % upper bound."""
    return [
        f"{cert['failures']} / {cert['episodes']}",
        f"{_percent(cert['failure_rate'])} ({_percent(cert['failure_rate_upper90'])})",
    ]


_FAILURE_HEADERS = ["failures", f"failure rate ({100 * CONFIDENCE:g}% upper bound)"]


def _table(fp: str, docs: list[dict[str, Any]], track: Track | None = None) -> str:
    """One table's heading and ranked rows; a 3-D table adds the plane columns.

    ``track`` is the track whose fingerprint ``fp`` is, if any (it names the reference).
    """
    s = docs[0]["suite"]
    scenario, episodes, seed = s["scenario"], s["episodes"], s["seed"]
    interval = s.get("control_interval_s")
    plane = identity_task(docs[0]["identity"]) == TASK_3D
    reference_name = reference_for(TASK_3D if plane else PLANAR_TASK, track)
    docs = sorted(docs, key=lambda d: float(d["summary"]["insertion_error_km"]["median"]))
    reference = next((d for d in docs if d["policy"] == reference_name), None)
    rows = []
    for rank, d in enumerate(docs, 1):
        cert = certification_of(d)
        rows.append(
            [
                rank,
                *_planar_row(d),
                _tail_cell(cert),
                *(_plane_cells(d) if plane else ()),
                f"{100 * d['summary']['success_rate']:.1f} %",
                *_failure_cells(cert),
                f"{d['summary']['propellant_used_kg']['median']:.0f}",
                f"{d['timing']['decision_time_us_median']:.1f}",
                _paired_cell(d, reference),
                len(d["episodes"]),
            ]
        )
    headers = [
        "rank",
        "policy",
        "kind",
        "insertion error median [95% CI] (km)",
        "IQM (km)",
        "p95 (km)",
        "p99.73 (km)",
        *(_PLANE_HEADERS if plane else ()),
        "success",
        *_FAILURE_HEADERS,
        "propellant (kg)",
        "decision (us/step)",
        f"vs {reference_name}: median diff [95% CI] (km), wins/losses",
        "episodes",
    ]
    kind = "dispersed" if s["dispersions"] else "nominal"
    heading = (
        f"**{scenario}**"
        + (" (3-D)" if plane else "")
        + f", {episodes} {kind} episodes"
        + ("" if interval is None else f", {interval:g} s control interval")
        + f", suite seed {seed}, protocol v{PROTOCOL_VERSION}, fingerprint {short(fp)}"
        + ("" if s["ignition_plan"] == "converged" else ", no open-loop plan")
    )
    return "\n".join([heading, "", format_table(headers, rows)])


def render(
    documents: list[dict[str, Any]],
    *,
    only_default_track: bool = False,
    only_tracks: bool = False,
    track_set: tuple[Track, ...] | None = None,
) -> str:
    """One ranked table per fingerprint (the tracks first, in order), with the method stated.

    With ``only_default_track``, only the default track's table; with ``only_tracks``, the
    tables of every track of ``track_set`` (default :data:`TRACKS`: the README takes
    :data:`NOMINAL_TRACKS`, docs/fault_tracks.md :data:`FAULT_TRACKS`), in order.

    Raises
    ------
    ResultsMismatchError
        Two files of one policy on one suite; with ``only_default_track`` or
        ``only_tracks``, no file of a track asked for.
    """
    groups = tracks(documents)
    default = default_track_fingerprint()
    track_prints = [default, *(t.fingerprint() for t in TRACKS[1:])]
    if only_default_track or only_tracks:
        chosen = TRACKS if track_set is None else track_set
        wanted = (
            [default]
            if only_default_track
            else [fp for t, fp in zip(TRACKS, track_prints, strict=True) if t in chosen]
        )
        for track, fp in zip(TRACKS, track_prints, strict=True):
            if fp in wanted and fp not in groups:
                name = "default" if fp == default else track.scenario
                raise ResultsMismatchError(
                    f"no results of the {name} track (fingerprint {short(fp)}: "
                    f"{track.scenario}, {track.episodes} dispersed episodes, suite seed "
                    f"{track.seed}) among {len(documents)} file(s); run 'ascent leaderboard "
                    "--run' first"
                )
        groups = {fp: groups[fp] for fp in wanted}
    documents = [d for docs in groups.values() for d in docs]

    def order(item: tuple[str, list[dict[str, Any]]]) -> tuple[int, bool, str]:
        s = item[1][0]["suite"]
        rank = track_prints.index(item[0]) if item[0] in track_prints else len(track_prints)
        return (
            rank,
            identity_task(item[1][0]["identity"]) == TASK_3D,
            str(
                (
                    s["scenario"],
                    not s["dispersions"],
                    s["episodes"],
                    s["seed"],
                    s.get("control_interval_s"),
                )
            )
            + item[0],
        )

    track_of = dict(zip(track_prints, TRACKS, strict=True))
    blocks = [_table(fp, docs, track_of.get(fp)) for fp, docs in sorted(groups.items(), key=order)]
    method = (
        "Method: every policy flies the same seeded episodes (episode i reset with "
        "SeedSequence(seed, spawn_key=(i,))). Insertion error = RMS of the periapsis and "
        "apoapsis height errors; success = cutoff with both within "
        f"{SUCCESS_TOLERANCE_KM:g} km; CIs are percentile bootstraps over episodes "
        f"({BOOTSTRAP_RESAMPLES} resamples); IQM = mean of the middle 50 %. Ranked by median. "
        "The paired column is the median over episodes of (error - the reference's error "
        "on the same episode), with its bootstrap CI (negative: better), and the episodes "
        f"each side wins; the reference is named in its header: {PAIRED_REFERENCE} on the "
        f"planar track, {reference_for(TASK_3D)} on the 3-D track, "
        f"{' or '.join(sorted({t.reference for t in FAULT_TRACKS}))} on the fault tracks. "
        f"p99.73 = the {TAIL_PERCENTILE:g} % quantile of the insertion error (linear "
        f"interpolation, as numpy's default); marked {TAIL_MARK} below "
        f"{TAIL_QUANTILE_MIN_EPISODES} episodes, where fewer than one episode is expected "
        "beyond it: it is then set by the two largest errors, a figure of the worst episodes "
        "rather than an estimate of the tail. Failures = "
        "episodes that did not succeed (no cutoff counts as a failure); the bound is the "
        f"one-sided {100 * CONFIDENCE:g} % Clopper-Pearson upper bound of the failure rate. "
        f"Fault tracks fly {CERTIFICATION_EPISODES} episodes or more: zero failures in "
        f"{CERTIFICATION_EPISODES} bound the failure rate at "
        f"{100 * (1 - CERTIFICATION_RELIABILITY):.3f} %, i.e. "
        f"{100 * CERTIFICATION_RELIABILITY:g} % success at {100 * CONFIDENCE:g} % confidence "
        "(the order-statistics sizing of NASA/TP-2010-216447)."
    )
    method += (
        " Tables are per fingerprint (the SHA-256 of the resolved scenario, env options and "
        "protocol settings): files with different fingerprints are never ranked or paired "
        "together."
    )
    notes = [method]
    if any(identity_task(d["identity"]) == TASK_3D for d in documents):
        notes.append(
            "3-D tables (Ascent3DEnv-v0): the insertion error is the root sum square of the "
            "height RMS and the plane error, the wedge angle between the achieved and the "
            "target orbit plane as a length at the target's periapsis radius; success also "
            f"needs the wedge within {math.degrees(SUCCESS_WEDGE_RAD):g} deg."
        )
    return "\n\n".join([*blocks, *_training_notes(documents), *notes])


def update_readme(readme: str | Path, table: str) -> None:
    """Replace the text between the leaderboard markers of ``readme`` (atomic write).

    Raises
    ------
    ValueError
        If the markers are missing or out of order.
    """
    replace_section(readme, BEGIN, END, table)
