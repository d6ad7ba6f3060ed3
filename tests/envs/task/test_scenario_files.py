import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ascent_gym.envs.task.scenario_files import (
    dumps_scenario,
    load_scenario,
    loads_scenario,
    resolve_scenario,
    scenario_to_dict,
)
from ascent_gym.envs.task.scenarios import SCENARIOS


@pytest.mark.parametrize("name", sorted(SCENARIOS))
@pytest.mark.parametrize("fmt", ["toml", "json"])
def test_every_preset_round_trips_exactly(name, fmt, tmp_path):
    sc = SCENARIOS[name]
    path = tmp_path / f"s.{fmt}"
    path.write_text(dumps_scenario(sc, fmt))
    assert load_scenario(path) == sc
    assert resolve_scenario(str(path)) == sc


@settings(max_examples=50, deadline=None)
@given(
    thrust=st.floats(1e3, 5e6),
    alt=st.floats(1.0, 1e6),
    fpa=st.floats(-1.5, 1.5),
    interval=st.floats(1e-3, 60.0),
)
def test_arbitrary_floats_round_trip_bit_for_bit(thrust, alt, fpa, interval):
    data = scenario_to_dict(SCENARIOS["falcon9-leo200"])
    data["vehicle"]["engine"]["thrust_n"] = thrust
    data["initial_state"]["altitude_m"] = alt
    data["initial_state"]["flight_path_angle_rad"] = fpa
    data["control_interval_s"] = interval
    sc = loads_scenario(json.dumps(data), "json")
    for fmt in ("toml", "json"):
        again = loads_scenario(dumps_scenario(sc, fmt), fmt)
        assert again == sc
        assert again.vehicle.engine.thrust_n == thrust


def _toml_without(key_line_start):
    text = dumps_scenario(SCENARIOS["falcon9-leo200"], "toml")
    return "\n".join(line for line in text.splitlines() if not line.startswith(key_line_start))


def test_missing_field_is_named():
    with pytest.raises(ValueError, match=r"vehicle\.engine\.thrust_n"):
        loads_scenario(_toml_without("thrust_n"), "toml")
    with pytest.raises(ValueError, match="control_interval_s"):
        loads_scenario(_toml_without("control_interval_s"), "toml")


def test_unknown_field_is_named():
    data = scenario_to_dict(SCENARIOS["falcon9-leo200"])
    data["target"]["apogee_km"] = 400
    with pytest.raises(ValueError, match="apogee_km") as err:
        loads_scenario(json.dumps(data), "json")
    assert "target" in str(err.value)


def test_invalid_value_in_file_names_field():
    data = scenario_to_dict(SCENARIOS["falcon9-leo200"])
    data["vehicle"]["dry_mass_kg"] = 1e6
    with pytest.raises(ValueError, match="dry_mass_kg"):
        loads_scenario(json.dumps(data), "json")
    data = scenario_to_dict(SCENARIOS["falcon9-leo200"])
    data["target"]["periapsis_altitude_m"] = "200 km"
    with pytest.raises(ValueError, match="periapsis_altitude_m"):
        loads_scenario(json.dumps(data), "json")


def test_bad_files(tmp_path):
    bad = tmp_path / "s.toml"
    bad.write_text("name = [unclosed")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_scenario(bad)
    with pytest.raises(ValueError, match=r"\.toml or \.json"):
        load_scenario(tmp_path / "s.yaml")
    with pytest.raises(ValueError, match="cannot read"):
        load_scenario(tmp_path / "missing.json")


def test_non_finite_floats_have_one_json_spelling():
    from ascent_gym.envs.task.files import decode_non_finite, encode_non_finite

    doc = {"a": [float("inf"), -float("inf"), 1.5], "b": (float("nan"),), "name": "inf"}
    text = json.dumps(encode_non_finite(doc), allow_nan=False)
    assert text == '{"a": ["inf", "-inf", 1.5], "b": ["nan"], "name": "inf"}'
    back = decode_non_finite(json.loads(text), keep=("name",))
    assert back["a"] == [float("inf"), -float("inf"), 1.5] and back["name"] == "inf"
    # a scenario field given as such a string is read as the float, which the field refuses
    data = scenario_to_dict(SCENARIOS["falcon9-leo200"])
    data["vehicle"]["dry_mass_kg"] = "inf"
    with pytest.raises(ValueError, match="dry_mass_kg"):
        loads_scenario(json.dumps(data), "json")
