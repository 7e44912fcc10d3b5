"""Benchmark safety filters: filters x operators x scenarios x configurations x seeds.

Writes one row per episode (episodes.parquet, episodes.csv), a summary with 95% confidence
intervals and the worst case (summary.md, summary.csv, summary.png), the safety/authority
trade-off of the filters (tradeoff.png) and the resolved configuration (config.json) into
--out. Without --out each sweep gets its own folder: runs/benchmark-PRESET for a preset as it
is, runs/benchmark-PRESET-<hash of the sweep> once options change it. Finished cells are kept
in OUT/cells, so running the same command again after an interruption only runs the cells
that are missing (and says that it reused the others).

    shared-env benchmark                     # the default preset, under a minute
    shared-env benchmark --preset smoke      # CI
    shared-env benchmark --preset stress     # dt, k_a2 around U_h/2, omega_max
    shared-env benchmark --filters harmonic,cbf --operators worst-case \\
        --axis dt=0.02,0.1 --axis robot.actuator_tau=0,0.2 --seeds 20
    shared-env benchmark --operators 'goal-seeking,delayed(inner=worst-case, tau=0.3)' \\
        --variant paper: --variant slow:dt=0.1 --variant rate-limit:robot.omega_max=1
    shared-env benchmark --engine ray        # a local Ray cluster (--address for one)

Axis, --variant and --set values are numbers, inf, true/false or strings; keys are any
configuration key (leaf names such as k_a2 or dotted ones such as robot.omega_max). Operators
are names of agents.OPERATORS, optionally with arguments ('delayed(tau=0.3)'); each is built for
its cell's configuration (dt, U_h). Ctrl-C stops the workers and keeps the finished cells.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from typing import Any

from agents import OPERATORS, make_operator
from shared_env.analysis.benchmark import PRESETS, Sweep, check_operators, run_sweep
from shared_env.analysis.paths import argument_type, output_folder
from shared_env.cli.common import (
    CommandParser,
    filter_names,
    integer_at_least,
    operator_names,
    out_folder,
    require,
    scenario_names,
    split_names,
)
from shared_env.config import EnvConfig
from shared_env.filters import list_filters
from shared_env.scenarios import SCENARIOS


def operator_factory(name: str, config: EnvConfig) -> Any:
    """The operator ``name`` (an agents.OPERATORS name or spec) built for a cell's configuration:
    it gets the cell's dt and U_h (:func:`agents.make_operator`)."""
    return make_operator(name, config=config)


def parse_value(text: str) -> Any:
    """A number, inf, true/false or a string."""
    lowered = text.strip().lower()
    if lowered in ("inf", "+inf", "infinity"):
        return float("inf")
    if lowered in ("true", "false"):
        return lowered == "true"
    try:
        return json.loads(text)
    except ValueError:
        return text.strip()


def parse_assignment(text: str, option: str) -> tuple[str, list[Any]]:
    """'key=v1,v2' -> (key, [v1, v2])."""
    key, sep, values = text.partition("=")
    if not sep or not key.strip() or not values.strip():
        raise SystemExit(f"{option} {text!r} is invalid: expected key=value[,value...]")
    return key.strip(), [parse_value(v) for v in values.split(",")]


#: Comma-separated names (commas inside parentheses belong to an operator's arguments).
split = split_names


