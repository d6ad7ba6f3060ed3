"""The 3-D track: a 3-D scenario's suite flies the 3-D task through the one protocol."""

import copy
import json
import math

import numpy as np
import pytest

from ascent_gym.agents.registry import POLICIES
from ascent_gym.envs.task.scenario_files import dumps_scenario
from ascent_gym.envs.task.scenarios import SCENARIOS, SCENARIOS_3D
from ascent_gym.envs.task.task3d import Ascent3DTask
from ascent_gym.experiments.cli import main
from ascent_gym.experiments.evaluation.flights import PLANE_COLUMNS, suite_task
from ascent_gym.experiments.evaluation.identity import fingerprint, short
from ascent_gym.experiments.evaluation.protocol import PLANE_SUMMARIES, evaluate
from ascent_gym.experiments.evaluation.results_files import (
    ResultsFileError,
    read_results,
    results_path,
    write_results,
)
from ascent_gym.experiments.evaluation.suite import Suite, scenario_task, suite_identity
from ascent_gym.experiments.reports import console, leaderboard

SMALL_3D = Suite("falcon9-iss", episodes=6, seed=2)


def _zero_yaw_upfg(task, batched):
    """UPFG's pitch with no yaw: it keeps the staging plane, 0.3 deg off the ISS plane."""
    from ascent_gym.baselines.upfg import UpfgGuidance

    inner = UpfgGuidance(task, batched=batched)

    class ZeroYaw:
        def __init__(self):
            self.batched = batched

        def reset(self, mask=None):
            inner.reset(mask)

        def __call__(self, observation):
            action = np.array(inner(observation), dtype=float)
            action[..., 1] = 0.0
            return action

    return ZeroYaw()


@pytest.fixture(scope="module")
def upfg_3d():
    return evaluate("upfg", SMALL_3D, executor="serial")


@pytest.fixture
def upfg_file(upfg_3d, tmp_path):
    return write_results(upfg_3d, results_path(tmp_path, "upfg", SMALL_3D))


def test_a_3d_preset_or_a_file_with_a_node_is_the_3d_task(tmp_path):
    assert all(scenario_task(name) == "ascent3d" for name in SCENARIOS_3D)
    assert all(scenario_task(name) == "ascent" for name in SCENARIOS)
    path = tmp_path / "iss.toml"
    path.write_text(dumps_scenario(SCENARIOS_3D["falcon9-iss"]))
    assert Suite(str(path), episodes=1).task == "ascent3d"
    assert isinstance(suite_task(Suite(str(path), episodes=1)), Ascent3DTask)
    with pytest.raises(ValueError, match="3-D presets"):
        Suite("nope")


def test_a_3d_suite_writes_a_valid_file_with_the_plane_columns(upfg_3d, upfg_file):
    doc = read_results(upfg_file)
    protocol = doc["identity"]["protocol"]
    assert protocol["task"] == "ascent3d" and protocol["env_id"] == "Ascent3DEnv-v0"
    assert "yaw_limit_rad" in doc["identity"]["environment"]
    for e in doc["episodes"]:
        assert set(PLANE_COLUMNS) <= set(e)
        height = math.sqrt(0.5 * (e["periapsis_error_km"] ** 2 + e["apoapsis_error_km"] ** 2))
        assert e["height_error_km"] == pytest.approx(height, rel=1e-12)
        assert e["insertion_error_km"] == pytest.approx(math.hypot(height, e["plane_error_km"]))
    for name in PLANE_SUMMARIES:
        assert name in doc["summary"] and "p95" in doc["summary"][name]
    assert doc["summary"]["success_rate"] == 1.0  # UPFG reaches the plane on every episode
    assert "wedge median" in console.summary_text(upfg_3d)


def test_a_3d_fingerprint_differs_from_every_planar_one():
    three_d = fingerprint(suite_identity(SMALL_3D)[0])
    planar = [
        fingerprint(suite_identity(Suite(name, episodes=6, seed=2))[0])
        for name in ("falcon9-leo200", "centaur-leo185", "sivb-parking185")
    ]
    assert three_d not in planar
    assert three_d != fingerprint(suite_identity(Suite("falcon9-dogleg", 6, 2))[0])


def test_a_3d_identity_records_the_3d_plan_its_episodes_start_from():
    from ascent_gym.envs.task.ignition3d import plan_ignition_3d

    plan = plan_ignition_3d(SCENARIOS_3D["falcon9-dogleg"])
    block = suite_identity(Suite("falcon9-dogleg", 6, 2))[0]["plan"]
    assert block["ignition_time_s"] == plan.ignition_time_s
    assert block["initial_pitch_rad"] == plan.initial_pitch_rad
    assert block["initial_yaw_rad"] == plan.initial_yaw_rad != 0.0
    assert "initial_yaw_rad" not in suite_identity(Suite())[0]["plan"]


def test_the_default_planar_track_keeps_its_published_fingerprint():
    # the README's leaderboard heading: the 3-D task must not move the planar identity
    assert short(leaderboard.default_track_fingerprint()) == "3215df94b1"
    assert "task" not in suite_identity(Suite())[0]["protocol"]
    assert short(leaderboard.TRACKS[0].fingerprint()) == "3215df94b1"


