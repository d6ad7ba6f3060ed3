"""The user-scenario benchmark: its catalogue and the generated docs section."""

import pytest

from ascent_gym.envs.physics.vehicles import STANDARD_GRAVITY_M_S2
from ascent_gym.envs.task.ignition import is_ascent
from ascent_gym.experiments.benchmarks import user_scenarios as us


def test_the_catalogue_has_25_distinct_ascents_of_every_kind():
    scenarios = us.user_scenarios()
    assert len(scenarios) >= 25
    assert len({s.name for s in scenarios}) == len(scenarios)
    assert len(set(scenarios)) == len(scenarios)  # no two equal scenarios under two names
    assert all(is_ascent(s) for s in scenarios)
    tw = [s.vehicle.thrust_to_weight(STANDARD_GRAVITY_M_S2) for s in scenarios]
    assert min(tw) < 0.2 and max(tw) > 1.5  # low and high thrust-to-weight
    elliptic = [
        s for s in scenarios if s.target.apoapsis_altitude_m > s.target.periapsis_altitude_m
    ]
    assert len(elliptic) >= 5
    staging_km = [s.initial_state.altitude_m / 1e3 for s in scenarios]
    assert min(staging_km) <= 60 and max(staging_km) >= 200


def test_write_docs_replaces_only_the_generated_section(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(f"head\n{us.BEGIN}\nold table\n{us.END}\ntail\n")
    us.write_docs("new table", page)
    assert page.read_text() == f"head\n{us.BEGIN}\nnew table\n{us.END}\ntail\n"
    page.write_text("no markers\n")
    with pytest.raises(ValueError, match="needs the markers"):
        us.write_docs("x", page)


def test_table_rows_say_converged_or_fallback():
    row = {
        "name": "x",
        "tw": 0.5,
        "burn_s": 300.0,
        "plan": "fallback",
        "planned_burn_s": 250.0,
        "integrations": 23,
        "build_s": 0.1,
        "termination": "cutoff",
        "flown_burn_s": 260.0,
        "pe_m": -1.25,
        "ap_m": 2.5,
    }
    lines = us.table([row]).splitlines()
    assert len(lines) == 3
    assert (
        lines[2]
        == "| x | 0.50 | 300 | fallback | 250.0 | 23 | 0.10 | cutoff | 260.0 | -1.2 | +2.5 |"
    )
