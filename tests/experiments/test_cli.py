import math
import re
import subprocess
import sys

import pytest

from ascent_gym.agents.registry import POLICIES
from ascent_gym.envs.task.ignition3d import plan_ignition_3d
from ascent_gym.envs.task.scenario_files import loads_scenario
from ascent_gym.envs.task.scenarios import SCENARIOS, SCENARIOS_3D
from ascent_gym.experiments.cli import main
from ascent_gym.experiments.reports import leaderboard


def test_scenarios_lists_every_preset(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in SCENARIOS:
        assert name in out
    assert "falcon9-leo200 (default)" in out


@pytest.mark.parametrize("fmt", ["toml", "json"])
def test_export_round_trips(capsys, fmt):
    assert main(["scenarios", "--export", "centaur-leo185", "--format", fmt]) == 0
    assert loads_scenario(capsys.readouterr().out, fmt) == SCENARIOS["centaur-leo185"]


@pytest.mark.slow
def test_demo_reports_a_targeted_insertion_and_the_leaderboard(capsys, tmp_path):
    assert main(["demo", "--episodes", "10", "--results", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    # the nominal burn: one nominal mass-law episode, inserted within 50 m of 200 x 200 km
    assert "the mass-law guidance, one nominal episode" in out
    assert "end of burn: cutoff" in out
    assert _achieved_orbit_km(out) == pytest.approx((200.0, 200.0), abs=0.05)
    assert "10 dispersed episodes" in out and "| rank |" in out
    # the baselines and the two shipped agents (trained on this, the default, scenario)
    names = sorted(p.name.split("__")[0] for p in tmp_path.glob("*__falcon9-leo200__*.json"))
    assert names == [
        "mass-law",
        "mass-law-adaptive",
        "mass-law-tuned",
        "open-loop",
        "optimal-open-loop",
        "ppo",
        "ppo-residual",
        "upfg",
    ]
    assert "Training budget: `ppo`" in out
    # and a glimpse of the 3-D track: the policies that fly the 3-D task, on 10 episodes
    three_d = sorted(p.name.split("__")[0] for p in tmp_path.glob("*__falcon9-iss__*.json"))
    assert three_d == sorted(leaderboard.shipped_policies("falcon9-iss"))
    assert "**falcon9-iss** (3-D), 10 dispersed episodes" in out


@pytest.mark.slow
def test_demo_from_an_exported_file(tmp_path, capsys):
    path = tmp_path / "mine.json"
    main(["scenarios", "--export", "sivb-parking185", "--format", "json"])
    path.write_text(capsys.readouterr().out)
    assert (
        main(
            ["demo", "--scenario", str(path), "--episodes", "4", "--results", str(tmp_path / "res")]
        )
        == 0
    )
    assert _achieved_orbit_km(capsys.readouterr().out) == pytest.approx((185.0, 185.0), abs=0.05)


def _achieved_orbit_km(out):
    found = re.search(r"achieved orbit: periapsis ([\d.]+) km, apoapsis ([\d.]+) km", out)
    assert found, out
    return float(found[1]), float(found[2])


def test_policies_lists_the_registry(capsys):
    assert main(["policies"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["policy", "kind", "tasks", "description"]
    rows = {line.split()[0]: tuple(line.split()[1:3]) for line in lines[1:]}
    assert rows == {n: (e.kind, ",".join(e.tasks)) for n, e in POLICIES.items()}


def test_user_errors_exit_1_with_one_line(capsys):
    assert main(["scenarios", "--export", "nope"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("ascent: error: unknown scenario 'nope'")
    assert len(err.strip().splitlines()) == 1


def test_bad_usage_exits_2():
    with pytest.raises(SystemExit) as exc:
        main(["bogus"])
    assert exc.value.code == 2


@pytest.mark.slow
def test_console_script_installed():
    res = subprocess.run(
        [sys.executable, "-m", "ascent_gym.experiments.cli", "scenarios"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert res.returncode == 0
    assert "loi-tmx66180" in res.stdout


@pytest.mark.slow  # the whole Table I, 900 s row included (~15 s)
def test_target_loi_json_rows(tmp_path, capsys):
    import json

    path = tmp_path / "loi.json"
    assert main(["target", "loi", "--json", str(path)]) == 0
    out = capsys.readouterr().out
    assert "Table I of NASA TM-X-66180" in out
    data = json.loads(path.read_text())
    keys = {
        "burn_duration_s",
        "inclination_deg",
        "rca_km",
        "eccentricity",
        "pitch_deg",
        "yaw_deg",
        "iterations",
        "function_evaluations",
        "t0_shift_s",
        "converged",
    }
    assert [row["burn_duration_s"] for row in data["rows"]] == [5.0, 20.0, 60.0, 900.0]
    for row in data["rows"]:
        assert keys <= set(row)
        assert row["converged"] is True
        assert abs(row["inclination_deg"] - 88.7) < 1e-3
        assert abs(row["rca_km"] - 2428.88) < 0.01
        if row["burn_duration_s"] <= 60.0:  # the report's Table I rows
            assert row["function_evaluations"] <= 60
    # The finite-burn loss grows with the burn duration.
    losses = [row["gravity_loss_m_s"] for row in data["rows"]]
    assert losses == sorted(losses) and losses[0] < 0.05 < 1.0 < losses[-1]


@pytest.mark.slow
def test_target_scenario_monte_carlo(tmp_path, capsys):
    import json

    path, plot = tmp_path / "plan.json", tmp_path / "mc.png"
    args = [
        "target",
        "sivb-parking185",
        "--monte-carlo",
        "20",
        "--seed",
        "3",
        "--json",
        str(path),
        "--plot",
        str(plot),
    ]
    assert main(args) == 0
    assert "Ignition plan of 'sivb-parking185'" in capsys.readouterr().out
    data = json.loads(path.read_text())
    assert data["monte_carlo"]["samples"] == 20
    assert data["monte_carlo"]["base_seed"] == 3
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(args) == 0  # same seed, same statistics
    again = json.loads(path.read_text())
    assert again["monte_carlo"]["statistics"] == data["monte_carlo"]["statistics"]


@pytest.mark.parametrize("name", sorted(SCENARIOS_3D))
def test_target_a_3d_preset_prints_its_3d_plan(tmp_path, capsys, name):
    import json

    path = tmp_path / "plan.json"
    assert main(["target", name, "--json", str(path)]) == 0
    out = capsys.readouterr().out
    target_deg = math.degrees(SCENARIOS_3D[name].target.inclination_rad)
    assert f"3-D ignition plan of {name!r}" in out
    for label in ("coast from staging", "attitude", "yaw", "plane", "status"):
        assert f"  {label} " in out, label
    assert f"inclination {target_deg:.4f} deg (target {target_deg:.4f})" in out
    assert "status              converged" in out
    data = json.loads(path.read_text())
    plan = plan_ignition_3d(SCENARIOS_3D[name])
    assert data["ignition_time_s"] == plan.ignition_time_s
    assert data["yaw_rad"] == plan.yaw_rad and data["initial_yaw_rad"] == plan.initial_yaw_rad
    assert data["plane_targeted"] and data["status"] == "converged"
    assert math.degrees(data["inclination_rad"]) == pytest.approx(target_deg, abs=1e-3)


@pytest.mark.slow
def test_demo_on_a_3d_preset_flies_the_3d_task(tmp_path, capsys):
    assert (
        main(["demo", "--scenario", "falcon9-iss", "--episodes", "2", "--results", str(tmp_path)])
        == 0
    )
    out = capsys.readouterr().out
    assert "the mass-law-yaw guidance, one nominal episode" in out and "(3-D task)" in out
    assert "end of burn: cutoff" in out and "wedge to the target plane" in out
    assert _achieved_orbit_km(out) == pytest.approx((200.0, 360.0), abs=0.05)
    flown = sorted(p.name.split("__")[0] for p in tmp_path.glob("*__falcon9-iss__*.json"))
    assert flown == sorted(leaderboard.shipped_policies("falcon9-iss"))
    assert not list(tmp_path.glob("*__falcon9-leo200__*.json"))  # no planar track here
    assert "**falcon9-iss** (3-D), 2 dispersed episodes" in out


def test_target_rejects_bad_input(capsys):
    assert main(["target", "loi", "--monte-carlo", "0"]) == 1
    assert "--monte-carlo" in capsys.readouterr().err
    assert main(["target", "nope"]) == 1


@pytest.mark.slow
def test_leaderboard_run_flies_every_shipped_policy(tmp_path, capsys):
    args = ["leaderboard", "--run", "--episodes", "4", "--results", str(tmp_path)]
    assert main([*args, "--executor", "serial"]) == 0
    out = capsys.readouterr().out
    # every track's policies: the planar track's eight, those that fly the 3-D task on
    # falcon9-iss, and on the fault tracks the baselines and their nominal scenario's agents
    three_d = leaderboard.shipped_policies("falcon9-iss")
    per_track = [
        [
            p
            for p in leaderboard.shipped_policies(t.scenario, t.agents_of)
            if p not in dict(t.excluded)
        ]
        for t in leaderboard.TRACKS
    ]
    assert len(per_track[0]) == 8
    assert f"{sum(map(len, per_track))} results files written" in out
    assert sorted(p.name.split("__")[0] for p in tmp_path.glob("*__falcon9-iss__*")) == sorted(
        three_d
    )
    assert "**falcon9-iss** (3-D), 4 dispersed episodes" in out
    rows = {line.split("|")[2].strip() for line in out.splitlines() if line.startswith("|    ")}
    assert rows == {  # both tracks' rows: mass-law-yaw flies only the 3-D one
        "mass-law",
        "mass-law-adaptive",
        "mass-law-tuned",
        "mass-law-yaw",
        "open-loop",
        "optimal-open-loop",
        "ppo",
        "ppo-residual",
        "upfg",
        "ppo-3d",  # the 3-D agents, on their own scenario's tracks only
        "ppo-residual-3d",
        "ppo-residual-actuator",  # on the actuator track it was trained on
    }
    assert "vs mass-law" in out
    # agents fly only the scenario they were trained on
    other = tmp_path / "sivb"
    assert (
        main(
            [
                "leaderboard",
                "--run",
                "--episodes",
                "2",
                "--scenario",
                "sivb-parking185",
                "--results",
                str(other),
                "--executor",
                "serial",
            ]
        )
        == 0
    )
    assert sorted(p.name.split("__")[0] for p in other.glob("*.json")) == [
        "mass-law",
        "mass-law-adaptive",
        "mass-law-tuned",
        "open-loop",
        "optimal-open-loop",
        "upfg",
    ]
