"""Env-steps per second of SharedControl-v0 beside gymnasium's CartPole, measured in the same run.

    python benchmarks/step_speed.py            # single env + vector env at N = 1, 64, 1024, 8192
    python benchmarks/step_speed.py --quick    # shorter runs

Each pair (ours, the neighbour) is measured back to back, ``--repeats`` times, and the best rate
of each is kept: these machines are noisy, so the ratio is the figure to read. The single env
goes through ``gymnasium.make`` (with its wrappers) for both; the vector env is
``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")`` against CartPoleVectorEnv.
Actions are constant (0 for CartPole, straight ahead for SharedControl), so both envs reset as
their episodes end.
"""

from __future__ import annotations

import argparse
import time
import warnings

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

import shared_env


def single_rate(env: gym.Env, action, seconds: float) -> float:
    """Steps per second of a single env (resets counted inside the timing)."""
    env.reset(seed=0)
    for _ in range(100):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(200):
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        steps += 200
    return steps / (time.perf_counter() - start)


def vector_rate(env, actions, seconds: float) -> float:
    """Env-steps per second of a vector env (autoreset inside the timing)."""
    env.reset(seed=0)
    for _ in range(3):
        env.step(actions)
    calls = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        env.step(actions)
        calls += 1
    return calls * env.num_envs / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=2.0, help="timing window per measurement")
    parser.add_argument(
        "--repeats", type=int, default=3, help="back-to-back pairs per row (best kept)"
    )
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024, 8192])
    parser.add_argument("--scenario", default="paper-room")
    parser.add_argument("--quick", action="store_true", help="0.5 s windows, 2 repeats")
    args = parser.parse_args()
    if args.quick:
        args.seconds, args.repeats = 0.5, 2
    warnings.simplefilter("ignore", shared_env.GuaranteeWarning)

    rows = []
    cartpole = gym.make("CartPole-v1")
    ours = gym.make(shared_env.ENV_ID, scenario=args.scenario)
    straight = np.zeros(1, dtype=np.float32)
    best_ours = best_theirs = 0.0
    for _ in range(args.repeats):
        best_ours = max(best_ours, single_rate(ours, straight, args.seconds))
        best_theirs = max(best_theirs, single_rate(cartpole, 0, args.seconds))
    rows.append(("single env (gymnasium.make)", "CartPole-v1", best_ours, best_theirs))

    for n in args.sizes:
        theirs_env = CartPoleVectorEnv(num_envs=n)
        ours_env = gym.make_vec(
            shared_env.ENV_ID,
            num_envs=n,
            vectorization_mode="vector_entry_point",
            scenario=args.scenario,
        )
        best_ours = best_theirs = 0.0
        for _ in range(args.repeats):
            best_ours = max(
                best_ours, vector_rate(ours_env, np.zeros((n, 1), dtype=np.float32), args.seconds)
            )
            best_theirs = max(
                best_theirs, vector_rate(theirs_env, np.zeros(n, dtype=np.int64), args.seconds)
            )
        rows.append((f"vector env N={n}", "CartPoleVectorEnv", best_ours, best_theirs))
        ours_env.close()
        theirs_env.close()

    print(f"SharedControl-v0 ({args.scenario}) env-steps/s beside its neighbour, same run")
    print(f"{'measurement':<30}{'ours':>14}{'neighbour':>20}{'rate':>14}{'ratio':>9}")
    for name, neighbour, rate_ours, rate_theirs in rows:
        ratio = rate_ours / rate_theirs
        print(f"{name:<30}{rate_ours:>14,.0f}{neighbour:>20}{rate_theirs:>14,.0f}{ratio:>8.2f}x")


if __name__ == "__main__":
    main()
