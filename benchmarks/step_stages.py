"""Where a vector env-step's time goes, stage by stage, beside CartPoleVectorEnv in the same run.

    python benchmarks/step_stages.py                              # harmonic, N = 1024
    python benchmarks/step_stages.py --filters harmonic none cbf --sizes 1024 8192
    python benchmarks/step_stages.py --json stages.json           # the tables as JSON too

The kernel's control period (:func:`shared_env.sim.kernel.batch_chunks`) is compiled once more
here, from the same inlined functions, as a loop over the envs that stops after a given number of
its stages:

1. the sensor: the action's clip, the measured pose and the position memory (Sec. 3.3), where
   each env's rows are first touched;
2. the filter's decision (for ``harmonic``: zones, allocation, goal point, field, Eq. 2-16);
3. the plant: limits, the exact arc (Eq. 1), clearances, outcome, reward and the observation
   without its bearings;
4. the returns: the reward, the flags and the info snapshot written for the caller;
5. the bearings: the float32 atan2 of a chunk of 32 envs at once.

Each round copies the vector env's arrays as they are and times each prefix (stages 1..k, on one
thread) on a fresh copy, three times, keeping the least (so every prefix steps the same states,
and an interruption does not count), then times the whole ``env.step`` (``parallel=False``) and
CartPoleVectorEnv's step once each. A stage's time is the difference between consecutive
prefixes. What the whole step takes beyond the five stages is split in three: the
stages' cost on the rows where the previous step left them rather than on a copy just written
(all five stages run once more each round on the env's own arrays, as one more step of it
without resets: an env that ends there is reset by the next ``env.step``, as after any step);
the Python of a step in a warm cache, taken as the median step of a vector env of one env (2,000
steps before the rounds) shared by the N envs; and the rest: the same Python's cache misses
after the kernel has passed over the rows of N envs, the fresh arrays a step returns and the
resets of ended episodes (about 370 ns a reset here, one env-step in 180 resets in the paper's
room with straight actions).
The figures are medians over the rounds, in nanoseconds per env-step; a stage of
a few nanoseconds can come out at a nanosecond or two below zero.
``CartPoleVectorEnv`` is the neighbour: its time per env-step at the same N, and the whole step's
rate as a multiple of its rate (1.0x is level; both on one thread here, where the default vector
env steps on several).

The compile of the prefixes takes about a minute (they inline the whole period; nothing of it is
cached, so it always matches the kernel).
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

from shared_env.analysis.machine import describe_machine, machine_line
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
#: What the whole step takes beyond the stages: the Python of a step (what a vector env of one
#: env takes a step, shared by the N envs), and the rest.
PYTHON = "Python of a step, warm (N = 1's step / N)"
COLDER = "rows where the last step left them"
REMAINDER = "the rest: Python's cache misses, arrays, resets"
#: Timings of each prefix in a round, of which the least is kept (interruptions only add).
PREFIX_TRIES = 3
#: Steps of the vector env of one env whose median gives the Python of a step.
PYTHON_STEPS = 2000
FILTER_STAGE = 2
PLANT_STAGE = 3
RETURNS_STAGE = 4
BEARINGS_STAGE = 5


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
    """One filter at one N: nanoseconds per env-step by stage, the whole step, the neighbour."""

    filter: str
    n_envs: int
    rounds: int
    stages_ns: dict[str, float]
    whole_ns: float
    cartpole_vector_ns: float

    @property
    def rate_ratio(self) -> float:
        """The whole step's rate as a multiple of CartPoleVectorEnv's."""
        return self.cartpole_vector_ns / self.whole_ns


def copy_into(destination: K.KernelArrays, source: K.KernelArrays) -> None:
    """Every array of ``source`` into the same-shaped array of ``destination``."""
    for target, values in zip(destination, source, strict=True):
        np.copyto(target, values)


def measure_stages(filter_name: str, n_envs: int, rounds: int, warmup: int) -> StageTable:
    """The stage table of one filter at one N (the module docstring)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the paper-room's GuaranteeWarning, documented
        env = SharedControlVectorEnv(n_envs, filter=filter_name, parallel=False)
        one_env = SharedControlVectorEnv(1, filter=filter_name, parallel=False)
    cartpole = CartPoleVectorEnv(num_envs=n_envs)
    env.reset(seed=0)
    one_env.reset(seed=0)
    cartpole.reset(seed=0)
    one_action = np.zeros(1, dtype=np.float32)
    actions = np.zeros(n_envs, dtype=np.float32)
    kernel_actions = np.zeros(n_envs)
    cartpole_actions = np.zeros(n_envs, dtype=np.int64)
    for _ in range(warmup):
        env.step(actions)
        cartpole.step(cartpole_actions)
        one_env.step(one_action)
    state = env.state
    scratch = K.KernelArrays(*(np.copy(array) for array in state.arrays))
    returns = state.new_returns()
    period_prefix(BEARINGS_STAGE, CHUNK, kernel_actions, scratch, returns)  # compiles
    prefix_seconds: list[list[float]] = [[] for _ in STAGES]
    whole_seconds: list[float] = []
    cartpole_seconds: list[float] = []
    live_seconds: list[float] = []
    python_seconds = []
    for _ in range(PYTHON_STEPS):
        start = time.perf_counter()
        one_env.step(one_action)
        python_seconds.append(time.perf_counter() - start)
    for _ in range(rounds):
        live = state.arrays
        for stages in range(1, len(STAGES) + 1):
            tries = []
            for _ in range(PREFIX_TRIES):
                copy_into(scratch, live)
                start = time.perf_counter()
                period_prefix(stages, CHUNK, kernel_actions, scratch, returns)
                tries.append(time.perf_counter() - start)
            prefix_seconds[stages - 1].append(min(tries))
        start = time.perf_counter()
        period_prefix(BEARINGS_STAGE, CHUNK, kernel_actions, state.arrays, returns)
        live_seconds.append(time.perf_counter() - start)
        start = time.perf_counter()
        env.step(actions)
        whole_seconds.append(time.perf_counter() - start)
        start = time.perf_counter()
        cartpole.step(cartpole_actions)
        cartpole_seconds.append(time.perf_counter() - start)
    for closing in (env, cartpole, one_env):
        closing.close()

    def per_env_step(seconds: list[float]) -> float:
        return float(np.median(seconds)) / n_envs * 1e9

    prefixes = [per_env_step(seconds) for seconds in prefix_seconds]
    whole = per_env_step(whole_seconds)
    stages_ns = {STAGES[0]: prefixes[0]}
    for k in range(1, len(STAGES)):
        stages_ns[STAGES[k]] = prefixes[k] - prefixes[k - 1]
    python = float(np.median(python_seconds)) / n_envs * 1e9
    live = per_env_step(live_seconds)
    stages_ns[COLDER] = live - prefixes[-1]
    stages_ns[PYTHON] = python
    stages_ns[REMAINDER] = whole - live - python
    return StageTable(filter_name, n_envs, rounds, stages_ns, whole, per_env_step(cartpole_seconds))


