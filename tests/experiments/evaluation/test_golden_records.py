"""The protocol's records are bit-identical to those made before the issue-14 refactor.

``tests/golden/*.json.gz`` hold the records of mass-law, mass-law-tuned and ppo-residual on the
default suite (200 dispersed episodes, seed 0) written at a319b3f; any change to the physics,
the task core, the policies or the loop that moves one bit of one record fails here.
"""

import gzip
import json
from pathlib import Path

import pytest

from ascent_gym.experiments.evaluation.protocol import evaluate
from ascent_gym.experiments.evaluation.suite import Suite

GOLDEN = Path(__file__).resolve().parents[2] / "golden"


def _golden(name):
    with gzip.open(GOLDEN / f"{name}.json.gz", "rt") as handle:
        return json.load(handle)


def _suite(block, **changes):
    """The golden file's suite; it was written before protocol 4 renamed ``nominal``."""
    fields = {k: v for k, v in block.items() if k != "nominal"}
    if "nominal" in block:
        fields["dispersions"] = not block["nominal"]
    return Suite(**{**fields, **changes})


@pytest.mark.parametrize(
    "name",
    [
        "mass-law",
        pytest.param("mass-law-tuned", marks=pytest.mark.slow),
        pytest.param("ppo-residual", marks=pytest.mark.slow),
    ],
)
def test_records_are_bit_identical_to_the_golden_file(name):
    golden = _golden(name)
    suite = _suite(golden["suite"])
    results = evaluate(name, suite, executor="serial")
    assert results.episodes == golden["episodes"]


@pytest.mark.slow
def test_the_single_env_flight_gives_the_golden_records():
    golden = _golden("mass-law")
    suite = _suite(golden["suite"], episodes=24)
    results = evaluate("mass-law", suite, batched=False, executor="serial")
    assert results.episodes == golden["episodes"][:24]
