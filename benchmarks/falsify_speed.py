"""Episodes per second of the falsifier (shared_env.analysis.falsify) at a given budget.

    python benchmarks/falsify_speed.py                   # 10^5 candidates, harmonic, paper-room
    python benchmarks/falsify_speed.py --budget 103000   # 10^5 episodes here (paper-room)
    python benchmarks/falsify_speed.py --budget 20000 --method cem --filter cbf

Prints the wall time, the process CPU time and episodes per second by both (on a shared machine
the CPU figure is the one to compare), after a short warm-up that loads the compiled kernel.
"""

from __future__ import annotations

import argparse
import time
import warnings

import shared_env
from shared_env.analysis.falsify import falsify
from shared_env.analysis.machine import machine_line


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--filter", default="harmonic")
    parser.add_argument("--scenario", default="paper-room")
    parser.add_argument("--budget", type=int, default=100_000)
    parser.add_argument("--method", default="cma", choices=["cma", "cem"])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    warnings.simplefilter("ignore", shared_env.GuaranteeWarning)
    falsify(args.filter, scenario=args.scenario, budget=256, progress=False)
    cpu, wall = time.process_time(), time.perf_counter()
    result = falsify(
        args.filter,
        scenario=args.scenario,
        budget=args.budget,
        method=args.method,
        seed=args.seed,
        progress=False,
    )
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    print(f"machine: {machine_line()}")
    print(
        f"{args.filter} on {args.scenario}, {args.method}: {result.episodes} episodes "
        f"({result.evaluations} candidates) in {wall:.1f} s wall, {cpu:.1f} s CPU: "
        f"{result.episodes / wall:.0f} episodes/s wall, {result.episodes / cpu:.0f} per CPU "
        f"second; worst clearance {result.worst_clearance:.4g} m"
    )


if __name__ == "__main__":
    main()
