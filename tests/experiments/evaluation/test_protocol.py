import json
import math
import os

import numpy as np
import pytest

from ascent_gym.agents.registry import build_policy
from ascent_gym.experiments.evaluation.metrics import (
    interquartile_mean,
    paired_comparison,
    success,
    summarize,
)
from ascent_gym.experiments.evaluation.protocol import evaluate
from ascent_gym.experiments.evaluation.results_files import read_results, write_results
from ascent_gym.experiments.evaluation.suite import PROTOCOL_VERSION, Suite
from ascent_gym.experiments.reports import leaderboard

SMALL = Suite(episodes=12, seed=7)


@pytest.fixture(scope="module")
def mass_law():
    return evaluate("mass-law", SMALL)


def test_same_suite_twice_gives_identical_results(mass_law):
    again = evaluate("mass-law", SMALL)
    assert again.episodes == mass_law.episodes
    # records hold only what the episode determines: no timings (those are in ``timing``)
    assert not any("time_us" in key for key in mass_law.episodes[0])
    assert mass_law.timing


def test_single_and_vector_env_fly_the_same_episodes(mass_law):
    single = evaluate("mass-law", SMALL, batched=False)
    assert single.episodes == mass_law.episodes  # every field, bit for bit


def test_two_policies_see_identical_initial_states(mass_law):
    other = evaluate("open-loop", SMALL)
    assert [r["seed"] for r in other.episodes] == [r["seed"] for r in mass_law.episodes]
    # episode seeds depend on (suite seed, index) only: a longer suite keeps its first episodes
    longer = Suite(episodes=20, seed=7)
    assert [longer.episode_seed(i) for i in range(12)] == [r["seed"] for r in mass_law.episodes]
    assert Suite(seed=8).episode_seed(0) != SMALL.episode_seed(0)


def test_closed_loop_guidance_beats_open_loop_under_dispersions(mass_law):
    open_loop = evaluate("open-loop", SMALL)
    assert mass_law.summary["insertion_error_km"]["median"] < 1.0
    assert open_loop.summary["insertion_error_km"]["median"] > 5.0
    assert mass_law.summary["success_rate"] > open_loop.summary["success_rate"]


def test_bootstrap_ci_brackets_the_median_and_statistics_are_right():
    rng = np.random.default_rng(0)
    x = rng.lognormal(size=301)
    s = summarize(x)
    assert s["median"] == pytest.approx(np.median(x))
    lo, hi = s["ci95"]
    assert lo <= s["median"] <= hi and hi - lo < 0.5
    assert s["p95"] == pytest.approx(np.percentile(x, 95))
    assert s["max"] == x.max()
    assert interquartile_mean(np.arange(8.0)) == pytest.approx(np.mean([2, 3, 4, 5]))
    assert success("cutoff", 0.5, -0.9) and not success("cutoff", 1.1, 0.0)
    assert not success("reentry", 0.0, 0.0)
    with pytest.raises(ValueError):
        summarize([])


def test_results_file_round_trip_and_rejections(mass_law, tmp_path):
    path = write_results(mass_law, tmp_path / "r.json")
    doc = read_results(path)
    assert doc["suite"]["protocol_version"] == PROTOCOL_VERSION
    assert doc["policy"] == "mass-law" and len(doc["episodes"]) == 12
    assert {"package_version", "git_commit", "date", "hardware"} <= set(doc["provenance"])
    foreign = dict(doc, suite={**doc["suite"], "protocol_version": "0"})
    (tmp_path / "old.json").write_text(json.dumps(foreign))
    with pytest.raises(ValueError, match="protocol version"):
        read_results(tmp_path / "old.json")
    (tmp_path / "bad.json").write_text('{"policy": "x", "suite"')
    with pytest.raises(ValueError, match="not valid JSON"):
        read_results(tmp_path / "bad.json")
    (tmp_path / "partial.json").write_text(json.dumps({"policy": "x"}))
    with pytest.raises(ValueError, match="lacks the field"):
        read_results(tmp_path / "partial.json")


def test_interrupted_write_leaves_the_previous_file_intact(mass_law, tmp_path, monkeypatch):
    path = write_results(mass_law, tmp_path / "r.json")
    before = path.read_bytes()

    def crash(*_a, **_k):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(KeyboardInterrupt):
        write_results(evaluate("open-loop", SMALL), path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]  # no temp file left behind