def parse_variant(text: str) -> tuple[str, dict[str, Any]]:
    """'label:key=v,key=v' (or 'label:' for the defaults) -> (label, overrides)."""
    label, sep, body = text.partition(":")
    if not sep or not label.strip():
        raise SystemExit(f"--variant {text!r} is invalid: expected label:key=value[,key=value...]")
    overrides: dict[str, Any] = {}
    for part in (p for p in body.split(",") if p.strip()):
        key, eq, value = part.partition("=")
        if not eq or not key.strip():
            raise SystemExit(f"--variant {text!r} is invalid: {part!r} is not key=value")
        overrides[key.strip()] = parse_value(value)
    return label.strip(), overrides


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = CommandParser(
        prog="shared-env benchmark",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--preset",
        default="default",
        choices=sorted(PRESETS),
        help="starting sweep; the options below replace its parts (default: default)",
    )
    parser.add_argument(
        "--filters", type=filter_names, help=f"comma-separated, from {list_filters()}"
    )
    parser.add_argument(
        "--operators",
        type=operator_names,
        help=f"comma-separated, from {sorted(OPERATORS)}; a name may carry arguments: "
        "'delayed(inner=worst-case, tau=0.3)'",
    )
    parser.add_argument(
        "--scenarios",
        type=scenario_names,
        help=f"comma-separated, from {sorted(SCENARIOS)} or scenario files (.toml/.yaml/.json); "
        "name:start picks a named start (paper-single:Z2)",
    )
    parser.add_argument(
        "--seeds", type=integer_at_least(1), help="number of seeds (first-seed, first-seed+1, ...)"
    )
    parser.add_argument(
        "--first-seed", type=integer_at_least(0), default=0, help="first seed (default 0)"
    )
    parser.add_argument(
        "--axis",
        action="append",
        default=[],
        metavar="KEY=V1,V2",
        help="a config axis to sweep (repeatable; replaces the preset's axes)",
    )
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="LABEL:KEY=V,...",
        help="a named configuration run on its own, e.g. 'rate-limit:robot.omega_max=1' "
        "(repeatable; replaces the preset's variants; 'paper:' for the defaults)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=V",
        help="a config override for every cell (repeatable; added to the preset's)",
    )
    parser.add_argument("--engine", default="local", choices=("local", "ray"))
    parser.add_argument(
        "--workers",
        type=integer_at_least(1),
        default=None,
        help="processes or Ray CPUs (default: 2 or fewer)",
    )
    parser.add_argument("--address", default=None, help="address of a running Ray cluster")
    parser.add_argument(
        "--out",
        default=None,
        type=argument_type(output_folder, "--out"),
        help="output folder (default: runs/benchmark-PRESET, with a hash of the sweep when the "
        "options change the preset)",
    )
    parser.add_argument(
        "--fresh", action="store_true", help="run every cell again instead of resuming"
    )
    parser.add_argument(
        "--falsify",
        type=int,
        default=None,
        metavar="BUDGET",
        help="also falsify every (filter, scenario, configuration) with BUDGET episodes each and "
        "add falsified_worst_clearance and counterexample to the summary",
    )
    parser.add_argument(
        "--falsify-seed", type=int, default=0, help="seed of the falsification (default 0)"
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return parser.parse_args(argv)


def build_sweep(args: argparse.Namespace) -> Sweep:
    """The preset with the command line's replacements."""
    preset = PRESETS[args.preset]
    data = preset.to_dict()
    base = dict(preset.base)
    for text in args.set:
        key, values = parse_assignment(text, "--set")
        if len(values) != 1:
            raise SystemExit(f"--set {text!r} is invalid: one value only (use --axis to sweep)")
        base[key] = values[0]
    axes = dict(preset.axes)
    if args.axis:
        axes = dict(parse_assignment(text, "--axis") for text in args.axis)
    variants = {label: dict(overrides) for label, overrides in preset.variants}
    if args.variant:
        variants = dict(parse_variant(text) for text in args.variant)
    seeds = list(preset.seeds)
    if args.seeds is not None:
        seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    elif args.first_seed:
        seeds = [s + args.first_seed for s in seeds]
    return Sweep.build(
        filters=split(args.filters) or data["filters"],
        operators=split(args.operators) or data["operators"],
        scenarios=split(args.scenarios) or data["scenarios"],
        seeds=seeds,
        axes=axes,
        base=base,
        name=args.preset,
        variants=variants,
    )


def default_out(sweep: Sweep, preset: str) -> str:
    """The folder of a sweep run without --out: ``runs/benchmark-PRESET`` for the preset as it
    is, else ``runs/benchmark-PRESET-<first 8 hex digits of the SHA-256 of the sweep>``, so a
    changed sweep never writes over another's summary and the same command resumes its own."""
    data = sweep.to_dict()
    if data == PRESETS[preset].to_dict():
        return f"runs/benchmark-{preset}"
    digest = hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()
    return f"runs/benchmark-{preset}-{digest[:8]}"


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    needed = ["pandas", "pyarrow", "matplotlib"] + ([] if args.no_progress else ["tqdm"])
    require("shared-env benchmark", *needed)
    try:
        sweep = build_sweep(args)
        # run_sweep checks them too; here a refused value is one error: line before the run.
        check_operators(sweep, operator_factory)
    except ValueError as error:
        raise SystemExit(str(error)) from error
    out = str(out_folder(args.out, default_out(sweep, args.preset)))
    if args.falsify is not None and args.falsify < 1:
        raise SystemExit(f"--falsify={args.falsify} is invalid: give a budget >= 1 (episodes)")
    if args.falsify_seed < 0:
        raise SystemExit(f"--falsify-seed={args.falsify_seed} is invalid: must be >= 0")
    print(
        f"{sweep.name}: {len(sweep.cells())} cells x {len(sweep.seeds)} seeds = "
        f"{sweep.n_episodes} episodes -> {out}",
        file=sys.stderr,
    )
    try:
        result = run_sweep(
            sweep,
            out,
            operator_factory,
            engine=args.engine,
            workers=args.workers,
            address=args.address,
            resume=not args.fresh,
            progress=not args.no_progress,
            falsify_budget=args.falsify,
            falsify_seed=args.falsify_seed,
        )
    except KeyboardInterrupt:
        print(f"interrupted; the finished cells are kept in {out}/cells", file=sys.stderr)
        return 130
    print(result.files["summary_md"].read_text())
    invalid = f" ({len(result.invalid)} invalid cell files run again)" if result.invalid else ""
    print(
        f"ran {len(result.ran)} cells, reused {len(result.reused)}{invalid}; wrote "
        + ", ".join(str(p) for p in result.files.values())
    )
    if args.engine == "ray" and not result.ran:
        print(
            f"engine ray: every cell was reused from {out}/cells, so Ray was not started "
            "(--fresh runs them again)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
