"""Scenario files: a :class:`~shared_env.scenarios.Scenario` as TOML, YAML or JSON.

A file holds the scenario's fields at its top level. In TOML::

    name = "my-room"
    description = "two pillars"
    bounds = [0.0, 5.5, 0.0, 5.5]          # x_min, x_max, y_min, y_max (m)
    start = [0.8, 0.8, 0.0]                # x, y, theta; leave out to sample one in M_s
    target = [4.7, 4.7]                    # leave out to sample one
    random_obstacles = 0                   # extra obstacles sampled per episode
    radius_range = [0.2, 0.5]              # and the other sampling settings

    [[obstacles]]
    x = 2.0
    y = 2.0
    r_o = 0.37
    r_d = 0.9
    r_h = 1.1

    [named_starts]
    Z1 = [0.785, 0.925, -0.2569]

``named_starts`` may also be a list of ``[name, [x, y, theta]]`` pairs (as
:meth:`Scenario.to_dict` gives them). The built-in scenarios are written in this format in the
repository's ``scenarios/`` folder (``python -m shared_env.scenario_files scenarios`` writes
them again).
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from shared_env.analysis.io import atomic_write_text
from shared_env.config import ScenarioError
from shared_env.scenarios import SCENARIO_FILE_SUFFIXES as SUFFIXES


def _suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ScenarioError(
            f"scenario file {str(path)!r} is invalid: use {', '.join(SUFFIXES)} as its suffix"
        )
    return suffix


def _toml_loads(text: str) -> Any:
    """TOML text as data (tomllib, or tomli before Python 3.11)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    return tomllib.loads(text)


def read_scenario_file(path: str | Path) -> dict[str, Any]:
    """The mapping of fields in a scenario file; ValueError naming the file if it cannot be read.

    A ``named_starts`` table becomes the list of (name, pose) pairs of :meth:`Scenario.to_dict`.
    """
    path = Path(path)
    suffix = _suffix(path)
    if not path.is_file():
        raise ScenarioError(f"scenario file {str(path)!r} is invalid: no such file")
    import yaml

    try:
        text = path.read_text()
        if suffix == ".toml":
            data = _toml_loads(text)
        elif suffix == ".json":
            data = json.loads(text)
        else:
            data = yaml.safe_load(text)
    except (OSError, UnicodeDecodeError, ValueError, yaml.YAMLError) as error:
        raise ScenarioError(f"scenario file {str(path)!r} is unreadable: {error}") from error
    if not isinstance(data, Mapping):
        raise ScenarioError(
            f"scenario file {str(path)!r} is invalid: its top level is a "
            f"{type(data).__name__}, expected a table of the scenario's fields"
        )
    data = dict(data)
    named = data.get("named_starts")
    if isinstance(named, Mapping):
        data["named_starts"] = [[str(key), value] for key, value in named.items()]
    return data


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(item) for item in value) + "]"
    raise ScenarioError(f"value {value!r} cannot be written to a scenario file")


def _toml_key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() else json.dumps(key)


def scenario_toml(data: Mapping[str, Any]) -> str:
    """The TOML text of a scenario's field mapping (:meth:`Scenario.to_dict`); None is left out."""
    lines = []
    for key, value in data.items():
        if key in ("obstacles", "named_starts") or value is None:
            continue
        lines.append(f"{key} = {_toml_value(value)}")
    for obstacle in data.get("obstacles", ()):
        lines += ["", "[[obstacles]]"]
        lines += [f"{key} = {_toml_value(value)}" for key, value in obstacle.items()]
    named = data.get("named_starts", ())
    if named:
        lines += ["", "[named_starts]"]
        lines += [f"{_toml_key(name)} = {_toml_value(pose)}" for name, pose in named]
    return "\n".join(lines) + "\n"


def _plain(value: Any) -> Any:
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    if isinstance(value, Mapping):
        return {key: _plain(item) for key, item in value.items()}
    return value


def write_scenario_file(data: Mapping[str, Any], path: str | Path) -> Path:
    """Write a scenario's field mapping to ``path`` (format by suffix), atomically."""
    path = Path(path)
    suffix = _suffix(path)
    if suffix == ".toml":
        text = scenario_toml(data)
    elif suffix == ".json":
        text = json.dumps(_plain(data), indent=2) + "\n"
    else:
        import yaml

        text = yaml.safe_dump(_plain(data), sort_keys=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, text)
    return path


def write_builtin_scenarios(folder: str | Path) -> list[Path]:
    """Write every built-in scenario as ``<folder>/<name>.toml``."""
    from shared_env.scenarios import SCENARIOS

    return [SCENARIOS[name]().to_file(Path(folder) / f"{name}.toml") for name in SCENARIOS]


if __name__ == "__main__":
    for written in write_builtin_scenarios(sys.argv[1] if len(sys.argv) > 1 else "scenarios"):
        print(written)