def print_stage_table(table: StageTable) -> None:
    """The table of one filter at one N, each stage with its share of the whole step."""
    print(f"\n{table.filter}, N = {table.n_envs} (one thread, medians of {table.rounds} rounds)")
    width = max(len(name) for name in [*table.stages_ns, "whole env.step"])
    print(f"  {'stage':<{width}}  ns/env-step  share")
    for name, ns in table.stages_ns.items():
        print(f"  {name:<{width}}  {ns:11.1f}  {100.0 * ns / table.whole_ns:4.0f}%")
    print(f"  {'whole env.step':<{width}}  {table.whole_ns:11.1f}  100%")
    print(
        f"  CartPoleVectorEnv.step, same N: {table.cartpole_vector_ns:.1f} ns/env-step; "
        f"ours {table.rate_ratio:.2f}x its rate on one thread"
    )


def main(argv: list[str] | None = None) -> list[StageTable]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--filters", nargs="+", default=["harmonic"])
    parser.add_argument("--sizes", nargs="+", type=int, default=[1024])
    parser.add_argument("--rounds", type=int, default=200, help="timed rounds (default 200)")
    parser.add_argument("--warmup", type=int, default=200, help="steps before timing")
    parser.add_argument("--json", type=Path, help="also write the tables as JSON")
    args = parser.parse_args(argv)
    for name, value in (("--rounds", args.rounds), ("--warmup", args.warmup)):
        if value < 1:
            parser.error(f"{name}={value} is invalid: must be >= 1")
    for size in args.sizes:
        if size < 1:
            parser.error(f"--sizes {size} is invalid: every N must be >= 1")
    machine = describe_machine()
    print(f"machine: {machine_line(machine)}")
    tables = []
    for filter_name in args.filters:
        for size in args.sizes:
            table = measure_stages(filter_name, size, args.rounds, args.warmup)
            print_stage_table(table)
            tables.append(table)
    if args.json is not None:
        payload = {
            "machine": machine,
            "arguments": {key: str(value) for key, value in vars(args).items()},
            "tables": [{**asdict(table), "rate_ratio": table.rate_ratio} for table in tables],
        }
        temporary = args.json.with_name(args.json.name + ".partial")
        temporary.write_text(json.dumps(payload, indent=2))
        temporary.replace(args.json)
    return tables


if __name__ == "__main__":
    main()
