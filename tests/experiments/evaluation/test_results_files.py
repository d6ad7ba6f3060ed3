"""Results files that cannot be mixed or forged: fingerprints, validation, safe names."""

import copy
import json
from dataclasses import fields

import pytest

from ascent_gym.envs.task.config import AscentConfig
from ascent_gym.envs.task.scenario_files import dumps_scenario
from ascent_gym.envs.task.scenarios import DEFAULT_SCENARIO, scenario_from_name
from ascent_gym.experiments.cli import main
from ascent_gym.experiments.evaluation.identity import canonical_json, fingerprint, short
from ascent_gym.experiments.evaluation.protocol import evaluate, summarize_records
from ascent_gym.experiments.evaluation.results_files import (
    PartialResultsError,
    ResultsFileError,
    find_results,
    read_results,
    results_path,
    scenario_label,
    write_results,
)
from ascent_gym.experiments.evaluation.suite import Suite, suite_identity
from ascent_gym.experiments.reports import leaderboard

SMALL = Suite(episodes=8, seed=3)


@pytest.fixture(scope="module")
def runs():
    return {spec: evaluate(spec, SMALL, executor="serial") for spec in ("mass-law", "open-loop")}


@pytest.fixture
def files(runs, tmp_path):
    return {spec: write_results(r, results_path(tmp_path, spec, SMALL)) for spec, r in runs.items()}


def _doc(path):
    return json.loads(path.read_text())


def _one_line_refusal(path, capsys, fragment):
    """``read_results`` and ``ascent leaderboard`` both refuse ``path`` in one line."""
    with pytest.raises(ResultsFileError) as err:
        read_results(path)
    message = str(err.value)
    assert message.startswith(str(path)) and "\n" not in message
    assert fragment in message, message
    assert main(["leaderboard", "--results", str(path.parent)]) == 1
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert lines == [f"ascent: error: {message}"], captured.err
    assert "Traceback" not in captured.err and "| rank |" not in captured.out


def test_a_forged_median_is_refused_rather_than_ranked_first(files, capsys):
    path = files["open-loop"]
    doc = _doc(path)
    doc["summary"]["insertion_error_km"]["median"] = 1e-4
    doc["summary"]["insertion_error_km"]["ci95"] = [0.0, 1e-3]
    doc["summary"]["insertion_error_km"]["median_ci95"] = [0.0, 1e-3]
    path.write_text(json.dumps(doc))
    _one_line_refusal(path, capsys, "summary.insertion_error_km.median = 0.0001 does not follow")


def _set(keys, value):
    def edit(doc):
        target = doc
        for k in keys[:-1]:
            target = target[k]
        target[keys[-1]] = value

    return edit


def _delete(keys):
    def edit(doc):
        target = doc
        for k in keys[:-1]:
            target = target[k]
        del target[keys[-1]]

    return edit


def _duplicate_index(doc):
    doc["episodes"][1]["index"] = 0
    doc["episodes"][1]["seed"] = doc["episodes"][0]["seed"]


def _edit_identity(doc):
    doc["identity"]["scenario"]["vehicle"]["engine"]["thrust_n"] *= 1.01


def _wrong_seed(doc):
    doc["episodes"][2]["seed"] += 1


def _not_rms(doc):
    doc["episodes"][3]["insertion_error_km"] *= 0.5


def _success_flag(doc):
    doc["episodes"][0]["success"] = not doc["episodes"][0]["success"]


