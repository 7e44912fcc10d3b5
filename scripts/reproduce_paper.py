"""`shared-env reproduce` as a script (the command lives in shared_env/cli/reproduce.py), writing
into the repository's docs/ unless ``--out`` is given.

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

import sys
from pathlib import Path

from shared_env.cli import run_command

DOCS = Path(__file__).resolve().parents[1] / "docs"


def main(argv: list[str] | None = None) -> int:
    """``shared-env reproduce`` with ``--out`` defaulting to the repository's docs/."""
    args = list(sys.argv[1:] if argv is None else argv)
    given = any(a == "--out" or a.startswith("--out=") for a in args)
    return run_command("reproduce", args if given else ["--out", str(DOCS), *args])


if __name__ == "__main__":
    raise SystemExit(main())
