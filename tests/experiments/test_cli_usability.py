"""What a user meets first: help texts, the executor default, torch threads, the preset list."""

import argparse
import os

import pytest
import torch

from ascent_gym.agents.threads import (
    TORCH_THREADS_ENV,
    set_torch_threads,
    torch_threads,
)
from ascent_gym.envs.task.ignition import is_ascent
from ascent_gym.envs.task.scenarios import SCENARIOS
from ascent_gym.experiments.cli import build_parser, main
from ascent_gym.experiments.evaluation.executors import map_chunks


def _parsers(parser, path=("ascent",)):
    """Every (path, parser) of the command line, sub-commands included."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                assert helps.get(name), f"sub-command {name!r} has no help"
                yield from _parsers(sub, (*path, name))


def test_every_option_and_argument_has_help():
    missing, seen = [], 0
    for path, parser in _parsers(build_parser()):
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction | argparse._SubParsersAction):
                continue
            seen += 1
            if not action.help or action.help == argparse.SUPPRESS:
                missing.append(f"{' '.join(path)} {action.option_strings or action.dest}")
    assert seen > 60  # the walk reached every sub-command
    assert missing == []


def test_the_help_names_the_executor_that_runs(capsys, tmp_path):
    parser = build_parser()
    evaluate = next(a for a in parser._actions if a.dest == "command").choices["evaluate"]
    executor = next(a for a in evaluate._actions if a.dest == "executor")
    assert executor.default == "local" and "local (a pool of processes here; the default" in (
        executor.help
    )
    # one chunk (a batched suite of 4 episodes): run here, and said so in local's terms
    assert main(["evaluate", "mass-law", "--episodes", "4", "--results", str(tmp_path)]) == 0
    assert "local executor: one chunk, run in this process" in capsys.readouterr().out
    # several chunks: the pool of the default executor
    args = ["evaluate", "python:ascent_gym.baselines.mass_law:MassLawGuidance", "--nominal"]
    assert main([*args, "--episodes", "2", "--workers", "2", "--results", str(tmp_path)]) == 0
    assert "local executor, 2 workers, 2 chunks" in capsys.readouterr().out


def _threads(chunk):
    return torch.get_num_threads()


@pytest.fixture
def threads_env(monkeypatch):
    monkeypatch.delenv(TORCH_THREADS_ENV, raising=False)
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


def test_torch_runs_one_thread_per_process_unless_told(threads_env, monkeypatch):
    torch.set_num_threads(3)  # whatever torch had
    assert torch_threads() == 1
    outcomes = map_chunks(_threads, (), [[0], [1]], executor="local", workers=2)
    assert outcomes == [1, 1]
    assert map_chunks(_threads, (), [[0]], executor="serial") == [1]
    assert torch.get_num_threads() == 1  # the serial chunk ran here, on one thread
    assert set_torch_threads(2) == 2 and os.environ[TORCH_THREADS_ENV] == "2"
    assert map_chunks(_threads, (), [[0], [1]], executor="local", workers=2) == [2, 2]
    monkeypatch.setenv(TORCH_THREADS_ENV, "zero")
    with pytest.raises(ValueError, match=TORCH_THREADS_ENV):
        torch_threads()
    with pytest.raises(ValueError, match="positive integer"):
        set_torch_threads(0)


def test_the_torch_threads_option(threads_env, tmp_path, capsys):
    args = ["evaluate", "mass-law", "--episodes", "2", "--results", str(tmp_path)]
    assert main([*args, "--torch-threads", "2"]) == 0
    assert torch.get_num_threads() == 2 and os.environ[TORCH_THREADS_ENV] == "2"
    capsys.readouterr()
    assert main([*args, "--torch-threads", "0"]) == 1
    err = capsys.readouterr().err
    assert "torch threads = 0 must be a positive integer" in err and len(err.splitlines()) == 1
    for command in ("evaluate", "demo", "leaderboard", "train", "sweep"):
        assert "--torch-threads" in _help(command)


def _help(command):
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return sub.choices[command].format_help()


def test_presets_the_env_cannot_fly_are_listed_apart(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    flown, _, targeting = out.partition("Targeting-only presets")
    assert targeting, "no separate list of targeting-only presets"
    for name, sc in SCENARIOS.items():
        assert (name in flown) == is_ascent(sc) and (name in targeting) != is_ascent(sc)
    assert "loi-tmx66180" in targeting


@pytest.mark.slow  # a (tiny) training run: about 5 to 10 s here
def test_training_runs_torch_on_the_count_it_is_given(threads_env, monkeypatch, tmp_path):
    from ascent_gym.experiments.training.train import TrainConfig, train

    config = TrainConfig(
        timesteps=128,
        n_envs=4,
        eval_every=128,
        eval_episodes=1,
        out=str(tmp_path / "run"),
        overrides={"batch_size": 128, "n_steps": 32, "behaviour_cloning": None},
    )
    torch.set_num_threads(3)  # whatever torch had; the run is told 2
    monkeypatch.setenv(TORCH_THREADS_ENV, "2")
    record = train(config)
    assert record["torch_threads"] == 2 and torch.get_num_threads() == 2