MALFORMED = {
    "wrong type (episodes)": (_set(["episodes"], "many"), "episodes must be a list"),
    "wrong type (suite.episodes)": (_set(["suite", "episodes"], "8"), "suite.episodes must be an"),
    "wrong type (a number as text)": (
        _set(["episodes", 0, "burn_time_s"], "353.0"),
        "episode 0.burn_time_s must be a number",
    ),
    "missing key (summary)": (_delete(["summary"]), "lacks the field(s) ['summary']"),
    "missing key (identity)": (_delete(["identity"]), "lacks the field(s) ['identity']"),
    "missing key (episode)": (
        _delete(["episodes", 4, "termination"]),
        "episodes[4] lacks the field(s) ['termination']",
    ),
    "NaN where not allowed": (
        _set(["summary", "success_rate"], "nan"),
        "summary.success_rate = 'nan'",
    ),
    "summary inconsistent": (
        _set(["summary", "apoapsis_error_km", "iqm"], 0.001),
        "summary.apoapsis_error_km.iqm = 0.001 does not follow from the episodes",
    ),
    "CI not bracketing": (
        _set(["summary", "insertion_error_km", "ci95"], [50.0, 60.0]),
        "does not bracket the median",
    ),
    "rate out of range": (_set(["summary", "success_rate"], 1.5), "is outside [0, 1]"),
    "fingerprint mismatch": (_edit_identity, "fingerprint mismatch"),
    "duplicate episode indices": (_duplicate_index, "duplicate episode index 0"),
    "episode seed not the suite's": (_wrong_seed, "is not the suite's seed for index 2"),
    "insertion error not the RMS": (_not_rms, "is not the RMS of its height errors"),
    "success flag inconsistent": (_success_flag, "does not follow from its errors"),
    "episodes missing": (
        lambda d: d["episodes"].pop(),
        "7 episodes, but the suite has 8",
    ),
    "suite and identity disagree": (
        _set(["suite", "seed"], 4),
        "identity.protocol.seed = 3 but the suite says 4",
    ),
    "another protocol version": (_set(["suite", "protocol_version"], "1"), "protocol version"),
    "a protocol 3 file": (
        _set(["suite", "protocol_version"], "3"),
        'version 4 names the suite\'s switch "dispersions", not "nominal"',
    ),
    "unknown ignition plan status": (
        _set(["suite", "ignition_plan"], "maybe"),
        "suite.ignition_plan must be one of",
    ),
}


@pytest.mark.parametrize("kind", list(MALFORMED))
def test_each_malformed_kind_is_refused_in_one_line(kind, files, capsys):
    path = files["mass-law"]
    edit, fragment = MALFORMED[kind]
    doc = _doc(path)
    edit(doc)
    path.write_text(json.dumps(doc))
    _one_line_refusal(path, capsys, fragment)


