"""Wall time of a filter benchmark sweep (``shared-env benchmark``), beside CartPole-v1.

    python benchmarks/sweep_speed.py                      # the default preset on 2 workers
    python benchmarks/sweep_speed.py --single --repeats 2 # also one single env per episode
    python benchmarks/sweep_speed.py --preset smoke --workers 1

Runs the preset into a temporary folder (never resumed), with the summary and figures, as the
command does: each cell's seeds stepped as one vector env where the operator batches exactly
(``shared_env.analysis.benchmark.cell_episodes``). ``--single`` also runs it with every episode
in a single env of its own (how a cell ran before batching), alternating with the default, and
checks that both give the same rows. Prints the wall time, the CPU time of this process and its
workers, episodes per second, and CartPole-v1's steps per second measured before each run on
this machine (the neighbour: compare runs by their ratio to it, not by seconds).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym

import shared_env
from shared_env.analysis.benchmark import PRESETS, deterministic_columns, run_sweep
from shared_env.analysis.machine import machine_line
from shared_env.cli.benchmark import operator_factory


class OneEpisodeAtATime:
    """The named operator behind ``act`` and ``reset`` only: the benchmark cannot tell that it
    batches, so it runs each seed in a single env."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner

    def reset(self, seed: int | None = None) -> None:
        self.inner.reset(seed)

    def act(self, obs: Any, info: Any = None) -> Any:
        return self.inner.act(obs, info)


def single_env_factory(name: str, config: Any) -> OneEpisodeAtATime:
    """``operator_factory``'s operator, stepped one episode at a time."""
    return OneEpisodeAtATime(operator_factory(name, config))


def cartpole_rate(seconds: float = 1.0) -> float:
    """CartPole-v1 steps per wall-clock second (random actions, resets inside the timing)."""
    env = gym.make("CartPole-v1")
    env.reset(seed=0)
    env.action_space.seed(0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(200):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
        steps += 200
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def timed_sweep(preset: str, factory: Any, workers: int) -> dict[str, Any]:
    """One run of the preset into a fresh temporary folder: times and the rows."""
    sweep = PRESETS[preset]
    with tempfile.TemporaryDirectory() as folder:
        before = os.times()
        wall = time.perf_counter()
        result = run_sweep(
            sweep, Path(folder), factory, workers=workers, resume=False, progress=False
        )
        wall = time.perf_counter() - wall
        after = os.times()
    cpu = sum(after[:4]) - sum(before[:4])
    return {
        "wall": wall,
        "cpu": cpu,
        "episodes": len(result.rows),
        "steps": int(sum(row["steps"] for row in result.rows)),
        "rows": json.dumps(deterministic_columns(result.rows), sort_keys=True),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--preset", default="default", choices=sorted(PRESETS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument(
        "--single", action="store_true", help="also run every episode in its own single env"
    )
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore", shared_env.GuaranteeWarning)
    ways = {"batched": operator_factory}
    if args.single:
        ways["single env per episode"] = single_env_factory
    # Load the compiled kernel (and compile it on a fresh machine) outside the timing.
    run_sweep(
        PRESETS["smoke"],
        Path(tempfile.mkdtemp()),
        operator_factory,
        workers=args.workers,
        resume=False,
        progress=False,
        report=False,
    )
    rows_seen: dict[str, str] = {}
    print(f"machine: {machine_line()}")
    print(f"preset {args.preset!r}, {args.workers} workers")
    for repeat in range(args.repeats):
        for label, factory in ways.items():
            cartpole = cartpole_rate()
            run = timed_sweep(args.preset, factory, args.workers)
            rows_seen[label] = run["rows"]
            print(
                f"  {repeat + 1}. {label:24s} {run['episodes']} episodes, {run['steps']} env-steps "
                f"in {run['wall']:.1f} s wall, {run['cpu']:.1f} s CPU: "
                f"{run['episodes'] / run['wall']:.0f} episodes/s; "
                f"CartPole-v1 before it {cartpole / 1e3:.0f}k steps/s"
            )
    if len(rows_seen) == 2:
        same = len(set(rows_seen.values())) == 1
        print(f"same rows both ways (timing columns aside): {'yes' if same else 'NO'}")


if __name__ == "__main__":
    main()
