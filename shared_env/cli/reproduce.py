"""Reproduce the experiments of Sec. 4 of the paper: Tables I-III and Figs. 7-16.

Runs every experiment (:mod:`shared_env.analysis.reproduction`) and writes ``OUT/reproduction.md``
(per table the paper's R_m, ours with the default model and with the ``paper-robot`` choice,
their difference, a yes/no row for each trend the paper states, the evidence for the
differences) and its figures in ``OUT/reproduction/``. Every episode is seeded, so the report is
the same on every run. ``--search`` instead re-runs the search for the ``paper-robot`` setting
and writes every evaluation to ``OUT/reproduction/paper_robot_search.csv``.

    shared-env reproduce                      # into runs/reproduce
    shared-env reproduce --out DIR            # DIR/reproduction.md and DIR/reproduction/*.png
    shared-env reproduce --search             # the paper-robot search
"""

from __future__ import annotations

import argparse
from pathlib import Path

from shared_env.analysis.paths import argument_type, output_folder
from shared_env.cli.common import CommandParser, integer_at_least, require

#: Where the report goes unless ``--out`` says otherwise.
DEFAULT_OUT = Path("runs/reproduce")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = CommandParser(
        prog="shared-env reproduce",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--out",
        type=argument_type(output_folder, "--out"),
        default=str(DEFAULT_OUT),
        help=f"folder of reproduction.md (default {DEFAULT_OUT}; docs/ for "
        "scripts/reproduce_paper.py)",
    )
    parser.add_argument("--search", action="store_true", help="search the paper-robot setting")
    parser.add_argument(
        "--samples", type=integer_at_least(1), default=24, help="random points of the search"
    )
    parser.add_argument(
        "--iterations", type=integer_at_least(1), default=30, help="Nelder-Mead evaluations"
    )
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    require("shared-env reproduce", "matplotlib", "scipy")
    from shared_env.analysis import reproduction

    out = Path(args.out)
    if args.search:
        best, history = reproduction.search_paper_robot(args.samples, args.iterations)
        path = reproduction.write_search(history, out / "reproduction")
        print(f"best: {best.describe()}\nevaluations written to {path}")
        return 0
    path = reproduction.write_report(out)
    print(f"report written to {path}")
    return 0
