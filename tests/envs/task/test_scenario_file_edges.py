"""Scenario files that are too big, not UTF-8, duplicated or out of a float's range.

Each is refused with one ``ValueError`` line naming the file and, where it has one, the field;
a byte-order mark is accepted. A Scenario built in Python from lists (a list-of-lists covariance)
hashes like the preset it equals, so the ignition-plan cache takes it.
"""

import dataclasses
import json
import os

import gymnasium as gym
import numpy as np
import pytest

import ascent_gym.envs  # noqa: F401
from ascent_gym.envs.physics.vehicles import Engine
from ascent_gym.envs.targeting.dispersions import Dispersions
from ascent_gym.envs.task.scenario_files import (
    MAX_SCENARIO_FILE_BYTES,
    dumps_scenario,
    load_scenario,
)
from ascent_gym.envs.task.scenarios import SCENARIOS

NAME = "falcon9-leo200"
JSON = dumps_scenario(SCENARIOS[NAME], "json")
TOML = dumps_scenario(SCENARIOS[NAME], "toml")


def _refused(path, *needles):
    with pytest.raises(ValueError) as err:
        load_scenario(path)
    message = str(err.value)
    assert "\n" not in message and str(path) in message
    for needle in needles:
        assert needle in message, message
    return message


@pytest.mark.parametrize("fmt,text", [("json", JSON), ("toml", TOML)])
def test_an_integer_too_large_for_a_float_names_its_field(tmp_path, fmt, text):
    for digits in (310, 400, 5000):  # past 1.8e308; past 400 and 4300 digits (int() limits)
        sep = '"thrust_n": ' if fmt == "json" else "thrust_n = "
        path = tmp_path / f"s.{fmt}"
        path.write_text(text.replace(f"{sep}981000.0", f"{sep}1{'0' * digits}"))
        if fmt == "toml" and digits == 5000:
            _refused(path, "more than", "digits")  # tomllib converts before we see the key
        else:
            _refused(path, "vehicle.engine.thrust_n")


def test_a_huge_integer_in_python_is_refused_by_the_dataclass():
    with pytest.raises(ValueError, match=r"Engine\.thrust_n must be finite: integer too large"):
        Engine(thrust_n=10**400, exhaust_velocity_m_s=3000.0)


def test_duplicate_json_keys_are_refused_with_their_path(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(JSON.replace('"thrust_n": 981000.0', '"thrust_n": 981000.0, "thrust_n": 1.0'))
    _refused(path, "'vehicle.engine.thrust_n' is given more than once")
    top = json.loads(JSON)
    text = json.dumps(top)[:-1] + ', "control_interval_s": 0.5}'
    path.write_text(text)
    _refused(path, "'control_interval_s' is given more than once")


def test_duplicate_toml_keys_are_refused_with_their_line(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(TOML.replace("thrust_n = 981000.0", "thrust_n = 981000.0\nthrust_n = 1.0"))
    _refused(path, "not valid TOML", "line")


@pytest.mark.parametrize("fmt,text", [("json", JSON), ("toml", TOML)])
def test_a_byte_order_mark_is_accepted(tmp_path, fmt, text):
    path = tmp_path / f"s.{fmt}"
    path.write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert load_scenario(path) == SCENARIOS[NAME]


@pytest.mark.parametrize("fmt,text", [("json", JSON), ("toml", TOML)])
def test_invalid_utf8_names_line_column_and_key(tmp_path, fmt, text):
    path = tmp_path / f"s.{fmt}"
    raw = text.encode()
    at = raw.index(b"second stage, 12 t payload")  # in vehicle.name
    path.write_bytes(raw[:at] + b"\xff\xfe" + raw[at:])
    line = raw[:at].count(b"\n") + 1
    message = _refused(path, "not UTF-8", "0xff", f"line {line}", "'name'")
    assert "codec" not in message  # not Python's UnicodeDecodeError text


def test_a_device_or_an_oversized_file_is_refused_before_it_is_read(tmp_path):
    link = tmp_path / "zero.json"
    os.symlink("/dev/zero", link)
    _refused(link, "not a regular file")
    big = tmp_path / "big.json"
    big.write_text(JSON + " " * MAX_SCENARIO_FILE_BYTES)
    _refused(big, "bytes, more than")


def test_deeply_nested_json_is_refused_without_recursion(tmp_path):
    path = tmp_path / "s.json"
    path.write_text("[" * 200_000 + "]" * 200_000)
    _refused(path, "nests deeper")


def test_a_scenario_built_with_a_list_covariance_hashes_and_flies():
    sc = SCENARIOS[NAME]
    d = sc.dispersions
    for cov in ([list(r) for r in d.state_covariance], np.array(d.state_covariance)):
        built = dataclasses.replace(
            sc,
            dispersions=Dispersions(
                cov, d.thrust_sigma_fraction, d.pitch_sigma_rad, d.yaw_sigma_rad
            ),
        )
        assert isinstance(built.dispersions.state_covariance, tuple)
        assert built == sc and hash(built) == hash(sc)
    env = gym.make("AscentEnv-v0", scenario=built)
    obs, _ = env.reset(seed=3)
    ref, _ = gym.make("AscentEnv-v0").reset(seed=3)
    assert np.array_equal(obs, ref)  # the same dispersed start as the preset
