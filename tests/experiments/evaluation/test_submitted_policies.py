"""Submitted (``python:``) policies: imported as ``python -m`` would, batched on request."""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from ascent_gym.agents.registry import declares_batched, submitted_policy
from ascent_gym.experiments.evaluation.protocol import evaluate
from ascent_gym.experiments.evaluation.suite import Suite

SUITE = Suite(episodes=6, seed=11)

MODULE = textwrap.dedent(
    """
    from ascent_gym.baselines.mass_law import MassLawGuidance

    CALLS = []


    def one_at_a_time(task, batched=False):
        CALLS.append(("one_at_a_time", batched))
        return MassLawGuidance(task, batched=batched)


    def batched_factory(task, batched=True):
        CALLS.append(("batched_factory", batched))
        return MassLawGuidance(task, batched=batched)


    class BatchedClass(MassLawGuidance):
        batched = True

        def __init__(self, task, batched=False):
            CALLS.append(("BatchedClass", batched))
            super().__init__(task, batched=batched)
    """
)


@pytest.fixture
def here(tmp_path, monkeypatch):
    """A fresh folder holding ``usermod.py``, as the current directory (sys.path restored)."""
    (tmp_path / "usermod.py").write_text(MODULE)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    monkeypatch.delitem(sys.modules, "usermod", raising=False)
    return tmp_path


def _usermod():
    """``usermod`` as a ``python:`` spec imports it (from the current folder)."""
    submitted_policy("python:usermod:CALLS")
    return sys.modules["usermod"]


def test_a_module_in_the_current_folder_is_found(here):
    target = submitted_policy("python:usermod:one_at_a_time")
    assert target.__module__ == "usermod"
    assert Path(sys.modules["usermod"].__file__).parent == here
    assert sys.path[0] == str(here)


@pytest.mark.parametrize(
    "spec", ["python:usermod", "python::x", "python:usermod:", "python:usermod:nope"]
)
def test_malformed_or_missing_specs_are_named(here, spec):
    with pytest.raises(ValueError, match="cannot resolve policy spec"):
        submitted_policy(spec)


def test_how_a_policy_declares_itself_batched(here):
    usermod = _usermod()

    assert not declares_batched(usermod.one_at_a_time)
    assert declares_batched(usermod.batched_factory)
    assert declares_batched(usermod.BatchedClass)
    assert not declares_batched(usermod.MassLawGuidance)  # batched only as an instance option

    def flagged(env, batched):  # a function attribute says it too
        return None

    flagged.batched = True
    assert declares_batched(flagged)
    assert not declares_batched(object())


@pytest.mark.parametrize("name", ["batched_factory", "BatchedClass"])
def test_a_batched_submission_flies_in_the_vector_env_with_the_same_records(here, name):
    usermod = _usermod()

    spec = f"python:usermod:{name}"
    usermod.CALLS.clear()
    batched = evaluate(spec, SUITE, executor="serial")
    assert usermod.CALLS == [(name, True)]  # one vector-env policy for every episode
    usermod.CALLS.clear()
    single = evaluate(spec, SUITE, executor="serial", batched=False)
    assert set(usermod.CALLS) == {(name, False)}  # one policy per chunk of single episodes
    assert batched.episodes == single.episodes
    assert all(r["termination"] == "cutoff" for r in batched.episodes)


def test_an_undeclared_submission_still_flies_one_episode_at_a_time(here):
    usermod = _usermod()

    usermod.CALLS.clear()
    results = evaluate("python:usermod:one_at_a_time", SUITE, executor="serial")
    assert set(usermod.CALLS) == {("one_at_a_time", False)}
    reference = evaluate("mass-law", SUITE, executor="serial")
    assert results.episodes == reference.episodes


def test_a_callable_spec_that_declares_batched_flies_batched(here):
    usermod = _usermod()

    usermod.CALLS.clear()
    evaluate(usermod.batched_factory, Suite(episodes=2, seed=1))
    assert usermod.CALLS == [("batched_factory", True)]


@pytest.mark.slow  # a fresh interpreter and two workers: about 6 s
def test_the_console_script_imports_from_the_current_folder_in_local_workers(here):
    """What a user types: ``ascent evaluate python:usermod:...`` in the folder of usermod.py."""
    ascent = Path(sys.executable).with_name("ascent")
    out = here / "out.json"
    args = ["evaluate", "python:usermod:one_at_a_time", "--episodes", "2", "--nominal"]
    res = subprocess.run(
        [str(ascent), *args, "--executor", "local", "--workers", "2", "--json", str(out)],
        capture_output=True,
        text=True,
        check=False,
        cwd=here,
        env={"PATH": "/usr/bin:/bin", "HOME": str(here)},
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    assert "local executor" in res.stdout and "2 chunks" in res.stdout
    doc = json.loads(out.read_text())
    assert [e["termination"] for e in doc["episodes"]] == ["cutoff", "cutoff"]


def test_a_module_that_cannot_be_imported_fails_once_with_its_name(here):
    with pytest.raises(ValueError, match="cannot resolve policy spec 'python:nomod:x'"):
        evaluate("python:nomod:x", Suite(episodes=2, seed=1), executor="serial")
