"""The bad-input catalogue: its judge tells handled from unhandled, and the fast classes pass."""

import json
import time

import pytest

from ascent_gym.experiments.benchmarks import bad_inputs as bi


def _raw_json(_):
    return json.loads("{")  # a raw JSONDecodeError (a ValueError) from inside json


def _own(_):
    from ascent_gym.envs.validation import require_finite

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


def test_the_judge_calls_a_hang_unhandled(tmp_path, monkeypatch):
    monkeypatch.setattr(bi, "CASE_TIMEOUT_S", 1)
    started = time.perf_counter()
    outcome = bi.judge(bi.Case("x", "sleeps", lambda _: time.sleep(10)), tmp_path)
    assert not outcome.handled and "no answer" in outcome.detail
    assert time.perf_counter() - started < 5


@pytest.mark.parametrize("klass", ["scenario-file", "vector-env", "scenario"])
def test_every_case_of_the_fast_classes_is_handled(klass):
    outcomes = bi.run((klass,))
    assert len(outcomes) >= 25
    assert [o.case.name + ": " + o.detail for o in outcomes if not o.handled] == []
    assert f"| {klass} |" in " ".join(bi.table(outcomes).split()).replace("  ", " ")