@pytest.mark.parametrize(
    "forge, fragment",
    [
        (lambda d: d["episodes"][2].pop("wedge_rad"), "lacks the plane column(s) ['wedge_rad']"),
        (lambda d: d["episodes"][0].pop("plane_error_km"), "lacks the plane column"),
        (
            lambda d: d["episodes"][1].update(
                plane_error_km=d["episodes"][1]["plane_error_km"] / 2
            ),
            "is not its wedge",
        ),
        (
            lambda d: d["episodes"][1].update(wedge_rad=0.5 * d["episodes"][1]["wedge_rad"]),
            "is not its wedge",
        ),
        (lambda d: d["episodes"][3].update(wedge_rad=-1e-6), "outside"),
        (
            lambda d: d["episodes"][0].update(height_error_km=0.0),
            "height_error_km = 0 is not the RMS",
        ),
        (
            lambda d: d["summary"]["wedge_rad"].update(median=0.0),
            "summary.wedge_rad.ci95",
        ),
        (lambda d: d["summary"].pop("plane_error_km"), "summary lacks the field(s)"),
    ],
)
def test_a_forged_or_missing_plane_column_is_refused(upfg_file, forge, fragment):
    doc = json.loads(upfg_file.read_text())
    forge(doc)
    upfg_file.write_text(json.dumps(doc))
    with pytest.raises(ResultsFileError) as err:
        read_results(upfg_file)
    assert fragment in str(err.value) and "\n" not in str(err.value)


def test_a_3d_file_passed_off_as_planar_is_refused(upfg_file):
    doc = json.loads(upfg_file.read_text())
    for e in doc["episodes"]:  # the planar checks hold: insertion error as the height RMS
        e["insertion_error_km"] = e["height_error_km"]
    del doc["identity"]["protocol"]["task"]
    doc["suite"]["fingerprint"] = fingerprint(doc["identity"])
    upfg_file.write_text(json.dumps(doc))
    with pytest.raises(ResultsFileError, match="3-D scenarios are flown by the 3-D task"):
        read_results(upfg_file)


@pytest.mark.slow
def test_batched_single_and_local_flights_of_the_3d_task_agree(upfg_3d):
    suite = Suite("falcon9-iss", episodes=6, seed=2)
    single = evaluate("upfg", suite, batched=False, executor="serial")
    assert single.episodes == upfg_3d.episodes


@pytest.mark.slow
def test_local_workers_fly_the_3d_task_bit_for_bit(upfg_3d):
    pooled = evaluate("upfg", SMALL_3D, executor="local", workers=2, chunk_size=2)
    assert pooled.timing["chunks"] == 3 and pooled.episodes == upfg_3d.episodes


@pytest.mark.slow
def test_the_leaderboard_renders_the_3d_track_with_its_paired_column(upfg_file, tmp_path):
    other = evaluate(_zero_yaw_upfg, SMALL_3D)
    other_file = write_results(other, tmp_path / "zero-yaw.json")
    docs = leaderboard.load([upfg_file, other_file])
    reference = leaderboard.TRACKS[1].reference
    assert reference == ("mass-law-yaw" if "mass-law-yaw" in POLICIES else "upfg")
    table = leaderboard.render(docs)
    assert "**falcon9-iss** (3-D), 6 dispersed episodes" in table
    assert "wedge median (deg)" in table and "plane error median (km)" in table
    if reference == "upfg":
        assert "vs upfg: median diff" in table
        row = next(line for line in table.splitlines() if "_zero_yaw_upfg" in line)
        assert "0/6" in row.split("|")[-3]  # the zero-yaw flight loses every episode
        wedge = float(row.split("|")[7])
        assert wedge == pytest.approx(0.3, abs=0.05)  # the staging plane's 0.3 deg
    assert "success also needs the wedge within 0.01 deg" in table


def test_the_readme_block_needs_every_track(upfg_file, monkeypatch):
    monkeypatch.setattr(leaderboard, "TRACKS", leaderboard.TRACKS[:2])  # the nominal tracks
    docs = leaderboard.load([upfg_file])
    with pytest.raises(leaderboard.ResultsMismatchError, match="no results of the default"):
        leaderboard.render(docs, only_tracks=True)
    planar = copy.deepcopy(docs[0])
    planar["suite"]["fingerprint"] = leaderboard.default_track_fingerprint()
    planar["identity"]["protocol"].pop("task")
    with pytest.raises(leaderboard.ResultsMismatchError, match="no results of the falcon9-iss"):
        leaderboard.render([planar], only_tracks=True)
    three_d = copy.deepcopy(docs[0])
    three_d["suite"]["fingerprint"] = leaderboard.TRACKS[1].fingerprint()
    block = leaderboard.render([three_d, planar, docs[0]], only_tracks=True)
    assert block.count("| rank |") == 2
    assert block.index("fingerprint 3215df94b1") < block.index("(3-D)")


def test_shipped_policies_of_a_track_are_those_that_fly_its_task():
    three_d = leaderboard.shipped_policies("falcon9-iss")
    assert "upfg" in three_d and "mass-law" not in three_d and "ppo" not in three_d
    assert all("ascent3d" in POLICIES[name].tasks for name in three_d)
    assert "mass-law" in leaderboard.shipped_policies("falcon9-leo200")


@pytest.mark.slow
def test_cli_evaluates_a_3d_preset_and_lists_the_3d_presets(tmp_path, capsys):
    path = tmp_path / "r.json"
    args = ["evaluate", "upfg", "--scenario", "falcon9-iss", "--episodes", "3"]
    assert main([*args, "--json", str(path), "--executor", "serial"]) == 0
    assert "wedge median" in capsys.readouterr().out
    assert read_results(path)["identity"]["protocol"]["task"] == "ascent3d"
    assert main(["evaluate", "mass-law", "--scenario", "falcon9-iss", "--episodes", "2"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "flies ascent only" in err[0]
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert "falcon9-iss (3-D default)" in out and "falcon9-dogleg (3-D)" in out
