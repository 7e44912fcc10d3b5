"""Env-steps per second of SharedControl-v1 beside CartPole, measured in the same run.

    python benchmarks/step_speed.py                 # filters harmonic, none, cbf; N = 1 .. 8192
    python benchmarks/step_speed.py --quick         # shorter windows, one repeat
    python benchmarks/step_speed.py --busy          # also with a competing CPU-bound process
    python benchmarks/step_speed.py --json out.json # the table as JSON too
    python benchmarks/step_speed.py --figure runs/speed/step_speed.png  # and its figure

For each filter: the single env through ``gymnasium.make`` (with its wrappers) beside
CartPole-v1, and the vector env (``gymnasium.make_vec(..., vectorization_mode=
"vector_entry_point")``, default threading) beside gymnasium's CartPoleVectorEnv and, when the
``envpool`` package is importable, EnvPool's C++ CartPole-v1 (gymnasium API, as many threads as
usable cores). These machines are shared and noisy, so the ratio beside the neighbour is the
figure to read, and the envs of a row are timed interleaved: each repeat gives every env its
``--seconds`` window in ``--slices`` slices, taken in turn (ours, then each neighbour, then ours
again), so that a change of the machine's load falls on all of them alike. Each rate is the best
of ``--repeats`` such runs; with two or more, each ratio is followed by its range and median
over the runs (each run's ratio from rates measured interleaved in that run), which on a noisy
machine is the figure to hold against a target: the best rates of different runs can come
from different windows. Two rate columns: env-steps per wall-clock second, and env-steps per
CPU-second of the process (all its threads), the per-core figure. Actions are constant (0 for
CartPole, straight ahead for SharedControl), so the envs reset as their episodes end, inside the
timing.

``--busy`` starts ``python -c "while True: pass"`` pinned to the last usable core (the
competing process) for the second half of each repeat and prints the quiet and busy figures of
the default vector env at ``--busy-sizes`` and of the single env, with the busy/quiet ratio.

``--figure PATH`` draws the run (``speed_figure.py``: rates against N beside the neighbours,
and the ratio to CartPoleVectorEnv with its spread over the repeats) and writes the JSON,
arguments included, next to it under the same name (``PATH`` with ``.json``) unless ``--json``
names another file.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import os
import subprocess
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

import shared_env

try:
    from shared_env.analysis.machine import describe_machine, machine_line
except ImportError:  # an older tree's shared_env (compare_revisions.py)
    describe_machine = machine_line = None
try:
    from shared_env.analysis import capacity
except ImportError:  # an older tree's shared_env (compare_revisions.py)
    capacity = None

#: A rate: env-steps per wall-clock second and per CPU-second.
Rate = tuple[float, float]


def usable_cores() -> list[int]:
    """The cores this process may run on."""
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return list(range(os.cpu_count() or 1))


#: A prepared env's block of steps: makes a few steps and returns how many env-steps it made.
Block = Callable[[], int]


def single_block(env: gym.Env, action) -> Block:
    """Blocks of 200 steps of a single env (resets counted inside the timing), warmed up."""
    env.reset(seed=0)

    def block() -> int:
        for _ in range(200):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        return 200

    block()
    return block


def vector_block(env, actions) -> Block:
    """One step of a vector env (autoreset inside the timing), warmed up with 20 steps."""
    env.reset(seed=0)
    for _ in range(20):
        env.step(actions)

    def block() -> int:
        env.step(actions)
        return env.num_envs

    return block


#: What the machine gave during a run: ``{"cores": [...], "memory_gbps": [...]}``, one value of
#: each per round of slices (:func:`timed_interleaved`).
Capacity = dict[str, list[float]]


def timed_interleaved(
    blocks: dict[str, Block], seconds: float, slices: int, machine: Capacity | None = None
) -> dict[str, Rate]:
    """Each block run for ``seconds`` in all, in ``slices`` slices taken in turn; the two rates
    of each (env-steps per wall-clock second and per CPU-second of the process). With a dict
    ``machine``, after each round of slices the cores the machine gave two or more threads and
    the rate at which one thread streamed memory (:mod:`shared_env.analysis.capacity`, about
    10 ms together) are appended to its lists ``"cores"`` and ``"memory_gbps"``."""
    steps = dict.fromkeys(blocks, 0)
    wall = dict.fromkeys(blocks, 0.0)
    cpu = dict.fromkeys(blocks, 0.0)
    threads = max(2, len(usable_cores()))
    probing = machine is not None and capacity is not None
    buffer = capacity.memory_buffer() if probing else None
    for _ in range(slices):
        for name, block in blocks.items():
            made = 0
            wall0, cpu0 = time.perf_counter(), time.process_time()
            while time.perf_counter() - wall0 < seconds / slices:
                made += block()
            wall[name] += time.perf_counter() - wall0
            cpu[name] += time.process_time() - cpu0
            steps[name] += made
        if probing:
            machine.setdefault("cores", []).append(capacity.delivered_cores(threads))
            machine.setdefault("memory_gbps", []).append(capacity.memory_bandwidth(buffer))
    return {name: (steps[name] / wall[name], steps[name] / max(cpu[name], 1e-9)) for name in blocks}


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
    """One measurement: ours beside each neighbour, each (steps/s, steps per CPU-s), the best of
    the repeats; ``repeat_ratios``: our wall-clock rate over each neighbour's in each repeat;
    ``cores`` and ``memory_gbps``: in each repeat, the medians of the cores the machine gave two
    threads and of the GB/s one thread streamed, between its slices (:func:`timed_interleaved`;
    empty with an older tree's ``shared_env``)."""

    measurement: str
    ours: Rate
    neighbours: dict[str, Rate]
    repeat_ratios: dict[str, list[float]] = field(default_factory=dict)
    cores: list[float] = field(default_factory=list)
    memory_gbps: list[float] = field(default_factory=list)


def best(rates: list[Rate]) -> Rate:
    return max(r[0] for r in rates), max(r[1] for r in rates)


def repeat_ratios(results: dict[str, list[Rate]]) -> dict[str, list[float]]:
    """Our wall-clock rate over each neighbour's, repeat by repeat (``results["ours"]`` and the
    neighbours' lists hold one rate per repeat, measured interleaved in that repeat)."""
    ours = results["ours"]
    return {
        name: [o[0] / r[0] for o, r in zip(ours, rates, strict=True)]
        for name, rates in results.items()
        if name != "ours"
    }


def measure(
    blocks: dict[str, Block], args: argparse.Namespace
) -> tuple[dict[str, Rate], dict[str, list[float]], Capacity]:
    """``args.repeats`` interleaved runs (:func:`timed_interleaved`): the best rate of each
    block, the ratios of ours to each neighbour per run (:func:`repeat_ratios`), and per run
    the medians of what the machine gave between its slices (``"cores"``, ``"memory_gbps"``)."""
    results: dict[str, list[Rate]] = {name: [] for name in blocks}
    machine: Capacity = {}
    for _ in range(args.repeats):
        rounds: Capacity = {}
        for name, rate in timed_interleaved(blocks, args.seconds, args.slices, rounds).items():
            results[name].append(rate)
        for key, values in rounds.items():
            machine.setdefault(key, []).append(float(np.median(values)))
    best_rates = {name: best(rates) for name, rates in results.items()}
    return best_rates, repeat_ratios(results), machine


def vector_cases(
    n: int, scenario: str, filter_name: str, make_envpool, **kwargs
) -> tuple[dict[str, Block], list]:
    ours = gym.make_vec(
        shared_env.ENV_ID,
        num_envs=n,
        vectorization_mode="vector_entry_point",
        scenario=scenario,
        filter=filter_name,
        **kwargs,
    )
    cartpole = CartPoleVectorEnv(num_envs=n)
    blocks = {
        "ours": vector_block(ours, np.zeros((n, 1), dtype=np.float32)),
        "CartPoleVectorEnv": vector_block(cartpole, np.zeros(n, dtype=np.int64)),
    }
    envs = [ours, cartpole]
    if make_envpool is not None:
        pool = make_envpool(n)
        blocks["EnvPool CartPole-v1"] = vector_block(pool, np.zeros(n, dtype=np.int32))
        envs.append(pool)
    return blocks, envs


def single_cases(scenario: str, filter_name: str) -> tuple[dict[str, Block], list]:
    ours = gym.make(shared_env.ENV_ID, scenario=scenario, filter=filter_name)
    cartpole = gym.make("CartPole-v1")
    blocks = {
        "ours": single_block(ours, np.zeros(1, dtype=np.float32)),
        "CartPole-v1": single_block(cartpole, 0),
    }
    return blocks, [ours, cartpole]


def close_all(envs: list) -> None:
    for env in envs:
        with contextlib.suppress(Exception):
            env.close()


def measured_row(label: str, cases: tuple[dict[str, Block], list], args: argparse.Namespace) -> Row:
    """The row ``label`` from :func:`measure` of the ``cases`` (blocks and their envs, from
    :func:`single_cases` or :func:`vector_cases`), whose envs are closed afterwards."""
    blocks, envs = cases
    try:
        result, ratios, machine = measure(blocks, args)
    finally:
        close_all(envs)
    ours = result.pop("ours")
    return Row(label, ours, result, ratios, **machine)


def speed_table(args: argparse.Namespace) -> list[Row]:
    """The quiet table: per filter, single env and vector env at each size."""
    make_envpool = envpool_maker()
    rows = []
    for filter_name in args.filters:
        cases = single_cases(args.scenario, filter_name)
        rows.append(measured_row(f"{filter_name}: single env", cases, args))
        for n in args.sizes:
            cases = vector_cases(n, args.scenario, filter_name, make_envpool)
            rows.append(measured_row(f"{filter_name}: vector N={n}", cases, args))
        for n in args.threading_sizes if filter_name == args.filters[0] else []:
            for parallel in (False, True):
                cases = vector_cases(n, args.scenario, filter_name, None, parallel=parallel)
                label = f"{filter_name}: vector N={n} parallel={parallel}"
                rows.append(measured_row(label, cases, args))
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
    specs: list[tuple[str, Callable[[], tuple[dict[str, Block], list]]]] = [
        ("single env", lambda: single_cases(args.scenario, filter_name))
    ]
    for n in args.busy_sizes:
        specs.append(
            (f"vector N={n}", lambda n=n: vector_cases(n, args.scenario, filter_name, None))
        )
    for name, make in specs:
        blocks, envs = make()
        quiet: dict[str, list[Rate]] = {key: [] for key in blocks}
        busy: dict[str, list[Rate]] = {key: [] for key in blocks}
        for _ in range(args.repeats):
            for key, rate in timed_interleaved(blocks, args.seconds, args.slices).items():
                quiet[key].append(rate)
            with competing_process(core):
                for key, rate in timed_interleaved(blocks, args.seconds, args.slices).items():
                    busy[key].append(rate)
        close_all(envs)
        rows.append(
            {
                "measurement": f"{filter_name}: {name}",
                "quiet": {key: best(rates) for key, rates in quiet.items()},
                "busy": {key: best(rates) for key, rates in busy.items()},
            }
        )
    return rows


def ratio_spread(ratios: list[float]) -> str:
    """``"; per repeat 0.80-1.15x, median 0.99x"`` for two or more repeats, else ``""``."""
    if len(ratios) < 2:
        return ""
    return f"; per repeat {min(ratios):.2f}-{max(ratios):.2f}x, median {np.median(ratios):.2f}x"


def machine_spread(cores: list[float], memory_gbps: list[float]) -> str:
    """``"; cores 1.52-1.98 (median 1.95), memory 10.1-17.9 GB/s (median 16.2)"``: what the
    machine gave over the repeats (one value each, or nothing without figures)."""

    def spread(values: list[float], unit: str) -> str:
        if len(values) == 1:
            return f"{values[0]:.2f}{unit}"
        low, high, middle = min(values), max(values), float(np.median(values))
        return f"{low:.2f}-{high:.2f}{unit} (median {middle:.2f})"

    parts = []
    if cores:
        parts.append(f"cores {spread(cores, '')}")
    if memory_gbps:
        parts.append(f"memory {spread(memory_gbps, ' GB/s')}")
    return "; " + ", ".join(parts) if parts else ""


def print_table(rows: list[Row]) -> None:
    print(f"{'measurement':<40}{'ours/s':>12}{'per CPU-s':>12}   neighbour: rate/s (ratio)")
    for row in rows:
        parts = []
        for name, rate in row.neighbours.items():
            spread = ratio_spread(row.repeat_ratios.get(name, []))
            parts.append(f"{name} {rate[0]:,.0f} ({row.ours[0] / rate[0]:.2f}x{spread})")
        ours = f"{row.ours[0]:>12,.0f}{row.ours[1]:>12,.0f}"
        machine = machine_spread(row.cores, row.memory_gbps)
        print(f"{row.measurement:<40}{ours}   " + "; ".join(parts) + machine)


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
    parser.add_argument("--repeats", type=int, default=3, help="runs of each row (best kept)")
    parser.add_argument(
        "--slices", type=int, default=10, help="slices of each window, interleaved across envs"
    )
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
    parser.add_argument(
        "--figure", help="draw the run into this PNG (and its JSON beside it; see above)"
    )
    args = parser.parse_args(argv)
    if args.figure and args.busy_only:
        parser.error("--figure draws the quiet table, which --busy-only leaves out")
    if args.figure and Path(args.figure).suffix.lower() == ".json":
        parser.error(f"--figure {args.figure!r} names a JSON file: give the PNG's path")
    if args.figure and not args.json:
        args.json = str(Path(args.figure).with_suffix(".json"))
    if args.quick:
        args.seconds, args.repeats = 0.3, 1
    warnings.simplefilter("ignore")

    cores = usable_cores()
    print(
        f"SharedControl-v1 ({args.scenario}) from {os.path.dirname(shared_env.__file__)}, "
        f"{len(cores)} usable cores, envpool {'found' if envpool_maker() else 'not installed'}"
    )
    out: dict = {"cores": len(cores), "arguments": vars(args)}
    if describe_machine is not None:
        out["machine"] = describe_machine()
        print(f"machine: {machine_line(out['machine'])}")
    if not args.busy_only:
        rows = speed_table(args)
        print_table(rows)
        out["table"] = [asdict(row) for row in rows]
    if args.busy or args.busy_only:
        busy = busy_table(args)
        print_busy(busy, cores[-1])
        out["busy"] = busy
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        tmp = args.json + ".tmp"
        with open(tmp, "w") as handle:
            json.dump(out, handle, indent=1)
        os.replace(tmp, args.json)
    if args.figure:
        speed_figure().draw(out, args.figure)
        print(f"wrote {args.json} and {args.figure}")


def speed_figure():
    """The sibling module ``speed_figure.py``, loaded by path (this file also runs by path)."""
    path = Path(__file__).with_name("speed_figure.py")
    spec = importlib.util.spec_from_file_location("speed_figure", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


if __name__ == "__main__":
    main()
