"""Reproduce the experiments of Sec. 4 of the paper: Tables I-III and Figs. 7-16.

    python scripts/reproduce_paper.py             # writes docs/reproduction.md and its figures
    python scripts/reproduce_paper.py --out DIR   # the same into DIR (DIR/reproduction.md)
    python scripts/reproduce_paper.py --search    # re-runs the search for the paper-robot choice

The report holds, per table, the paper's R_m, ours with the default model and with the
``paper-robot`` choice, their difference, a yes/no row for each trend the paper states, the
evidence for the differences and the figures beside the paper's figure numbers. Every episode
is seeded, so the report is the same on every run. ``--search`` writes every evaluation of the
search to ``<out>/reproduction/paper_robot_search.csv`` and prints the best setting, which is
then entered as ``PAPER_ROBOT_SETTING`` / ``ROBOT_PROFILES["paper-robot"]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from shared_env.analysis import reproduction

DOCS = Path(__file__).resolve().parents[1] / "docs"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DOCS, help="folder of reproduction.md")
    parser.add_argument("--search", action="store_true", help="search the paper-robot setting")
    parser.add_argument("--samples", type=int, default=24, help="random points of the search")
    parser.add_argument("--iterations", type=int, default=30, help="Nelder-Mead evaluations")
    args = parser.parse_args(argv)
    if args.search:
        best, history = reproduction.search_paper_robot(args.samples, args.iterations)
        path = reproduction.write_search(history, args.out / "reproduction")
        print(f"best: {best.describe()}\nevaluations written to {path}")
        return 0
    path = reproduction.write_report(args.out)
    print(f"report written to {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
