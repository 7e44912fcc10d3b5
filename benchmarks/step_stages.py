"""Where a vector env-step's time goes, part by part, beside CartPoleVectorEnv in the same run.

    python benchmarks/step_stages.py                              # harmonic, N = 1024
    python benchmarks/step_stages.py --filters harmonic none cbf --sizes 1024 8192
    python benchmarks/step_stages.py --json stages.json           # the tables as JSON too

Two tables for each filter and N, both on one thread (``parallel=False``).

**The kernel's stages.** The kernel's control period (:func:`shared_env.sim.kernel.batch_chunks`)
is compiled once more here, from the same inlined functions, as a loop over the envs that stops
after a given number of its stages:

1. the sensor: the action's clip, the measured pose and the position memory (Sec. 3.3), where
   each env's rows are first touched;
2. the filter's decision (for ``harmonic``: zones, allocation, goal point, field, Eq. 2-16);
3. the plant: limits, the exact arc (Eq. 1), clearances, outcome, reward and the observation
   without its bearings;
4. the returns: the reward, the flags and the info snapshot written for the caller;
5. the bearings: the float32 atan2 of a chunk of 32 envs at once.

Each round copies the vector env's arrays as they are and times each prefix (stages 1..k) on a
fresh copy three times, keeping the least (every prefix steps the same states, and an
interruption does not count), then makes one real step so that the next round starts from new
states. Each timing has the cost of a call that steps no env taken off: numba's dispatch of the
arrays (about 4 us here), which the kernel's own entry, called through its compiled signature,
does not pay. A stage's time is the difference between the medians over the rounds of
consecutive prefixes, in nanoseconds per env-step, so a stage of a few nanoseconds can come out
a nanosecond or two below zero. The copy has just been written when a prefix runs: at N = 1024
(about 2.4 MB of arrays) its rows are then in the caches, as a real step finds them; at N = 8192
(about 20 MB) the first arrays written have partly left them.

**The step in loops.** Then loops of real steps (autoreset included; ``--loop-steps`` steps a
loop, ``--loop-rounds`` rounds after one of warm-up, the loops taken in turn in every round):
the whole ``env.step``, the state's step with fresh returns, the state's step without returns,
and CartPoleVectorEnv's step. The differences split the step into the kernel's step with
autoreset (with the few microseconds of Python around its call), the fresh arrays a step returns
with the rows written into them, and ``env.step``'s action checks and info dict. Nothing else
runs between two steps of a loop, as in ``step_speed.py``; CartPoleVectorEnv is the neighbour,
with its time per env-step at the same N and our rate as a multiple of its rate (1.0x is level;
one thread here, where the default vector env steps on several). The kernel's step in a loop
differs from the five stages by the autoreset (about 370 ns a reset; one env-step in 180 ends in
the paper's room with straight actions), the chunks' atomic counters and the Python around the
call, which add to it, and by where the rows are, which can go either way.

The compile of the prefixes takes about a minute (they inline the whole period; nothing of it is
cached, so it always matches the kernel).
"""

from __future__ import annotations

import argparse
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

from shared_env.analysis.io import write_json
from shared_env.analysis.machine import describe_machine, machine_line
from shared_env.filters import list_filters
from shared_env.sim import kernel as K
from shared_env.sim.jit import kernel_njit
from shared_env.sim.layout import O, P
from shared_env.sim.threads import CHUNK
from shared_env.vector import SharedControlVectorEnv

#: The stages of a period in the order the kernel runs them (the module docstring).
STAGES = (
    "sensor (measured pose, position memory)",
    "filter decision",
    "plant, outcome, reward, observation",
    "returns (reward, flags, info snapshot)",
    "bearings (float32 atan2, chunked)",
)
FILTER_STAGE = 2
PLANT_STAGE = 3
RETURNS_STAGE = 4
BEARINGS_STAGE = 5
#: Timings of each prefix in a round, of which the least is kept (interruptions only add).
PREFIX_TRIES = 3
#: The parts of a step timed in loops of real steps (:func:`measure_loops`).
LOOP_PARTS = (
    "kernel step with autoreset (no returns)",
    "fresh arrays and the returns' rows",
    "action checks and info dict",
)


@kernel_njit(nogil=True)
def period_prefix(stages: int, chunk: int, actions, a, r) -> None:
    """Stages 1..``stages`` of every env's control period, as
    :func:`~shared_env.sim.kernel.batch_chunks` runs them on one thread, without resets."""
    n = actions.shape[0]
    for start in range(0, n, chunk):
        stop = min(n, start + chunk)
        for env in range(start, stop):
            i = np.uint64(env)
            u_h = a.params[P.U_H] * min(1.0, max(-1.0, actions[i]))
            K.measure(i, a)
            omega = u_h
            if stages >= FILTER_STAGE:
                omega = K.filter_step(i, u_h, a)
            if stages >= PLANT_STAGE:
                K.advance(i, u_h, omega, a, True)
            if stages >= RETURNS_STAGE:
                ended = a.outputs[i, O.TERMINATED] != 0.0 or a.outputs[i, O.TRUNCATED] != 0.0
                a.done[i] = 1 if ended else 0
                K.gather_env(i, K.NO_AUTORESET, a, r)
        if stages >= BEARINGS_STAGE:
            K.write_bearings(start, stop, a)


