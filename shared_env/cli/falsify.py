"""Search for the operator input and start that bring a filtered robot closest to an obstacle.

Runs :func:`shared_env.analysis.falsify.falsify` (CMA-ES or the cross-entropy method over the
input families and start kinds, evaluated on the vector env), prints one row per (family, start
kind) with the least clearance found (negative: the robot penetrated an obstacle), and writes the
worst case into the output folder: ``worst_case.json`` (a session that
``shared-env rollout --replay OUT/worst_case.json`` plays back), its figures
(``worst_case_trajectory.png`` and others) and ``falsification.json`` (the search: settings,
best value per generation, wall time).

    shared-env falsify --filter harmonic --scenario paper-room
    shared-env falsify --filter harmonic-no-robust --config '{"dt": 0.1}' --budget 20000
    shared-env falsify --filter cbf --families constant-after-entry,worst-case-bias
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import shared_env
from shared_env.analysis.falsify import (
    FAMILIES,
    METHODS,
    START_KINDS,
    FalsificationResult,
    falsify,
)
from shared_env.analysis.metrics import format_table
from shared_env.analysis.paths import argument_type, output_folder
from shared_env.cli.common import (
    CommandParser,
    filter_name,
    integer_at_least,
    out_folder,
    require,
    scenario_name,
)
from shared_env.config import overrides_from_text
from shared_env.scenarios import is_scenario_file


def parse_list(text: str, known: list[str], flag: str) -> list[str]:
    """Comma-separated names, each checked against ``known``."""
    names = [part.strip() for part in text.split(",") if part.strip()]
    for name in names:
        if name not in known:
            raise SystemExit(f"{flag}={text!r} is invalid: {name!r} is not one of {known}")
    if not names:
        raise SystemExit(f"{flag}={text!r} is invalid: name at least one of {known}")
    return names


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = CommandParser(
        prog="shared-env falsify",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--filter",
        default="harmonic",
        type=filter_name,
        help=f"one of {shared_env.list_filters()}",
    )
    parser.add_argument(
        "--scenario",
        default="paper-room",
        type=scenario_name,
        help=f"one of {sorted(shared_env.list_scenarios())}, or a .toml/.yaml/.json scenario file",
    )
    parser.add_argument("--config", default=None, help="JSON overrides or a .json/.toml/.yaml file")
    parser.add_argument(
        "--budget",
        type=integer_at_least(1),
        default=100_000,
        help="candidates evaluated in total (an episode each, none for one without a start)",
    )
    parser.add_argument("--seed", type=integer_at_least(0), default=0, help="seed of the search")
    parser.add_argument("--method", default="cma", choices=list(METHODS))
    parser.add_argument(
        "--families",
        default=",".join(FAMILIES),
        help=f"comma-separated input families from {list(FAMILIES)}",
    )
    parser.add_argument(
        "--starts",
        default=",".join(START_KINDS),
        help=f"comma-separated start kinds from {list(START_KINDS)}",
    )
    parser.add_argument("--engine", default="local", choices=["local", "ray"])
    parser.add_argument(
        "--workers", type=integer_at_least(1), default=2, help="Ray tasks per generation"
    )
    parser.add_argument(
        "--population",
        type=integer_at_least(4),
        default=None,
        help="candidates per generation (default: auto)",
    )
    parser.add_argument(
        "--horizon", type=float, default=20.0, help="longest episode in seconds (default 20)"
    )
    parser.add_argument(
        "--samples",
        type=int,
        default=None,
        help="scenario samples searched (default 8 with random obstacles, else 1)",
    )
    parser.add_argument(
        "--stop-below",
        type=float,
        default=None,
        help="end each search once its least clearance is below this (e.g. 0)",
    )
    parser.add_argument(
        "--out",
        type=argument_type(output_folder, "--out"),
        default=None,
        help="output folder (default runs/falsify/<filter>-<scenario>)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-figures", action="store_true", help="do not draw the worst case")
    return parser.parse_args(argv)


def summary_rows(result: FalsificationResult) -> list[dict]:
    """One row per (family, start kind) and a total row."""
    rows = [
        {
            "family": r.family,
            "start": r.start_kind,
            "worst_clearance": r.worst_clearance,
            "episodes": r.episodes,
            "seconds": round(r.seconds, 2),
        }
        for r in result.families
    ]
    rows.append(
        {
            "family": "all",
            "start": "",
            "worst_clearance": result.worst_clearance,
            "episodes": result.episodes,
            "seconds": round(result.wall_time, 2),
        }
    )
    return rows


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    families = parse_list(args.families, list(FAMILIES), "--families")
    starts = parse_list(args.starts, list(START_KINDS), "--starts")
    if args.method == "cma":
        require("shared-env falsify --method cma", "cma")
    overrides = overrides_from_text(args.config)
    label = Path(args.scenario).stem if is_scenario_file(args.scenario) else args.scenario
    out = out_folder(args.out, Path("runs/falsify") / f"{args.filter}-{label}")
    try:
        result = falsify(
            filter=args.filter,
            scenario=args.scenario,
            config=overrides,
            budget=args.budget,
            seed=args.seed,
            method=args.method,
            families=families,
            starts=starts,
            engine=args.engine,
            progress=not args.no_progress,
            population=args.population,
            horizon=args.horizon,
            workers=args.workers,
            samples=args.samples,
            stop_below=args.stop_below,
        )
    except ValueError as error:
        raise SystemExit(str(error)) from error
    for problem in result.guarantees.get("problems", []):
        print(f"note: the paper's guarantees do not hold: {problem}", file=sys.stderr)
    columns = ["family", "start", "worst_clearance", "episodes", "seconds"]
    print(format_table(summary_rows(result), columns))
    best = result.best
    verdict = "COLLISION" if result.collision else "no collision"
    print(
        f"\n{verdict}: least clearance {result.worst_clearance:.6g} m "
        f"({result.episodes} episodes, {result.wall_time:.1f} s, "
        f"{result.episodes_per_second:.0f} episodes/s)"
    )
    print(
        f"worst case: {best.family} {list(best.parameters)}, {best.start_kind} start "
        f"{best.start} at obstacle {best.obstacle}, seed {best.seed}"
    )
    written = result.write(out, figures=not args.no_figures)
    print("\nwrote " + ", ".join(str(p) for p in written))
    if (out / "worst_case.json").exists():
        print(f"replay: shared-env rollout --replay {out / 'worst_case.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