def test_leaderboard_ranks_and_updates_readme(mass_law, tmp_path):
    docs = [
        read_results(write_results(mass_law, tmp_path / "a.json")),
        read_results(write_results(evaluate("open-loop", SMALL), tmp_path / "b.json")),
    ]
    table = leaderboard.render(docs)
    assert table.index("mass-law") < table.index("open-loop")
    # the paired column: open-loop against the mass-law on the same 12 episodes
    ol, ml = (np.array([e["insertion_error_km"] for e in d["episodes"]]) for d in docs[::-1])
    row = next(line for line in table.splitlines() if "| open-loop |" in line)
    assert f"{np.median(ol - ml):+.3f} [" in row and f"{int(np.sum(ol < ml))}/" in row
    assert "12 dispersed episodes" in table and "Method:" in table
    readme = tmp_path / "README.md"
    readme.write_text(f"head\n{leaderboard.BEGIN}\nold\n{leaderboard.END}\ntail\n")
    leaderboard.update_readme(readme, table)
    text = readme.read_text()
    assert "old" not in text and text.startswith("head\n") and text.endswith("tail\n")
    readme.write_text("no markers")
    with pytest.raises(ValueError, match="markers"):
        leaderboard.update_readme(readme, table)


def test_unresolvable_policy_spec_is_named():
    with pytest.raises(ValueError, match="'nope'"):
        build_policy("nope", None, False)
    with pytest.raises(ValueError, match="python:no_such_module:x"):
        build_policy("python:no_such_module:x", None, False)


def test_cli_evaluate_and_leaderboard(tmp_path, capsys):
    from ascent_gym.experiments.cli import main

    out = tmp_path / "res"
    assert main(["evaluate", "mass-law", "--episodes", "5", "--results", str(out)]) == 0
    assert (
        main(
            [
                "evaluate",
                "optimal-open-loop",
                "--episodes",
                "5",
                "--nominal",
                "--json",
                str(out / "opt.json"),
            ]
        )
        == 0
    )
    assert main(["leaderboard", "--results", str(out)]) == 0
    text = capsys.readouterr().out
    assert "5 dispersed episodes" in text and "5 nominal episodes" in text
    assert main(["evaluate", "nope", "--episodes", "2"]) == 1
    assert main(["leaderboard", "--results", str(tmp_path / "empty")]) == 1


@pytest.mark.slow
def test_progress_and_plots(tmp_path):
    from ascent_gym.experiments.reports.plot_results import median_index, write_plots

    seen = []
    res = evaluate(
        "mass-law",
        Suite(episodes=5, seed=1),
        batched=False,
        progress=lambda d, t: seen.append((d, t)),
    )
    assert seen == [(k, 5) for k in range(1, 6)]
    doc = res.to_json()
    errors = sorted(e["insertion_error_km"] for e in doc["episodes"])
    idx = median_index(doc)
    assert doc["episodes"][idx]["insertion_error_km"] == errors[2]
    paths = write_plots([doc], tmp_path)
    assert [p.read_bytes()[:4] for p in paths] == [b"\x89PNG"] * 3


@pytest.mark.slow
def test_worker_processes_give_the_same_records():
    suite = Suite(episodes=6, seed=2)
    spec = "python:ascent_gym.baselines.mass_law:MassLawGuidance"
    serial = evaluate(spec, suite)
    pooled = evaluate(spec, suite, workers=2)
    assert pooled.episodes == serial.episodes
    assert [r["index"] for r in pooled.episodes] == list(range(6))
    with pytest.raises(ValueError, match="workers"):
        evaluate("mass-law", suite, workers=0)


def test_paired_comparison_of_two_policies_on_the_same_episodes():
    rng = np.random.default_rng(0)
    reference = rng.lognormal(-2.0, 0.5, 400)
    better = reference * 0.5  # halves every error
    cmp = paired_comparison(better, reference)
    assert cmp["median_difference_km"] == pytest.approx(np.median(better - reference))
    lo, hi = cmp["ci95"]
    assert lo <= cmp["median_difference_km"] <= hi < 0.0  # clearly better: CI excludes 0
    assert (cmp["wins"], cmp["losses"], cmp["ties"], cmp["episodes"]) == (400, 0, 0, 400)
    noisy = reference + rng.normal(0.0, 0.01, 400)  # no real difference
    lo, hi = paired_comparison(noisy, reference)["ci95"]
    assert lo < 0.0 < hi
    same = paired_comparison(reference, reference)
    assert same["median_difference_km"] == 0.0 and same["ties"] == 400
    both_escape = paired_comparison([math.inf, 1.0], [math.inf, 2.0])
    assert both_escape["ties"] == 1 and both_escape["wins"] == 1
    with pytest.raises(ValueError, match="equal"):
        paired_comparison([1.0], [1.0, 2.0])