@dataclass
class StageTable:
    """One filter at one N: nanoseconds per env-step of each of the kernel's stages."""

    filter: str
    n_envs: int
    rounds: int
    stages_ns: dict[str, float]


@dataclass
class LoopTable:
    """One filter at one N, timed in loops of steps: nanoseconds per env-step by part."""

    filter: str
    n_envs: int
    rounds: int
    steps: int
    parts_ns: dict[str, float]
    whole_ns: float
    cartpole_vector_ns: float

    @property
    def rate_ratio(self) -> float:
        """The whole step's rate as a multiple of CartPoleVectorEnv's."""
        return self.cartpole_vector_ns / self.whole_ns


def quiet_env(filter_name: str, n_envs: int) -> SharedControlVectorEnv:
    """The paper room's vector env on one thread, reset with seed 0."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the paper-room's GuaranteeWarning, documented
        env = SharedControlVectorEnv(n_envs, filter=filter_name, parallel=False)
    env.reset(seed=0)
    return env


def copy_into(destination: K.KernelArrays, source: K.KernelArrays) -> None:
    """Every array of ``source`` into the same-shaped array of ``destination``."""
    for target, values in zip(destination, source, strict=True):
        np.copyto(target, values)


def least_time(call: Callable[[], object], before: Callable[[], object]) -> float:
    """The least of PREFIX_TRIES timings of ``call``, each after ``before`` (untimed)."""
    tries = []
    for _ in range(PREFIX_TRIES):
        before()
        start = time.perf_counter()
        call()
        tries.append(time.perf_counter() - start)
    return min(tries)


def time_prefixes(env: SharedControlVectorEnv, rounds: int, warmup: int) -> list[list[float]]:
    """Seconds of each prefix per round, less the call's own cost (the module docstring)."""
    n_envs = env.num_envs
    actions = np.zeros(n_envs, dtype=np.float32)
    kernel_actions = np.zeros(n_envs)
    no_envs = kernel_actions[:0]
    for _ in range(warmup):
        env.step(actions)
    state = env.state
    scratch = K.KernelArrays(*(np.copy(array) for array in state.arrays))
    returns = state.new_returns()
    period_prefix(BEARINGS_STAGE, CHUNK, kernel_actions, scratch, returns)  # compiles
    prefix_seconds: list[list[float]] = [[] for _ in STAGES]
    for _ in range(rounds):
        live = state.arrays

        def restore(live: K.KernelArrays = live) -> None:
            copy_into(scratch, live)

        # A call that steps no env: numba's dispatch of the two tuples of arrays (about 4 us
        # here), which the kernel's own entry, called through its compiled signature, does not
        # pay; it is taken off every prefix.
        call = least_time(
            lambda: period_prefix(BEARINGS_STAGE, CHUNK, no_envs, scratch, returns), restore
        )
        for stages in range(1, len(STAGES) + 1):
            seconds = least_time(
                lambda stages=stages: period_prefix(
                    stages, CHUNK, kernel_actions, scratch, returns
                ),
                restore,
            )
            prefix_seconds[stages - 1].append(seconds - call)
        env.step(actions)
    return prefix_seconds


def measure_stages(filter_name: str, n_envs: int, rounds: int, warmup: int) -> StageTable:
    """The kernel's stages of one filter at one N (the module docstring)."""
    env = quiet_env(filter_name, n_envs)
    try:
        prefix_seconds = time_prefixes(env, rounds, warmup)
    finally:
        env.close()
    prefixes = [float(np.median(seconds)) / n_envs * 1e9 for seconds in prefix_seconds]
    stages_ns = {STAGES[0]: prefixes[0]}
    for k in range(1, len(STAGES)):
        stages_ns[STAGES[k]] = prefixes[k] - prefixes[k - 1]
    return StageTable(filter_name, n_envs, rounds, stages_ns)


def measure_loops(filter_name: str, n_envs: int, rounds: int, steps: int) -> LoopTable:
    """The step in loops of ``steps`` real steps (autoreset included), in turn each round: the
    whole ``env.step``, the state's step with fresh returns, the state's step without returns,
    and CartPoleVectorEnv's step; the differences give the parts of :data:`LOOP_PARTS`."""
    env = quiet_env(filter_name, n_envs)
    cartpole = CartPoleVectorEnv(num_envs=n_envs)
    cartpole.reset(seed=0)
    try:
        seconds = time_loops(env, cartpole, rounds, steps)
    finally:
        env.close()
        cartpole.close()
    whole_ns, returns_ns, kernel_ns, cartpole_ns = (
        float(np.median(times)) / (steps * n_envs) * 1e9 for times in seconds
    )
    values = (kernel_ns, returns_ns - kernel_ns, whole_ns - returns_ns)
    parts = dict(zip(LOOP_PARTS, values, strict=True))
    return LoopTable(filter_name, n_envs, rounds, steps, parts, whole_ns, cartpole_ns)


