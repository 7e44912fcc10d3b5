"""Instructions per env-step of SharedControl-v1 beside CartPoleVectorEnv, counted by valgrind.

    python benchmarks/instruction_count.py                    # harmonic filter, N = 1024
    python benchmarks/instruction_count.py --filters harmonic none cbf --sizes 64 1024
    python benchmarks/instruction_count.py --json counts.json # the table as JSON too
    git worktree add /tmp/old REV && python benchmarks/instruction_count.py --tree /tmp/old

Rates measured in seconds on shared machines move by up to 2x between windows (docs/speed.md).
The count of instructions a step executes does not, whatever else the machine is doing: two runs
of the same tree gave the same count for the compiled kernel and libm to the instruction, and
for the rest and CartPoleVectorEnv (Python and NumPy, whose share varies a little) within 0.6%.
So it is the figure by which to compare two versions of the kernel when a change is worth a few
percent (``--tree`` counts another checkout, such as a git worktree of an older revision), and
its ratio to CartPoleVectorEnv's count says how much work an env-step is beside CartPole's. A
count is not a rate: instructions differ in cost (libm's calls above all), and the vector env's
second thread does not show in it.

Method. Each count runs a child process (this file with ``--child``) under
``valgrind --tool=callgrind`` twice: once with ``--warmup`` steps, once with ``--warmup`` +
``--steps`` steps. The difference, divided by ``--steps`` x N, is the count per env-step, so
startup, imports, loading the compiled kernel, the reset and the warm-up fall out. Our vector env
steps serially (``parallel=False``): a parallel step's count would include the threads' polling,
which depends on timing. Actions are constant (straight ahead; 0 for CartPole), with autoreset,
as in step_speed.py. Our count is split by where the instructions ran: the compiled kernel
(numba's machine code, which lies in no object file), libm, and the rest (Python, NumPy,
gymnasium).

Valgrind cannot run AVX-512 instructions, so the children compile the kernel for this CPU
without them (``NUMBA_CPU_NAME`` and ``NUMBA_CPU_FEATURES``): once, outside valgrind (about two
minutes the first time for a tree), after which the children under valgrind load it from the
kernel's cache. On a CPU with AVX-512 the count is therefore that build's, which can differ a
little from the build a plain run uses. Needs valgrind (``apt-get install valgrind``); a count
takes a few minutes, as valgrind runs Python about 50 times slower.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

import shared_env

#: CPU features that valgrind cannot run: dropped from the children's kernel build.
VALGRIND_UNSUPPORTED = ("avx512", "evex512", "avx10", "amx", "vaes", "vpclmulqdq", "gfni")

#: Where instructions ran, by the object file that holds the code.
KERNEL = "kernel"
LIBM = "libm"
OTHER = "other"


@dataclass
class Count:
    """Instructions per env-step of one measurement, in all and by where they ran."""

    measurement: str
    total: float
    parts: dict[str, float]


def child_environment(tree: str | None) -> dict[str, str]:
    """The children's environment: a fixed hash seed, OpenBLAS on one thread (its idle threads
    spin, and their instructions would be counted), a kernel valgrind can run
    (:func:`host_valgrind_cpu`), and, with ``tree``, that checkout's ``shared_env`` first on
    the import path."""
    environment = dict(os.environ, PYTHONHASHSEED="0", OPENBLAS_NUM_THREADS="1")
    environment.update(host_valgrind_cpu())
    if tree is not None:
        environment["PYTHONPATH"] = os.pathsep.join(
            [str(Path(tree).resolve())] + [p for p in [os.environ.get("PYTHONPATH")] if p]
        )
    return environment


def valgrind_cpu(features: dict[str, bool], name: str) -> dict[str, str]:
    """``NUMBA_CPU_NAME`` and ``NUMBA_CPU_FEATURES`` for a kernel that valgrind can run: this
    CPU's features (``llvmlite.binding.get_host_cpu_features()``) with those of
    VALGRIND_UNSUPPORTED switched off explicitly, so the CPU name cannot bring them back."""
    flags = []
    for feature, enabled in sorted(features.items()):
        unsupported = feature.startswith(VALGRIND_UNSUPPORTED)
        flags.append(("+" if enabled and not unsupported else "-") + feature)
    return {"NUMBA_CPU_NAME": name, "NUMBA_CPU_FEATURES": ",".join(flags)}


def host_valgrind_cpu() -> dict[str, str]:
    """:func:`valgrind_cpu` of this machine's CPU."""
    import llvmlite.binding as llvm  # noqa: PLC0415 - numba's dependency, only needed here

    return valgrind_cpu(dict(llvm.get_host_cpu_features()), llvm.get_host_cpu_name())


