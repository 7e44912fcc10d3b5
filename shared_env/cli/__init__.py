"""The ``shared-env`` command line: ``shared-env <command> [options]``.

Each command's module is imported only when it runs, and none imports torch,
stable-baselines3, pandas or matplotlib before its arguments are parsed, so ``--help`` is quick.
A command that needs an optional extra which is not installed says which one in one line
(exit status 1); a bad name or value ends with one ``error:`` line (exit status 2).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

from shared_env.cli.common import EXTRA_OF_MODULE, MissingExtra, guarantee_notes
from shared_env.config import ConfigError

PROG = "shared-env"

#: command -> (module with ``main(argv) -> int``, one line of help).
COMMANDS: dict[str, tuple[str, str]] = {
    "rollout": (
        "shared_env.cli.rollout",
        "headless episodes (or a session replay) with figures, CSV, video",
    ),
    "benchmark": (
        "shared_env.cli.benchmark",
        "filters x operators x scenarios x configurations x seeds",
    ),
    "falsify": ("shared_env.cli.falsify", "search for the input that brings the robot closest"),
    "teleop": ("shared_env.cli.teleop", "drive the robot with the arrow keys; record a session"),
    "train": ("shared_env.cli.train", "train a PPO surrogate operator (stable-baselines3)"),
    "evaluate": ("shared_env.cli.evaluate", "evaluate operators with the filter off and on"),
    "reproduce": ("shared_env.cli.reproduce", "reproduce the paper's tables and figures"),
}


def usage() -> str:
    """The top-level help text."""
    width = max(len(name) for name in COMMANDS)
    lines = [
        f"usage: {PROG} <command> [options]   ({PROG} <command> --help for a command's options)",
        "",
        "commands:",
        *(f"  {name:<{width}}  {text}" for name, (_, text) in COMMANDS.items()),
    ]
    return "\n".join(lines)


def run_command(command: str, argv: Sequence[str]) -> int:
    """Run ``command`` with ``argv``; a missing optional module ends with one line naming its
    extra instead of a traceback, and Ctrl-C (while the command's modules load, too) with one
    line and status 130, the status a shell gives a process ended by SIGINT."""
    try:
        return _run(command, argv)
    except KeyboardInterrupt:
        print(f"{PROG} {command}: interrupted", file=sys.stderr)
        return 130


def _run(command: str, argv: Sequence[str]) -> int:
    module_name = COMMANDS[command][0]
    label = f"{PROG} {command}"
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        if error.name == module_name:
            print(
                f"{label}: not available in this installation ({module_name} is missing)",
                file=sys.stderr,
            )
            return 1
        raise _missing(label, error) from None
    if not callable(getattr(module, "main", None)):
        print(
            f"{label}: not available in this installation ({module_name} has no main)",
            file=sys.stderr,
        )
        return 1
    from shared_env.sim.jit import kernel_compiled

    if not {"-h", "--help"} & set(argv) and not kernel_compiled():
        print(
            "note: the first run of this version on this machine compiles the step kernel "
            "(one to two minutes); later runs load it from the cache",
            file=sys.stderr,
        )
    try:
        with guarantee_notes():
            return int(module.main(list(argv)) or 0)
    except ModuleNotFoundError as error:
        raise _missing(label, error) from None
    except MissingExtra:
        raise
    except SystemExit as stop:
        # A command ends on a bad value with SystemExit(message): one ``error:`` line, status 2.
        if not isinstance(stop.code, str):
            raise
        print(f"{label}: error: {stop.code}", file=sys.stderr)
        return 2
    except ConfigError as error:
        # A configuration or scenario that cannot run, found after parsing (a scenario file
        # whose episodes cannot be drawn, gains that void the guarantees under
        # guarantees='raise'): its message names the field and the value. Other errors keep
        # their traceback.
        print(f"{label}: error: {error}", file=sys.stderr)
        return 2


def _missing(label: str, error: ModuleNotFoundError) -> BaseException:
    top = (error.name or "").partition(".")[0]
    if top in EXTRA_OF_MODULE:
        return MissingExtra(label, [top])
    return error


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``shared-env`` console script."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(usage())
        return 0 if args else 2
    if args[0] in ("-V", "--version"):
        from shared_env import __version__

        print(f"{PROG} {__version__}")
        return 0
    command = args[0]
    if command not in COMMANDS:
        print(
            f"{PROG}: error: unknown command {command!r}: choose from {sorted(COMMANDS)}",
            file=sys.stderr,
        )
        return 2
    return run_command(command, args[1:])


if __name__ == "__main__":
    raise SystemExit(main())