def time_loops(
    env: SharedControlVectorEnv, cartpole: CartPoleVectorEnv, rounds: int, steps: int
) -> list[list[float]]:
    """Seconds of each loop of :func:`measure_loops` per round, after one round of warm-up."""
    n_envs = env.num_envs
    state = env.state
    actions = np.zeros(n_envs, dtype=np.float32)
    kernel_actions = np.zeros(n_envs)
    cartpole_actions = np.zeros(n_envs, dtype=np.int64)
    loops: tuple[Callable[[], object], ...] = (
        lambda: env.step(actions),
        lambda: state.step_all(kernel_actions, False, False, state.new_returns()),
        lambda: state.step_all(kernel_actions, False, False, None),
        lambda: cartpole.step(cartpole_actions),
    )
    seconds: list[list[float]] = [[] for _ in loops]
    for k in range(rounds + 1):  # the first round warms up
        for loop, times in zip(loops, seconds, strict=True):
            start = time.perf_counter()
            for _ in range(steps):
                loop()
            if k > 0:
                times.append(time.perf_counter() - start)
    return seconds


def print_tables(stages: StageTable, loops: LoopTable) -> None:
    """Both tables of one filter at one N, each row with its share of the whole step."""
    whole = loops.whole_ns
    names = [*STAGES, *LOOP_PARTS, "the five stages", "whole env.step"]
    width = max(len(name) for name in names)
    print(f"\n{stages.filter}, N = {stages.n_envs}, one thread")
    print(f"  the kernel's stages (medians of {stages.rounds} rounds)")
    print(f"  {'':<{width}}  ns/env-step  share")
    for name, ns in stages.stages_ns.items():
        print(f"  {name:<{width}}  {ns:11.1f}  {100.0 * ns / whole:4.0f}%")
    total = sum(stages.stages_ns.values())
    print(f"  {'the five stages':<{width}}  {total:11.1f}  {100.0 * total / whole:4.0f}%")
    print(f"  the step in loops of {loops.steps} steps (medians of {loops.rounds} rounds)")
    for name, ns in loops.parts_ns.items():
        print(f"  {name:<{width}}  {ns:11.1f}  {100.0 * ns / whole:4.0f}%")
    print(f"  {'whole env.step':<{width}}  {whole:11.1f}  100%")
    print(
        f"  CartPoleVectorEnv.step in the same loops: {loops.cartpole_vector_ns:.1f} "
        f"ns/env-step; ours {loops.rate_ratio:.2f}x its rate on one thread"
    )


def main(argv: list[str] | None = None) -> list[tuple[StageTable, LoopTable]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--filters",
        nargs="+",
        default=["harmonic"],
        choices=list_filters(),
        metavar="FILTER",
        help=f"filters to measure (harmonic), from {', '.join(list_filters())}",
    )
    parser.add_argument("--sizes", nargs="+", type=int, default=[1024])
    parser.add_argument("--rounds", type=int, default=200, help="rounds of the stages (200)")
    parser.add_argument("--warmup", type=int, default=200, help="steps before timing (200)")
    parser.add_argument("--loop-rounds", type=int, default=10, help="rounds of the loops (10)")
    parser.add_argument("--loop-steps", type=int, default=200, help="steps a loop (200)")
    parser.add_argument("--json", type=Path, help="also write the tables as JSON")
    args = parser.parse_args(argv)
    counts = (
        ("--rounds", args.rounds),
        ("--loop-rounds", args.loop_rounds),
        ("--loop-steps", args.loop_steps),
    )
    for name, value in counts:
        if value < 1:
            parser.error(f"{name}={value} is invalid: must be >= 1")
    if args.warmup < 0:
        parser.error(f"--warmup={args.warmup} is invalid: must be >= 0")
    for size in args.sizes:
        if size < 1:
            parser.error(f"--sizes {size} is invalid: every N must be >= 1")
    machine = describe_machine()
    print(f"machine: {machine_line(machine)}")
    results = []
    for filter_name in args.filters:
        for size in args.sizes:
            stages = measure_stages(filter_name, size, args.rounds, args.warmup)
            loops = measure_loops(filter_name, size, args.loop_rounds, args.loop_steps)
            print_tables(stages, loops)
            results.append((stages, loops))
    if args.json is not None:
        payload = {
            "machine": machine,
            "arguments": vars(args),
            "tables": [
                {"stages": asdict(stages), "loops": {**asdict(loops), "ratio": loops.rate_ratio}}
                for stages, loops in results
            ],
        }
        write_json(args.json, payload)  # atomically; a Path argument is written as its str
    return results


if __name__ == "__main__":
    main()