def object_costs(path: Path) -> dict[str, int]:
    """Instructions executed in each object file (self cost, calls excluded) of a callgrind
    output file; code in no object file (compiled at run time) is under ``"???"``.

    Reads callgrind's format: ``ob=`` names the object of the cost lines that follow, with
    names compressed as ``(id) name`` on first use and ``(id)`` after (``cob=`` shares the ids);
    the cost line after a ``calls=`` line is the call's inclusive cost, which is the callee's
    own and is counted there."""
    names: dict[str, str] = {}
    costs: dict[str, int] = {}
    current = "???"
    call_cost_next = False
    with open(path) as handle:
        for line in handle:
            head = line[:1]
            if head.isdigit() or head in "+-*":
                if call_cost_next:
                    call_cost_next = False
                    continue
                fields = line.split()
                if len(fields) >= 2:
                    costs[current] = costs.get(current, 0) + int(fields[1])
            elif line.startswith(("ob=", "cob=")):
                key, _, value = line.rstrip("\n").partition("=")
                value = value.strip()
                if value.startswith("("):
                    ident, _, rest = value.partition(")")
                    ident += ")"
                    rest = rest.strip()
                    if rest:
                        names[ident] = rest
                    value = names.get(ident, rest or ident)
                if key == "ob":
                    current = value
            elif line.startswith("calls="):
                call_cost_next = True
    return costs


def where(obj: str) -> str:
    """:data:`KERNEL`, :data:`LIBM` or :data:`OTHER` for an object file of callgrind's output."""
    if obj == "???":
        return KERNEL
    if os.path.basename(obj).startswith("libm."):
        return LIBM
    return OTHER


def by_place(costs: dict[str, int]) -> dict[str, int]:
    """:func:`object_costs` summed by :func:`where`."""
    parts = dict.fromkeys((KERNEL, LIBM, OTHER), 0)
    for obj, cost in costs.items():
        parts[where(obj)] += cost
    return parts


def per_env_step(short: dict[str, int], long: dict[str, int], steps: int, n: int) -> dict:
    """Instructions per env-step from the counts of a run and of a run ``steps`` steps longer."""
    return {key: (long[key] - short[key]) / (steps * n) for key in long}


def child_command(args: argparse.Namespace, which: str, n: int, steps: int, name: str) -> list:
    """The command of a child that makes ``steps`` steps of ``which`` (ours or cartpole)."""
    return [
        sys.executable, __file__, "--child", which, "--child-n", str(n),
        "--child-steps", str(steps), "--filters", name, "--scenario", args.scenario,
    ]  # fmt: skip


def counted(command: list, environment: dict[str, str], folder: Path, label: str) -> dict:
    """Instructions by place (:func:`by_place`) of ``command`` run under callgrind."""
    out = folder / f"{label}.callgrind"
    valgrind = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}"]
    done = subprocess.run(
        valgrind + command, env=environment, capture_output=True, text=True, check=False
    )
    if done.returncode != 0:
        raise RuntimeError(f"{label}: valgrind exited {done.returncode}:\n{done.stderr[-2000:]}")
    return by_place(object_costs(out))


def count_pair(
    args: argparse.Namespace,
    which: str,
    n: int,
    name: str,
    environment: dict[str, str],
    folder: Path,
) -> dict:
    """Instructions per env-step of one env (``which``: ours or cartpole), by place."""
    short, long = args.warmup, args.warmup + args.steps
    label = f"{which}-{name}-{n}"
    commands = [child_command(args, which, n, steps, name) for steps in (short, long)]
    with ThreadPoolExecutor(2) as pool:
        runs = list(
            pool.map(lambda k: counted(commands[k], environment, folder, f"{label}-{k}"), range(2))
        )
    return per_env_step(runs[0], runs[1], args.steps, n)


