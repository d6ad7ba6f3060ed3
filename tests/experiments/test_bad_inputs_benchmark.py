"""The bad-input catalogue: its judge tells handled from unhandled, and the fast classes pass."""

import json
import subprocess
import sys
import time

import pytest

from ascent_gym.experiments.benchmarks import bad_inputs as bi


def _raw_json(_):
    return json.loads("{")  # a raw JSONDecodeError (a ValueError) from inside json


def _own(_):
    from ascent_gym.envs.physics.validation import require_finite

    return require_finite("Owner", "field", "x")  # one line, raised in the project's code


def _test_code(_):
    raise ValueError("raised outside the project")


def _two_lines(_):
    raise ValueError("first\nsecond")


def _key(_):
    return {}["x"]


@pytest.mark.parametrize(
    "run,accept,handled",
    [
        (_raw_json, False, False),
        (_own, False, True),
        (_two_lines, False, False),
        (_test_code, False, False),
        (_key, False, False),
        (lambda _: None, False, False),  # no error where one was due
        (lambda _: True, True, True),
        (_own, True, False),  # a documented input refused
    ],
)
def test_the_judge_counts_only_clear_errors_and_documented_behaviour(
    tmp_path, run, accept, handled
):
    assert bi.judge(bi.Case("x", "y", run, accept), tmp_path).handled is handled


@pytest.mark.slow
def test_the_judge_calls_a_hang_unhandled(tmp_path, monkeypatch):
    monkeypatch.setattr(bi, "CASE_TIMEOUT_S", 1)
    started = time.perf_counter()
    outcome = bi.judge(bi.Case("x", "sleeps", lambda _: time.sleep(10)), tmp_path)
    assert not outcome.handled and "no answer" in outcome.detail
    assert time.perf_counter() - started < 5


def _catalogue_is_handled(classes):
    # In a child: the catalogue caps its own address space there, so a regression that reads
    # /dev/zero ends in MemoryError in the child, not in this machine's memory.
    argv = [sys.executable, "-m", "ascent_gym.experiments.benchmarks.bad_inputs"]
    for klass in classes:
        argv += ["--class", klass]
    out = subprocess.run(argv, capture_output=True, text=True, timeout=300, check=True).stdout
    if len(classes) == len(bi.CLASSES):  # the whole catalogue: the docs page shows this table
        section = bi.DOCS_PAGE.read_text().split(bi.BEGIN)[1].split(bi.END)[0]
        assert out.split("\n\n")[0].strip() in section, "regenerate: bad_inputs --docs"
    assert [line for line in out.splitlines() if line.startswith("BAD")] == []
    counts = {}
    for line in out.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 3 and cells[1].isdigit():
            counts[cells[0]] = (int(cells[1]), int(cells[2]))
    assert set(counts) == {*classes, "all"}
    assert all(tried == handled and tried >= 20 for tried, handled in counts.values())
    return counts["all"][0]


@pytest.mark.slow
def test_every_case_of_the_fast_classes_is_handled():
    _catalogue_is_handled(["scenario-file", "vector-env", "scenario"])


@pytest.mark.slow
def test_every_case_of_the_whole_catalogue_is_handled():
    tried = _catalogue_is_handled(
        ["env", "vector-env", "scenario", "scenario-file", "agent", "targeter", "results", "cli"]
    )
    assert tried >= 256


def _outcome(klass, name, handled, detail="ValueError: x"):
    return bi.Outcome(bi.Case(klass, name, lambda _: None), handled, detail)


def test_the_docs_section_lists_what_is_still_unhandled(tmp_path):
    outcomes = [_outcome("env", "a", True), _outcome("cli", "b", False, "exit 0, no error")]
    text = bi.docs_text(outcomes)
    assert text.startswith("2 cases tried, 1 handled")
    assert bi.table(outcomes) in text
    assert "- cli `b`: exit 0, no error" in text and "env `a`" not in text
    assert "No case is unhandled." in bi.docs_text(outcomes[:1])
    page = tmp_path / "page.md"
    page.write_text(f"prose\n{bi.BEGIN}\nold\n{bi.END}\nmore prose\n")
    bi.write_docs(text, page)
    assert page.read_text() == f"prose\n{bi.BEGIN}\n{text}\n{bi.END}\nmore prose\n"


def test_the_docs_page_has_the_markers_and_docs_needs_the_whole_catalogue(capsys):
    content = bi.DOCS_PAGE.read_text()
    assert content.index(bi.BEGIN) < content.index(bi.END)
    with pytest.raises(SystemExit) as exit_:
        bi.main(["--docs", "--class", "env"])
    assert exit_.value.code == 2
    assert "leave out --class" in capsys.readouterr().err
