"""Env-steps per second of SharedControl-v1 beside CartPole, measured in the same run.

    python benchmarks/step_speed.py                 # filters harmonic, none, cbf; N = 1 .. 8192
    python benchmarks/step_speed.py --quick         # shorter windows, one repeat
    python benchmarks/step_speed.py --busy          # also with a competing CPU-bound process
    python benchmarks/step_speed.py --json out.json # the table as JSON too

For each filter: the single env through ``gymnasium.make`` (with its wrappers) beside
CartPole-v1, and the vector env (``gymnasium.make_vec(..., vectorization_mode=
"vector_entry_point")``, default threading) beside gymnasium's CartPoleVectorEnv and, when the
``envpool`` package is importable, EnvPool's C++ CartPole-v1 (gymnasium API, as many threads as
usable cores). Each row measures the envs back to back, ``--repeats`` times, and keeps the best
of each: these machines are shared and noisy, so the ratio beside the neighbour is the figure to
read. Two rate columns: env-steps per wall-clock second, and env-steps per CPU-second of the
process (all its threads), the per-core figure. Actions are constant (0 for CartPole, straight
ahead for SharedControl), so the envs reset as their episodes end, inside the timing.

``--busy`` starts ``python -c "while True: pass"`` pinned to the last usable core (the
competing process) for the second half of each repeat and prints the quiet and busy figures of
the default vector env at ``--busy-sizes`` and of the single env, with the busy/quiet ratio.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

import shared_env

#: A rate: env-steps per wall-clock second and per CPU-second.
Rate = tuple[float, float]


def usable_cores() -> list[int]:
    """The cores this process may run on."""
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return list(range(os.cpu_count() or 1))


def timed(run_block: Callable[[], int], seconds: float) -> Rate:
    """Calls ``run_block`` (returns the env-steps it made) for ``seconds``; the two rates."""
    steps = 0
    wall0, cpu0 = time.perf_counter(), time.process_time()
    while time.perf_counter() - wall0 < seconds:
        steps += run_block()
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    return steps / wall, steps / max(cpu, 1e-9)


def single_rate(env: gym.Env, action, seconds: float) -> Rate:
    """Steps per second of a single env (resets counted inside the timing)."""
    env.reset(seed=0)

    def block() -> int:
        for _ in range(200):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        return 200

    block()
    return timed(block, seconds)


def vector_rate(env, actions, seconds: float) -> Rate:
    """Env-steps per second of a vector env (autoreset inside the timing)."""
    env.reset(seed=0)
    for _ in range(20):
        env.step(actions)

    def block() -> int:
        env.step(actions)
        return env.num_envs

    return timed(block, seconds)


def envpool_maker() -> Callable[[int], object] | None:
    """EnvPool's CartPole-v1 for N envs, if envpool is installed."""
    try:
        import envpool  # noqa: PLC0415 - optional
    except ImportError:
        return None
    threads = len(usable_cores())

    def make(n: int):
        env = envpool.make_gymnasium(
            "CartPole-v1", num_envs=n, batch_size=n, num_threads=min(threads, n), seed=0
        )
        return env

    return make


@dataclass
class Row:
    """One measurement: ours beside each neighbour, each (steps/s, steps per CPU-s)."""

    measurement: str
    ours: Rate
    neighbours: dict[str, Rate]


def best(rates: list[Rate]) -> Rate:
    return max(r[0] for r in rates), max(r[1] for r in rates)


def measure(cases: dict[str, Callable[[], Rate]], repeats: int) -> dict[str, Rate]:
    """Runs every case back to back, ``repeats`` times; best rate of each."""
    results: dict[str, list[Rate]] = {name: [] for name in cases}
    for _ in range(repeats):
        for name, case in cases.items():
            results[name].append(case())
    return {name: best(rates) for name, rates in results.items()}


def vector_cases(
    n: int, scenario: str, filter_name: str, seconds: float, make_envpool, **kwargs
) -> tuple[dict[str, Callable[[], Rate]], list]:
    ours = gym.make_vec(
        shared_env.ENV_ID,
        num_envs=n,
        vectorization_mode="vector_entry_point",
        scenario=scenario,
        filter=filter_name,
        **kwargs,
    )
    cartpole = CartPoleVectorEnv(num_envs=n)
    ours_actions = np.zeros((n, 1), dtype=np.float32)
    cartpole_actions = np.zeros(n, dtype=np.int64)
    cases = {
        "ours": lambda: vector_rate(ours, ours_actions, seconds),
        "CartPoleVectorEnv": lambda: vector_rate(cartpole, cartpole_actions, seconds),
    }
    envs = [ours, cartpole]
    if make_envpool is not None:
        pool = make_envpool(n)
        pool_actions = np.zeros(n, dtype=np.int32)
        cases["EnvPool CartPole-v1"] = lambda: vector_rate(pool, pool_actions, seconds)
        envs.append(pool)
    return cases, envs


def single_cases(scenario: str, filter_name: str, seconds: float) -> dict:
    ours = gym.make(shared_env.ENV_ID, scenario=scenario, filter=filter_name)
    cartpole = gym.make("CartPole-v1")
    straight = np.zeros(1, dtype=np.float32)
    return {
        "ours": lambda: single_rate(ours, straight, seconds),
        "CartPole-v1": lambda: single_rate(cartpole, 0, seconds),
    }


def close_all(envs: list) -> None:
    for env in envs:
        with contextlib.suppress(Exception):
            env.close()


