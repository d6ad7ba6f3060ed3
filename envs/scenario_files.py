"""Scenario files: the fields of a :class:`~ascent_gym.envs.scenarios.Scenario` as TOML or JSON.

A file holds exactly the fields of the dataclasses, nested as tables (``[body]``,
``[vehicle]``, ``[vehicle.engine]``, ``[initial_state]``, ``[target]``), in SI units with the unit
in each key. Every field is required and no other is allowed, so a typo is an error that names
the key rather than a silently ignored setting. ``ascent scenarios --export NAME`` prints a preset
in this form; the printed file loads back to an equal Scenario.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
import typing
from pathlib import Path
from typing import Any

from ascent_gym.envs.scenarios import Scenario

FORMATS = ("toml", "json")


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """Nested plain-data form of ``scenario`` (dataclasses become dicts)."""
    return dataclasses.asdict(scenario)


def _build(cls: type, data: Any, path: str) -> Any:
    if not isinstance(data, dict):
        raise ValueError(f"scenario field {path or '<root>'!r} must be a table, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        where = f" in {path!r}" if path else ""
        raise ValueError(f"unknown scenario field(s){where}: {unknown}; allowed: {names}")
    missing = [n for n in names if n not in data]
    if missing:
        full = [f"{path}.{n}" if path else n for n in missing]
        raise ValueError(f"missing scenario field(s): {full}")
    kwargs = {}
    for name in names:
        sub = f"{path}.{name}" if path else name
        hint = hints[name]
        value = data[name]
        if dataclasses.is_dataclass(hint):
            kwargs[name] = _build(hint, value, sub)
        elif typing.get_origin(hint) is tuple:
            kwargs[name] = _table_of_numbers(value, sub)
        elif hint is float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"scenario field {sub!r} must be a number, got {value!r}")
            kwargs[name] = float(value)
        else:
            kwargs[name] = value
    try:
        return cls(**kwargs)
    except ValueError as err:
        raise ValueError(f"scenario field {path or '<root>'!r}: {err}") from None


def _table_of_numbers(value: Any, path: str) -> tuple[tuple[float, ...], ...]:
    if not isinstance(value, list | tuple) or not all(isinstance(r, list | tuple) for r in value):
        raise ValueError(f"scenario field {path!r} must be a table (list of rows), got {value!r}")
    rows = []
    for row in value:
        if not all(isinstance(x, int | float) and not isinstance(x, bool) for x in row):
            raise ValueError(f"scenario field {path!r} must hold numbers only, got row {row!r}")
        rows.append(tuple(float(x) for x in row))
    return tuple(rows)


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Build a Scenario from its nested plain-data form, strictly.

    Raises
    ------
    ValueError
        On a missing or unknown field (named with its dotted path) or an invalid value.
    """
    return _build(Scenario, data, "")


def _toml_value(value: Any) -> str:
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, bool | int):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def _toml_table(data: dict[str, Any], prefix: str, lines: list[str]) -> None:
    scalars = {k: v for k, v in data.items() if not isinstance(v, dict)}
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    if prefix:
        lines.append("")
        lines.append(f"[{prefix}]")
    lines.extend(f"{k} = {_toml_value(v)}" for k, v in scalars.items())
    for key, sub in tables.items():
        _toml_table(sub, f"{prefix}.{key}" if prefix else key, lines)


def dumps_scenario(scenario: Scenario, fmt: str = "toml") -> str:
    """Serialize ``scenario`` as a TOML or JSON document.

    Floats are written with ``repr``, which round-trips exactly.
    """
    data = scenario_to_dict(scenario)
    if fmt == "json":
        return json.dumps(data, indent=2) + "\n"
    if fmt == "toml":
        lines = [f"# ascent-gym scenario {scenario.name!r}; SI units, angles in radians"]
        _toml_table(data, "", lines)
        return "\n".join(lines) + "\n"
    raise ValueError(f"unknown scenario format {fmt!r}; choose one of {FORMATS}")


def loads_scenario(text: str, fmt: str) -> Scenario:
    """Parse a TOML or JSON document into a Scenario (strict, see :func:`scenario_from_dict`)."""
    if fmt == "toml":
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise ValueError(f"scenario file is not valid TOML: {err}") from None
    elif fmt == "json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise ValueError(f"scenario file is not valid JSON: {err}") from None
    else:
        raise ValueError(f"unknown scenario format {fmt!r}; choose one of {FORMATS}")
    return scenario_from_dict(data)


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario from a ``.toml`` or ``.json`` file.

    Raises
    ------
    ValueError
        If the extension is neither, the file cannot be read or parsed, or a field is wrong.
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ValueError(f"scenario file {str(path)!r} must end in .toml or .json")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ValueError(f"cannot read scenario file {str(path)!r}: {err.strerror}") from None
    try:
        return loads_scenario(text, fmt)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def resolve_scenario(scenario: Scenario | str | Path) -> Scenario:
    """Accept a Scenario, a preset name or a path to a scenario file."""
    from ascent_gym.envs.scenarios import SCENARIOS, scenario_from_name

    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str) and scenario in SCENARIOS:
        return SCENARIOS[scenario]
    if isinstance(scenario, str | Path) and Path(scenario).suffix.lower() in (".toml", ".json"):
        return load_scenario(scenario)
    if isinstance(scenario, str):
        return scenario_from_name(scenario)
    raise ValueError(f"scenario must be a Scenario, a preset name or a file path, got {scenario!r}")
