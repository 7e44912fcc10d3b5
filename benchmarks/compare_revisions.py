"""step_speed.py for an older revision and the current tree, alternately, in one run.

    python benchmarks/compare_revisions.py be958f2
    python benchmarks/compare_revisions.py be958f2 --rounds 2 -- --filters harmonic --quick

The revision is checked out into a temporary git worktree (removed afterwards). Each round runs
this tree's ``benchmarks/step_speed.py`` twice in fresh processes, first importing the old
tree's ``shared_env`` (through ``PYTHONPATH``), then the current one; arguments after ``--`` go
to step_speed.py. Both tables are printed as measured, then per row the old and new rates (the
best over the rounds), new/old, and the ratio to each neighbour for both: the neighbours are
measured in the same processes, so a change of the ratio is a change of the code, not of the
machine's load. The first run of each tree compiles its kernel (cached afterwards), so the
first round starts with an untimed ``--quick`` warm-up of each.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STEP_SPEED = ROOT / "benchmarks" / "step_speed.py"


def run_step_speed(tree: Path, arguments: list[str], out: Path) -> dict:
    """step_speed.py with ``tree``'s shared_env; its tables (printed and returned)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    command = [sys.executable, str(STEP_SPEED), *arguments, "--json", str(out)]
    subprocess.run(command, env=env, check=True, cwd=tree)
    return json.loads(out.read_text())


def merge(tables: list[dict]) -> dict[str, dict]:
    """Best rate per row and env over the rounds: {measurement: {"ours": r, name: r}}."""
    merged: dict[str, dict] = {}
    for table in tables:
        for row in table.get("table", []):
            entry = merged.setdefault(row["measurement"], {})
            for name, rate in [("ours", row["ours"]), *row["neighbours"].items()]:
                entry[name] = max(entry.get(name, 0.0), rate[0])
    return merged


def print_comparison(revision: str, old: dict[str, dict], new: dict[str, dict]) -> None:
    print(f"\nenv-steps/s, {revision} (old) vs the current tree (new), best of the rounds")
    header = f"{'measurement':<40}{'old':>12}{'new':>12}{'new/old':>9}"
    print(header + "   ratio to neighbour old -> new")
    for name, entry in new.items():
        if name not in old:
            print(f"{name:<40}{'-':>12}{entry['ours']:>12,.0f}")
            continue
        before = old[name]
        ratios = []
        for neighbour in entry:
            if neighbour != "ours" and neighbour in before:
                ratios.append(
                    f"{neighbour} {before['ours'] / before[neighbour]:.2f}x -> "
                    f"{entry['ours'] / entry[neighbour]:.2f}x"
                )
        gain = entry["ours"] / before["ours"]
        figures = f"{before['ours']:>12,.0f}{entry['ours']:>12,.0f}{gain:>8.2f}x"
        print(f"{name:<40}{figures}   " + "; ".join(ratios))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        usage="%(prog)s [-h] [--rounds ROUNDS] revision [-- step_speed.py arguments]",
    )
    parser.add_argument("revision", help="git revision to compare against (e.g. be958f2)")
    parser.add_argument("--rounds", type=int, default=2, help="old/new alternations")
    argv = sys.argv[1:] if argv is None else list(argv)
    split = argv.index("--") if "--" in argv else len(argv)
    args = parser.parse_args(argv[:split])
    passed = argv[split + 1 :]
    # A terminated run still removes its worktree (the finally block below).
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))

    with tempfile.TemporaryDirectory(prefix="shared_env_rev_") as scratch_dir:
        scratch = Path(scratch_dir)
        old_tree = scratch / "tree"
        subprocess.run(
            ["git", "worktree", "add", "--detach", str(old_tree), args.revision],
            cwd=ROOT,
            check=True,
            stdout=subprocess.DEVNULL,
        )
        try:
            trees = {"old": old_tree, "new": ROOT}
            for label, tree in trees.items():
                print(f"warm-up (compiles the kernel if needed): {label}", flush=True)
                warm = ["--quick", "--filters", "harmonic", "--sizes", "1", "1024"]
                run_step_speed(tree, [*warm, "--threading-sizes"], scratch / "warm.json")
            tables: dict[str, list[dict]] = {"old": [], "new": []}
            for round_index in range(args.rounds):
                for label, tree in trees.items():
                    print(f"\n--- round {round_index + 1}: {label} ({tree}) ---", flush=True)
                    out = scratch / f"{label}{round_index}.json"
                    tables[label].append(run_step_speed(tree, passed, out))
        finally:
            subprocess.run(
                ["git", "worktree", "remove", "--force", str(old_tree)], cwd=ROOT, check=False
            )
    print_comparison(args.revision, merge(tables["old"]), merge(tables["new"]))


if __name__ == "__main__":
    main()