def speed_table(args: argparse.Namespace) -> list[Row]:
    """The quiet table: per filter, single env and vector env at each size."""
    make_envpool = envpool_maker()
    rows = []
    for filter_name in args.filters:
        result = measure(single_cases(args.scenario, filter_name, args.seconds), args.repeats)
        ours = result.pop("ours")
        rows.append(Row(f"{filter_name}: single env", ours, result))
        for n in args.sizes:
            cases, envs = vector_cases(n, args.scenario, filter_name, args.seconds, make_envpool)
            result = measure(cases, args.repeats)
            ours = result.pop("ours")
            rows.append(Row(f"{filter_name}: vector N={n}", ours, result))
            close_all(envs)
        for n in args.threading_sizes if filter_name == args.filters[0] else []:
            for parallel in (False, True):
                cases, envs = vector_cases(
                    n, args.scenario, filter_name, args.seconds, None, parallel=parallel
                )
                result = measure(cases, args.repeats)
                ours = result.pop("ours")
                rows.append(Row(f"{filter_name}: vector N={n} parallel={parallel}", ours, result))
                close_all(envs)
    return rows


@contextlib.contextmanager
def competing_process(core: int) -> Iterator[subprocess.Popen]:
    """``python -c "while True: pass"`` pinned to ``core`` while the block runs."""
    process = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        os.sched_setaffinity(process.pid, {core})
        time.sleep(0.2)
        yield process
    finally:
        process.kill()
        process.wait()


def busy_table(args: argparse.Namespace) -> list[dict]:
    """Quiet and busy figures of the default single and vector env (first filter)."""
    core = usable_cores()[-1]
    filter_name = args.filters[0]
    rows = []
    specs: list[tuple[str, Callable[[], tuple[dict, list]]]] = [
        ("single env", lambda: (single_cases(args.scenario, filter_name, args.seconds), []))
    ]
    for n in args.busy_sizes:
        specs.append(
            (
                f"vector N={n}",
                lambda n=n: vector_cases(n, args.scenario, filter_name, args.seconds, None),
            )
        )
    for name, make in specs:
        cases, envs = make()
        quiet: dict[str, list[Rate]] = {key: [] for key in cases}
        busy: dict[str, list[Rate]] = {key: [] for key in cases}
        for _ in range(args.repeats):
            for key, case in cases.items():
                quiet[key].append(case())
            with competing_process(core):
                for key, case in cases.items():
                    busy[key].append(case())
        close_all(envs)
        rows.append(
            {
                "measurement": f"{filter_name}: {name}",
                "quiet": {key: best(rates) for key, rates in quiet.items()},
                "busy": {key: best(rates) for key, rates in busy.items()},
            }
        )
    return rows


def print_table(rows: list[Row]) -> None:
    print(f"{'measurement':<40}{'ours/s':>12}{'per CPU-s':>12}   neighbour: rate/s (ratio)")
    for row in rows:
        parts = []
        for name, rate in row.neighbours.items():
            parts.append(f"{name} {rate[0]:,.0f} ({row.ours[0] / rate[0]:.2f}x)")
        ours = f"{row.ours[0]:>12,.0f}{row.ours[1]:>12,.0f}"
        print(f"{row.measurement:<40}{ours}   " + "; ".join(parts))


def print_busy(rows: list[dict], core: int) -> None:
    print(f"\nwith a competing process (python -c 'while True: pass', pinned to core {core})")
    print(f"{'measurement':<30}{'env':<22}{'quiet/s':>12}{'busy/s':>12}{'busy/quiet':>12}")
    for row in rows:
        for key in row["quiet"]:
            quiet, busy = row["quiet"][key][0], row["busy"][key][0]
            figures = f"{quiet:>12,.0f}{busy:>12,.0f}{busy / quiet:>11.2f}x"
            print(f"{row['measurement']:<30}{key:<22}{figures}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=1.0, help="timing window per run")
    parser.add_argument("--repeats", type=int, default=3, help="back-to-back runs (best kept)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 8192])
    parser.add_argument("--filters", nargs="+", default=["harmonic", "none", "cbf"])
    parser.add_argument(
        "--threading-sizes",
        type=int,
        nargs="*",
        default=[1024],
        help="sizes measured with parallel=False and parallel=True too (first filter)",
    )
    parser.add_argument("--scenario", default="paper-room")
    parser.add_argument("--quick", action="store_true", help="0.3 s windows, 1 repeat")
    parser.add_argument("--busy", action="store_true", help="also quiet vs busy (see above)")
    parser.add_argument("--busy-only", action="store_true", help="only the quiet vs busy table")
    parser.add_argument("--busy-sizes", type=int, nargs="+", default=[1024])
    parser.add_argument("--json", help="write the tables to this JSON file too")
    args = parser.parse_args(argv)
    if args.quick:
        args.seconds, args.repeats = 0.3, 1
    warnings.simplefilter("ignore")

    cores = usable_cores()
    print(
        f"SharedControl-v1 ({args.scenario}) from {os.path.dirname(shared_env.__file__)}, "
        f"{len(cores)} usable cores, envpool {'found' if envpool_maker() else 'not installed'}"
    )
    out: dict = {"cores": len(cores)}
    if not args.busy_only:
        rows = speed_table(args)
        print_table(rows)
        out["table"] = [asdict(row) for row in rows]
    if args.busy or args.busy_only:
        busy = busy_table(args)
        print_busy(busy, cores[-1])
        out["busy"] = busy
    if args.json:
        tmp = args.json + ".tmp"
        with open(tmp, "w") as handle:
            json.dump(out, handle, indent=1)
        os.replace(tmp, args.json)


if __name__ == "__main__":
    main()
