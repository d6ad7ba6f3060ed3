import subprocess
import sys

import pytest

from ascent_gym.envs.scenario_files import loads_scenario
from ascent_gym.envs.scenarios import SCENARIOS
from ascent_gym.experiments.cli import main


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


def test_demo_reports_a_targeted_insertion(capsys):
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    assert "end of burn: cutoff" in out
    assert "periapsis 200.0000 km, apoapsis 200.0000 km" in out


def test_demo_from_an_exported_file(tmp_path, capsys):
    path = tmp_path / "mine.json"
    main(["scenarios", "--export", "sivb-parking185", "--format", "json"])
    path.write_text(capsys.readouterr().out)
    assert main(["demo", "--scenario", str(path)]) == 0
    assert "periapsis 185.0000 km" in capsys.readouterr().out


def test_user_errors_exit_1_with_one_line(capsys):
    assert main(["scenarios", "--export", "nope"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("ascent: error: unknown scenario 'nope'")
    assert len(err.strip().splitlines()) == 1


def test_bad_usage_exits_2():
    with pytest.raises(SystemExit) as exc:
        main(["bogus"])
    assert exc.value.code == 2


def test_console_script_installed():
    res = subprocess.run([sys.executable, "-m", "ascent_gym.experiments.cli", "scenarios"],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 0
    assert "loi-tmx66180" in res.stdout
