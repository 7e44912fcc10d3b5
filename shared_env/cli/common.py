"""What the commands share: checks of names given on the command line, and of installed extras.

Each check is an argparse ``type=``, so a bad name ends the command with one ``error:`` line
naming the option, the value and the known names (exit status 2, :class:`CommandParser`),
before anything is computed.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import math
import sys
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import NoReturn

#: The optional extra that provides each module a command may need.
EXTRA_OF_MODULE = {
    "pandas": "bench",
    "pyarrow": "bench",
    "tqdm": "bench",
    "matplotlib": "figures",
    "imageio": "figures",
    "imageio_ffmpeg": "figures",
    "moviepy": "video",
    "cma": "falsify",
    "ray": "ray",
    "stable_baselines3": "rl",
    "torch": "rl",
    "rl_zoo3": "zoo",
    "scipy": "reproduce",
}


class MissingExtra(SystemExit):
    """A command needs modules of an optional extra that is not installed (exit status 1)."""

    def __init__(self, command: str, modules: list[str]) -> None:
        extras = sorted({EXTRA_OF_MODULE.get(m, "dev") for m in modules})
        spec = ",".join(extras)
        super().__init__(
            f"{command} needs {', '.join(modules)}, which is not installed: "
            f"install shared_env[{spec}] (pip install 'shared_env[{spec}]')"
        )
        self.modules = modules
        self.extras = extras


def missing_modules(*modules: str) -> list[str]:
    """The top-level modules among ``modules`` that cannot be imported."""
    return [m for m in modules if importlib.util.find_spec(m) is None]


def require(command: str, *modules: str) -> None:
    """Raise :class:`MissingExtra` (one line naming the extra) unless every module is there."""
    missing = missing_modules(*modules)
    if missing:
        raise MissingExtra(command, missing)


@contextlib.contextmanager
def guarantee_notes() -> Iterator[None]:
    """Within the block, a shown :class:`shared_env.GuaranteeWarning` is one line on stderr,
    ``note: MESSAGE``, once per distinct message (a command builds many envs with the same
    gains); other warnings are shown as usual. A ``warnings.catch_warnings(record=True)`` block
    (or ``pytest.warns``) opened inside still records them."""
    original = warnings.showwarning
    noted: set[str] = set()

    def show(message, category, filename, lineno, file=None, line=None):  # noqa: ANN001
        from shared_env.model.theory import GuaranteeWarning

        if isinstance(category, type) and issubclass(category, GuaranteeWarning):
            text = str(message)
            if text not in noted:
                noted.add(text)
                print(f"note: {text}", file=sys.stderr)
            return
        original(message, category, filename, lineno, file, line)

    warnings.showwarning = show
    try:
        yield
    finally:
        warnings.showwarning = original


def _type_error(message: str) -> argparse.ArgumentTypeError:
    return argparse.ArgumentTypeError(message)


def filter_name(value: str) -> str:
    """argparse type: a registered filter's name."""
    from shared_env.filters import list_filters

    if value not in list_filters():
        raise _type_error(f"filter {value!r} is unknown: choose from {list_filters()}")
    return value


def filter_names(value: str) -> str:
    """argparse type: comma-separated registered filter names."""
    for name in (part.strip() for part in value.split(",")):
        if name:
            filter_name(name)
    return value


def scenario_name(value: str) -> str:
    """argparse type: a built-in scenario's name (``name:start`` allowed where noted), or a
    scenario file that loads."""
    from shared_env.scenarios import SCENARIOS, Scenario, is_scenario_file

    if is_scenario_file(value):
        try:
            Scenario.from_file(value)
        except ValueError as error:
            raise _type_error(str(error)) from None
        return value
    if value.partition(":")[0] not in SCENARIOS:
        raise _type_error(
            f"scenario {value!r} is unknown: choose from {sorted(SCENARIOS)} or give a scenario "
            "file (.toml, .yaml, .json)"
        )
    return value


def scenario_names(value: str) -> str:
    """argparse type: comma-separated scenario names or files."""
    for name in (part.strip() for part in value.split(",")):
        if name:
            scenario_name(name)
    return value


def operator_name(value: str) -> str:
    """argparse type: an operator name of ``agents.OPERATORS``, optionally with arguments
    (``delayed(tau=0.3)``)."""
    from agents import OPERATORS, check_operator_spec, parse_operator_spec

    try:
        base, _ = parse_operator_spec(value)
    except ValueError as error:
        raise _type_error(str(error)) from None
    if base not in OPERATORS:
        raise _type_error(f"operator {base!r} is unknown: choose from {sorted(OPERATORS)}")
    try:
        check_operator_spec(value)
    except ValueError as error:
        raise _type_error(str(error)) from None
    return value


def split_names(text: str | None) -> list[str] | None:
    """Comma-separated names; commas inside parentheses belong to an operator's arguments."""
    if text is None:
        return None
    parts, depth, current = [], 0, ""
    for char in text:
        depth += {"(": 1, ")": -1}.get(char, 0)
        if char == "," and depth == 0:
            parts.append(current)
            current = ""
        else:
            current += char
    return [p.strip() for p in [*parts, current] if p.strip()]


def operator_names(value: str) -> str:
    """argparse type: comma-separated operator specs."""
    for part in split_names(value) or []:
        operator_name(part)
    return value


def integer_at_least(minimum: int) -> Callable[[str], int]:
    """An argparse ``type=`` for an integer >= ``minimum`` (a count, a seed, a number of
    workers): anything else is one ``error:`` line naming the value."""

    def convert(value: str) -> int:
        try:
            number = int(value)
        except ValueError:
            raise _type_error(f"{value!r} is invalid: expected an integer >= {minimum}") from None
        if number < minimum:
            raise _type_error(f"{value!r} is invalid: expected an integer >= {minimum}")
        return number

    convert.__name__ = f"integer_at_least_{minimum}"
    return convert


def model_file(value: str) -> str:
    """argparse type: an existing stable-baselines3 model file (.zip)."""
    path = Path(value)
    if path.suffix.lower() != ".zip" or not path.is_file():
        raise _type_error(f"model {value!r} is invalid: no such .zip file")
    return value


def positive_seconds(value: str) -> float:
    """argparse type: a finite number of seconds > 0."""
    try:
        seconds = float(value)
    except ValueError:
        raise _type_error(f"{value!r} is invalid: expected a number of seconds") from None
    if not math.isfinite(seconds) or seconds <= 0:
        raise _type_error(f"{value!r} is invalid: must be finite and > 0 seconds")
    return seconds


class CommandParser(argparse.ArgumentParser):
    """argparse's parser, whose errors are one line: ``PROG: error: MESSAGE`` (exit status 2),
    without the usage block (``--help`` shows it)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (--help lists the options)\n")


def out_folder(given: str | Path | None, default: str | Path) -> Path:
    """The ``--out`` of a command: the one given (argparse has checked it), or ``default``,
    checked here as argparse checks a given one; a default that cannot be written (a read-only
    working folder) ends the command with one line naming it."""
    if given is not None:
        return Path(given)
    from shared_env.analysis.paths import output_folder

    try:
        return output_folder(default, "--out")
    except ValueError as error:
        raise SystemExit(f"{error} (the default; choose a folder with --out)") from None
