"""Options of the ascent environments, validated once, shared by the single and vector env."""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ascent_gym.envs.physics.dynamics import CUTOFF_KINDS, DEFAULT_SUBSTEPS
from ascent_gym.envs.task.ignition import is_ascent
from ascent_gym.envs.task.reward import validate_weights
from ascent_gym.envs.task.scenario_files import resolve_scenario
from ascent_gym.envs.task.scenarios import DEFAULT_SCENARIO, Scenario

#: Keyword options the environments accept (besides ``render_mode`` and, for the vector env,
#: ``num_envs`` and ``max_episode_steps``).
OPTION_NAMES = (
    "scenario",
    "control_interval_s",
    "cutoff",
    "dispersions",
    "observation_noise",
    "pitch_limit_rad",
    "altitude_floor_m",
    "reward_weights",
    "substeps",
)
DEFAULT_ALTITUDE_FLOOR_M = 50e3
#: Allowed control intervals, s. The lower end is 1 ms: below it an episode of a long burn
#: (the ~930 s centaur-like stage) takes over a million steps, far beyond any step limit, while
#: the physics gains nothing (the RK4 sub-steps already resolve a 1 s interval). The upper end
#: is the scenarios' own (a minute-long hold). Construction does not depend on the interval:
#: the ignition plan has its own step (:data:`ascent_gym.envs.task.ignition.PLAN_RK4_STEP_S`).
CONTROL_INTERVAL_RANGE_S = (1e-3, 60.0)


@dataclass(frozen=True)
class AscentConfig:
    """Resolved options. ``scenario`` already carries the control interval and cutoff rule."""

    scenario: Scenario
    dispersions: bool
    observation_noise: float
    pitch_limit_rad: float
    altitude_floor_m: float
    reward_weights: Mapping[str, float] = field(hash=False)
    substeps: int


def _number(name: str, value: Any, low: float, high: float, *, low_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError(f"option {name} = {value!r} must be a finite number")
    value = float(value)
    if value < low or value > high or (low_open and value == low):
        bracket = "(" if low_open else "["
        why = (
            " (below 1 ms an episode needs millions of steps; see CONTROL_INTERVAL_RANGE_S)"
            if name == "control_interval_s"
            else ""
        )
        raise ValueError(f"option {name} = {value!r} is outside {bracket}{low:g}, {high:g}]{why}")
    return value


def make_config(options: Mapping[str, Any]) -> AscentConfig:
    """Validate keyword options (see :data:`OPTION_NAMES`).

    Raises
    ------
    ValueError
        Naming the option: unknown names, wrong types, out-of-range values, a scenario that is
        not an ascent, an altitude floor above the ignition altitude.
    """
    unknown = sorted(set(options) - set(OPTION_NAMES))
    if unknown:
        raise ValueError(f"unknown option(s) {unknown}; options: {list(OPTION_NAMES)}")
    raw = options.get("scenario", DEFAULT_SCENARIO)
    if not isinstance(raw, Scenario | str | Path):
        raise ValueError(
            f"option scenario must be a preset name, a Scenario or a path, got {raw!r}"
        )
    try:
        scenario = resolve_scenario(raw)
    except ValueError as err:
        raise ValueError(f"option scenario: {err}") from None
    if not is_ascent(scenario):
        raise ValueError(f"option scenario: {scenario.name!r} is not an ascent scenario")
    changes: dict[str, Any] = {}
    low, high = CONTROL_INTERVAL_RANGE_S
    if options.get("control_interval_s") is not None:
        changes["control_interval_s"] = _number(
            "control_interval_s", options["control_interval_s"], low, high
        )
    elif not low <= scenario.control_interval_s <= high:
        raise ValueError(
            f"option scenario: {scenario.name!r} has control_interval_s = "
            f"{scenario.control_interval_s!r}, outside [{low:g}, {high:g}] s (see "
            "CONTROL_INTERVAL_RANGE_S: below 1 ms an episode needs millions of steps)"
        )
    if options.get("cutoff") is not None:
        if options["cutoff"] not in CUTOFF_KINDS:
            raise ValueError(f"option cutoff = {options['cutoff']!r} is not one of {CUTOFF_KINDS}")
        changes["cutoff"] = options["cutoff"]
    if changes:
        scenario = dataclasses.replace(scenario, **changes)
    dispersions = options.get("dispersions", True)
    if not isinstance(dispersions, bool):
        raise ValueError(f"option dispersions = {dispersions!r} must be True or False")
    noise = _number("observation_noise", options.get("observation_noise", 0.0), 0.0, 1.0)
    limit = _number(
        "pitch_limit_rad",
        options.get("pitch_limit_rad", math.pi / 2),
        0.0,
        math.pi / 2,
        low_open=True,
    )
    floor = _number(
        "altitude_floor_m",
        options.get("altitude_floor_m", DEFAULT_ALTITUDE_FLOOR_M),
        0.0,
        scenario.initial_state.altitude_m,
    )
    weights = options.get("reward_weights")
    if weights is not None and not isinstance(weights, Mapping):
        raise ValueError(f"option reward_weights = {weights!r} must be a mapping of term to weight")
    substeps = options.get("substeps", DEFAULT_SUBSTEPS)
    if (
        isinstance(substeps, bool)
        or not isinstance(substeps, numbers.Integral)
        or not 1 <= substeps <= 1000
    ):
        raise ValueError(f"option substeps = {substeps!r} must be an integer in [1, 1000]")
    substeps = int(substeps)
    return AscentConfig(
        scenario=scenario,
        dispersions=dispersions,
        observation_noise=noise,
        pitch_limit_rad=limit,
        altitude_floor_m=floor,
        reward_weights=validate_weights(weights),
        substeps=substeps,
    )