def run_child(args: argparse.Namespace) -> None:
    """A child's steps (no output): ours or CartPoleVectorEnv, reset, then ``--child-steps``."""
    warnings.simplefilter("ignore")
    n = args.child_n
    if args.child == "ours":
        env = gym.make_vec(
            shared_env.ENV_ID,
            num_envs=n,
            vectorization_mode="vector_entry_point",
            scenario=args.scenario,
            filter=args.filters[0],
            parallel=False,
        )
        actions = np.zeros((n, 1), dtype=np.float32)
    else:
        env = CartPoleVectorEnv(num_envs=n)
        actions = np.zeros(n, dtype=np.int64)
    env.reset(seed=0)
    for _ in range(args.child_steps):
        env.step(actions)
    env.close()


def print_table(counts: list[Count], neighbour: dict[int, float]) -> None:
    print(
        f"\n{'measurement':<28} {'instr/env-step':>14} {'kernel':>8} {'libm':>6} {'other':>6}"
        f" {'CartPoleVectorEnv':>18} {'ours/CartPole':>14}"
    )
    for count in counts:
        n = int(count.measurement.rsplit("=", 1)[1])
        parts = count.parts
        print(
            f"{count.measurement:<28} {count.total:>14,.0f} {parts[KERNEL]:>8,.0f}"
            f" {parts[LIBM]:>6,.0f} {parts[OTHER]:>6,.0f} {neighbour[n]:>18,.0f}"
            f" {count.total / neighbour[n]:>13.2f}x"
        )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--sizes", type=int, nargs="+", default=[1024])
    parser.add_argument("--filters", nargs="+", default=["harmonic"])
    parser.add_argument("--scenario", default="paper-room")
    parser.add_argument("--warmup", type=int, default=20, help="steps before the counted ones")
    parser.add_argument("--steps", type=int, default=20, help="steps counted")
    parser.add_argument("--json", help="write the table to this JSON file too")
    parser.add_argument("--tree", help="count this checkout's shared_env instead of this one's")
    parser.add_argument("--child", choices=["ours", "cartpole"], help=argparse.SUPPRESS)
    parser.add_argument("--child-n", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--child-steps", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        run_child(args)
        return
    if shutil.which("valgrind") is None:
        sys.exit("instruction_count.py needs valgrind: apt-get install valgrind")
    if args.steps < 1 or args.warmup < 0:
        sys.exit(f"--steps={args.steps} must be >= 1 and --warmup={args.warmup} >= 0")

    if args.tree is not None and not (Path(args.tree) / "shared_env").is_dir():
        sys.exit(f"--tree={args.tree!r} is not a checkout of shared_env (no shared_env/ in it)")
    environment = child_environment(args.tree)
    # Here, not at the top: a child may import an older tree's shared_env (--tree).
    from shared_env.analysis.io import write_json  # noqa: PLC0415
    from shared_env.analysis.machine import describe_machine, machine_line  # noqa: PLC0415

    machine = describe_machine()
    print(f"machine: {machine_line(machine)}")
    print(f"shared_env from {args.tree or os.path.dirname(os.path.dirname(shared_env.__file__))}")
    print(f"Compiling the kernel for valgrind ({environment['NUMBA_CPU_NAME']} without AVX-512)")
    subprocess.run(child_command(args, "ours", 1, 1, args.filters[0]), env=environment, check=True)
    counts: list[Count] = []
    neighbour: dict[int, float] = {}
    with tempfile.TemporaryDirectory(prefix="instruction_count-") as folder:
        for n in args.sizes:
            print(f"Counting CartPoleVectorEnv N={n} under valgrind (a few minutes)", flush=True)
            cartpole = count_pair(args, "cartpole", n, args.filters[0], environment, Path(folder))
            neighbour[n] = sum(cartpole.values())
            for name in args.filters:
                print(f"Counting {name} N={n} under valgrind (a few minutes)", flush=True)
                ours = count_pair(args, "ours", n, name, environment, Path(folder))
                counts.append(Count(f"{name}: vector N={n}", sum(ours.values()), ours))
    print_table(counts, neighbour)
    if args.json:
        out = {
            "cpu": environment["NUMBA_CPU_NAME"],
            "machine": machine,
            "warmup": args.warmup,
            "steps": args.steps,
            "scenario": args.scenario,
            "tree": args.tree,
            "table": [asdict(count) for count in counts],
            "CartPoleVectorEnv": neighbour,
        }
        write_json(args.json, out)


if __name__ == "__main__":
    main()