RAW = {
    "truncated JSON": (lambda text: text.encode()[: len(text) // 2], "not valid JSON"),
    "NaN literal": (
        lambda text: text.replace('"ignition_plan": "converged"', '"ignition_plan": NaN').encode(),
        "the literal NaN",
    ),
    "duplicate JSON keys": (
        lambda text: text.replace(
            '"policy": "mass-law"', '"policy": "x", "policy": "mass-law"'
        ).encode(),
        "duplicate key 'policy'",
    ),
    "byte-order mark": (lambda text: b"\xef\xbb\xbf" + text.encode(), "byte-order mark"),
    "invalid UTF-8": (lambda text: text.encode().replace(b"mass-law", b"mass-\xff"), "not UTF-8"),
    "not an object": (lambda text: b"[1, 2, 3]", "one JSON object"),
    "number too large for a float": (
        lambda text: text.replace('"burn_time_s": ', '"burn_time_s": 1e999, "x": ', 1).encode(),
        "the number 1e999 does not fit a float",
    ),
    "nesting too deep": (lambda text: b"[" * 100_000, "not valid JSON"),
    "empty file": (lambda text: b"", "not valid JSON"),
}


@pytest.mark.parametrize("kind", list(RAW))
def test_each_malformed_text_is_refused_in_one_line(kind, files, capsys):
    path = files["mass-law"]
    mangle, fragment = RAW[kind]
    path.write_bytes(mangle(path.read_text()))
    _one_line_refusal(path, capsys, fragment)


def test_a_folder_or_device_is_refused_before_reading(tmp_path):
    with pytest.raises(ResultsFileError, match="not a regular file"):
        read_results(tmp_path)
    with pytest.raises(ResultsFileError, match="not a regular file"):
        read_results("/dev/zero")


def test_every_bad_file_is_named_one_line_each(files, capsys):
    for path in files.values():
        path.write_text("{")
    assert main(["leaderboard", "--results", str(path.parent)]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == len(files) == 2
    for line, path in zip(sorted(lines), sorted(map(str, files.values())), strict=True):
        assert line.startswith(f"ascent: error: {path}: not valid JSON")


def test_an_escape_with_infinite_errors_is_a_valid_file(runs, tmp_path):
    doc = copy.deepcopy(runs["mass-law"].to_json())
    e = doc["episodes"][0]
    e.update(apoapsis_error_km=float("inf"), insertion_error_km=float("inf"), success=False)
    e.update(apoapsis_altitude_km=float("inf"), termination="exhausted")
    doc["summary"] = summarize_records(doc["episodes"])
    from ascent_gym.envs.task.files import encode_non_finite, write_json_atomic
    from ascent_gym.experiments.evaluation.results_files import provenance

    doc = encode_non_finite({**doc, "provenance": provenance()})
    path = write_json_atomic(tmp_path / "escape.json", doc)
    back = read_results(path)
    assert back["episodes"][0]["insertion_error_km"] == float("inf")
    assert back["summary"]["insertion_error_km"]["max"] == float("inf")
    assert "exhausted" in back["summary"]["terminations"]
    assert "| mass-law |" in leaderboard.render([back])


@pytest.mark.slow
def test_partial_files_are_skipped_alike_by_leaderboard_and_plot(files, tmp_path, capsys):
    partial = tmp_path / "x__falcon9-leo200.partial.json"
    doc = _doc(files["open-loop"])
    doc["errors"] = [{"index": 7, "seed": doc["episodes"][7]["seed"], "error": "boom"}]
    doc["episodes"].pop()
    doc["summary"] = summarize_records(doc["episodes"])
    partial.write_text(json.dumps(doc))
    assert find_results(tmp_path) == (sorted(files.values()), [partial])
    with pytest.raises(PartialResultsError, match="partial campaign"):
        read_results(partial)
    assert read_results(partial, allow_partial=True)["errors"][0]["index"] == 7
    note = f"ascent: note: skipped {partial} (a partial campaign, never ranked)"
    assert main(["leaderboard", "--results", str(tmp_path)]) == 0
    assert capsys.readouterr().err.strip() == note
    assert main(["plot", "--results", str(tmp_path), "--out", str(tmp_path / "fig")]) == 0
    assert capsys.readouterr().err.strip() == note
    assert len(list((tmp_path / "fig").glob("*.png"))) == 3
    # a partial campaign under a complete file's name is refused, not skipped
    renamed = tmp_path / "renamed.json"
    partial.rename(renamed)
    assert main(["leaderboard", "--results", str(tmp_path)]) == 1
    assert "partial campaign" in capsys.readouterr().err


def test_the_fingerprint_covers_every_env_option_and_the_resolved_scenario():
    identity, plan = suite_identity(SMALL)
    assert plan == "converged"
    option_fields = {f.name for f in fields(AscentConfig)} - {"scenario"}
    assert set(identity["environment"]) == option_fields
    scenario = scenario_from_name(DEFAULT_SCENARIO)
    assert identity["scenario"]["vehicle"]["engine"]["thrust_n"] == scenario.vehicle.engine.thrust_n
    assert identity["scenario"]["dispersions"]["state_covariance"][1][1] == 90000.0
    assert identity["protocol"]["episodes"] == 8 and identity["protocol"]["seed"] == 3
    # canonical: key order does not matter, content does
    shuffled = dict(reversed(list(identity.items())))
    assert canonical_json(shuffled) == canonical_json(identity)
    assert fingerprint(shuffled) == fingerprint(identity)
    variants = {
        fingerprint(suite_identity(s)[0])
        for s in (
            SMALL,
            Suite(episodes=9, seed=3),
            Suite(episodes=8, seed=4),
            Suite(episodes=8, seed=3, dispersions=False),
            Suite(episodes=8, seed=3, control_interval_s=0.5),
        )
    }
    assert len(variants) == 5


def test_control_interval_variants_get_different_names(tmp_path):
    a = results_path(tmp_path, "mass-law", SMALL)
    b = results_path(tmp_path, "mass-law", Suite(episodes=8, seed=3, control_interval_s=0.5))
    assert a != b and a.parent == b.parent == tmp_path
    assert a.name.startswith("mass-law__falcon9-leo200__dispersed8__seed3__")


def test_spec_and_scenario_parts_of_names_are_safe_and_distinct(tmp_path):
    assert scenario_label("sub/dir/my.toml") == "my"
    assert scenario_label("../../etc/x.json") == "x"
    assert "/" not in scenario_label("a b/c$d.toml") and scenario_label(".hidden.toml")[0] != "."
    a = results_path(tmp_path, "ppo:runs/a/b", SMALL).name
    b = results_path(tmp_path, "ppo:runs/a_b", SMALL).name
    assert a != b and "/" not in a and ":" not in a


def _scenario_file(path, thrust_factor=1.0):
    text = dumps_scenario(scenario_from_name(DEFAULT_SCENARIO), "toml")
    thrust = scenario_from_name(DEFAULT_SCENARIO).vehicle.engine.thrust_n
    assert f"thrust_n = {thrust!r}" in text
    path.write_text(
        text.replace(f"thrust_n = {thrust!r}", f"thrust_n = {thrust * thrust_factor!r}")
    )
    return path


def test_an_edited_scenario_file_is_never_ranked_or_paired_with_the_old(tmp_path, capsys):
    sub = tmp_path / "sub"
    sub.mkdir()
    scenario = _scenario_file(sub / "my.toml")
    out = tmp_path / "results"
    args = ["evaluate", "mass-law", "--scenario", str(scenario), "--episodes", "6"]
    args += ["--results", str(out), "--executor", "serial"]
    assert main(args) == 0
    _scenario_file(scenario, thrust_factor=1.02)  # same file name, more thrust
    assert main([*args[:1], "open-loop", *args[2:]]) == 0
    capsys.readouterr()
    written, _ = find_results(out)
    # nested scenario path: flat, safe names directly in the results folder
    assert len(written) == 2 and all(p.parent == out for p in written)
    assert all("__my__dispersed6__seed0__" in p.name for p in written)
    docs = leaderboard.load(written)
    fps = {d["suite"]["fingerprint"] for d in docs}
    assert len(fps) == 2  # the thrust edit changed the identity
    table = leaderboard.render(docs)
    assert table.count("| rank |") == 2  # two tables, never one
    for fp in fps:
        assert f"fingerprint {short(fp)}" in table
    with pytest.raises(leaderboard.ResultsMismatchError, match="different fingerprints") as err:
        leaderboard.paired(docs[0], docs[1])
    assert str(written[0]) in str(err.value) and str(written[1]) in str(err.value)
    assert main(["compare", str(written[0]), str(written[1])]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "cannot pair" in lines[0] and str(written[1]) in lines[0]
    # the leaderboard of the folder shows both tables
    assert main(["leaderboard", "--results", str(out)]) == 0
    assert capsys.readouterr().out.count("| rank |") == 2
    # the old file's scenario now resolves to another fingerprint: its median episodes
    # cannot be flown again for the plots
    old = next(d for d in docs if d["policy"] == "mass-law")
    assert main(["plot", "--results", str(out), "--out", str(tmp_path / "fig")]) == 1
    assert "now resolves to fingerprint" in capsys.readouterr().err
    assert old["suite"]["scenario"] == str(scenario)


def test_same_fingerprint_pairs_and_compare_prints_the_paired_result(files, capsys):
    docs = leaderboard.load([files["open-loop"], files["mass-law"]])
    cmp = leaderboard.paired(*docs)
    assert cmp["episodes"] == 8 and cmp["median_difference_km"] > 1.0
    assert main(["compare", str(files["open-loop"]), str(files["mass-law"])]) == 0
    assert "open-loop vs mass-law on 8 paired episodes" in capsys.readouterr().out


def test_two_files_of_one_policy_on_one_suite_are_refused(files, tmp_path):
    twin = tmp_path / "copy.json"
    twin.write_bytes(files["mass-law"].read_bytes())
    docs = leaderboard.load([files["mass-law"], twin])
    with pytest.raises(leaderboard.ResultsMismatchError, match="keep one"):
        leaderboard.render(docs)


def test_the_readme_gets_only_the_default_track(files, tmp_path):
    docs = leaderboard.load(list(files.values()))
    with pytest.raises(leaderboard.ResultsMismatchError, match="no results of the default track"):
        leaderboard.render(docs, only_default_track=True)
    default = leaderboard.default_track_fingerprint()
    assert default == fingerprint(suite_identity(Suite())[0])
    # a default-track document among others: the README block holds its table only
    fake = copy.deepcopy(docs[0])
    fake["suite"]["fingerprint"] = default
    block = leaderboard.render([*docs, fake], only_default_track=True)
    assert block.count("| rank |") == 1 and f"fingerprint {short(default)}" in block
    assert leaderboard.render([*docs, fake]).count("| rank |") == 2


def test_figure_titles_and_legends_use_names_people_read(runs):
    from ascent_gym.experiments.reports.plots import policy_label, suite_title

    title = suite_title(runs["mass-law"].to_json())
    assert DEFAULT_SCENARIO not in title and "__" not in title
    assert "Falcon-9-like second stage" in title and "200 x 200 km orbit" in title
    assert "8 dispersed episodes" in title
    assert policy_label("mass-law") == "mass-law"  # registered names are the leaderboard's
    assert policy_label("ppo:runs/x/best") == "PPO agent (runs/x/best)"
    assert policy_label("python:mypol:policy") == "policy (mypol)"


def test_a_fallback_ignition_plan_is_recorded_in_the_header_and_hashed(tmp_path):
    import warnings

    from ascent_gym.envs.task.scenario_files import dumps_scenario
    from ascent_gym.experiments.benchmarks.user_scenarios import user_scenarios

    kick = next(s for s in user_scenarios() if s.name == "kick-250x250")  # no plan exists
    scenario = tmp_path / "kick.toml"
    scenario.write_text(dumps_scenario(kick))
    suite = Suite(str(scenario), episodes=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        identity, status = suite_identity(suite)
        results = evaluate("mass-law", suite, executor="serial")
    assert status == identity["plan"]["status"] == "fallback"
    assert identity["plan"]["ignition_time_s"] == 0.0
    doc = results.to_json()
    assert doc["suite"]["ignition_plan"] == "fallback"
    path = write_results(results, tmp_path / "f.json")
    assert read_results(path)["suite"]["ignition_plan"] == "fallback"
    assert "no open-loop plan" in leaderboard.render([read_results(path)])
    # the header's status must be the hashed plan's: an edit of either is refused
    forged = _doc(path)
    forged["suite"]["ignition_plan"] = "converged"
    bad = tmp_path / "forged.json"
    bad.write_text(json.dumps(forged))
    with pytest.raises(ResultsFileError, match="ignition_plan"):
        read_results(bad)
    assert suite_identity(SMALL)[0]["plan"]["status"] == "converged"


def test_the_plan_is_part_of_the_fingerprint(monkeypatch):
    import dataclasses

    import ascent_gym.envs.task.ignition as ignition

    before = fingerprint(suite_identity(SMALL)[0])
    real = ignition.plan_ignition
    moved = lambda sc: dataclasses.replace(real(sc), ignition_time_s=real(sc).ignition_time_s + 1)  # noqa: E731
    monkeypatch.setattr(ignition, "plan_ignition", moved)
    assert fingerprint(suite_identity(SMALL)[0]) != before


def test_an_edit_of_the_scenario_file_during_the_run_is_refused(tmp_path, monkeypatch):
    import dataclasses

    from ascent_gym.envs.task.scenarios import SCENARIOS
    from ascent_gym.experiments.evaluation import protocol

    path = tmp_path / "f9.toml"
    sc = SCENARIOS["falcon9-leo200"]
    path.write_text(dumps_scenario(sc))
    suite = Suite(str(path), episodes=4)
    real = protocol.suite_identity

    def identity_then_edit(s):  # the file is edited right after the identity is fixed
        out = real(s)
        edited = dataclasses.replace(sc, description="edited: " + sc.description)
        path.write_text(dumps_scenario(edited))
        return out

    monkeypatch.setattr(protocol, "suite_identity", identity_then_edit)
    with pytest.raises(ValueError, match="changed while the suite was flown"):
        evaluate("mass-law", suite, executor="serial")


def test_vectorised_bootstrap_matches_the_row_by_row_definition():
    import numpy as np

    from ascent_gym.experiments.evaluation import metrics

    rng = np.random.default_rng(5)
    for n in (1, 2, 7, 40):
        x = rng.lognormal(size=n)
        idx = np.random.default_rng(metrics.BOOTSTRAP_SEED).integers(
            0, n, size=(metrics.BOOTSTRAP_RESAMPLES, n)
        )
        s = metrics.summarize(x)
        for name, stat in metrics._STATISTICS.items():
            boot = np.array([stat(row) for row in x[idx]])
            assert s[f"{name}_ci95"] == [np.percentile(boot, 2.5), np.percentile(boot, 97.5)]


def test_percentiles_with_an_escape_are_infinite_or_exact_never_nan():
    import numpy as np

    from ascent_gym.experiments.evaluation.metrics import percentile, summarize

    inf = float("inf")
    x = np.array([1.0, 2.0, 3.0, inf])
    assert percentile(x, 95) == inf  # between 3 and inf
    assert percentile(x, 100 * 2 / 3) == 3.0  # an exact rank: the value there
    assert percentile(x, 50) == 2.5
    s = summarize([0.1] * 18 + [inf, inf])
    assert s["p95"] == inf and s["max"] == inf and s["median"] == 0.1
    assert not any(np.isnan(v) for k, v in s.items() if not isinstance(v, list))
    assert not any(np.isnan(v).any() for v in s.values() if isinstance(v, list))


def test_the_nominal_episode_figure_is_written_from_the_protocols_flight(tmp_path):
    """make_figures' nominal episode: the open-loop plan's nominal insertion, and a PNG."""
    from ascent_gym.experiments.reports.make_figures import nominal_episode_figure

    path = tmp_path / "nominal.png"
    info = nominal_episode_figure(path)
    assert info["termination"] == "cutoff" and info["insertion_error_km"] < 0.1
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
