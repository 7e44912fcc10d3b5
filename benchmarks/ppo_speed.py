"""How much of SB3 PPO's learn time is env stepping, on SharedControl-v1 and on Pendulum-v1.

In one run, for each env: PPO ([64, 64] MLP, torch threads 1 unless --threads, numba threads
1) learns for --steps environment steps with N parallel envs while the time spent inside the
VecEnv's ``step_wait`` is counted. Prints wall time, CPU time, env-step time and its share of
learn time, and the env stepping rate alone (random actions, no learning) for the batched
adapter (:class:`agents.sb3.SB3VecEnv`) and for SB3's DummyVecEnv over N single envs.

    python benchmarks/ppo_speed.py --steps 50000 --num-envs 16
    python benchmarks/ppo_speed.py --steps 100000 --num-envs 64
"""

from __future__ import annotations

import argparse
import time
import warnings

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper

import shared_env
from agents.sb3 import SB3VecEnv
from agents.training import choose_threads
from shared_env.analysis.machine import machine_line


class StepTimer(VecEnvWrapper):
    """Counts the wall time spent in the wrapped VecEnv's ``step_async`` + ``step_wait``."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self.seconds = 0.0
        self.steps = 0

    def reset(self):
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        start = time.perf_counter()
        self.venv.step_async(actions)
        self.seconds += time.perf_counter() - start

    def step_wait(self):
        start = time.perf_counter()
        result = self.venv.step_wait()
        self.seconds += time.perf_counter() - start
        self.steps += self.venv.num_envs
        return result


def learn_profile(venv: VecEnv, steps: int, seed: int) -> dict[str, float]:
    """Wall/CPU time of ``PPO.learn`` and the share of it spent stepping the env."""
    timed = StepTimer(venv)
    model = PPO(
        "MlpPolicy",
        timed,
        n_steps=256,
        batch_size=1024,
        n_epochs=10,
        policy_kwargs={"net_arch": [64, 64]},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    wall0, cpu0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=steps)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    return {
        "steps": model.num_timesteps,
        "wall_s": wall,
        "cpu_s": cpu,
        "env_s": timed.seconds,
        "env_share": timed.seconds / wall,
        "steps_per_s": model.num_timesteps / wall,
    }


def stepping_rate(venv: VecEnv, steps: int, seed: int) -> float:
    """Env steps per second under uniform random actions (no learning)."""
    rng = np.random.default_rng(seed)
    venv.reset()
    n = venv.num_envs
    start = time.perf_counter()
    for _ in range(steps // n):
        venv.step(rng.uniform(-1, 1, size=(n, 1)).astype(np.float32))
    return (steps // n) * n / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=50_000, help="PPO steps per env")
    parser.add_argument("--num-envs", type=int, default=16, help="parallel envs")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--seed", type=int, default=0, help="seed")
    args = parser.parse_args(argv)
    choose_threads(args.threads)
    warnings.simplefilter("ignore", shared_env.GuaranteeWarning)
    n = args.num_envs
    config = {"guarantees": "ignore"}

    def single_envs():
        return DummyVecEnv([lambda: gym.make(shared_env.ENV_ID, config=config) for _ in range(n)])

    # Compile and warm up once, outside the timings.
    stepping_rate(SB3VecEnv(n, config=config, seed=args.seed), 2 * n, args.seed)
    batched_rate = stepping_rate(SB3VecEnv(n, config=config, seed=args.seed), 200 * n, args.seed)
    dummy_rate = stepping_rate(single_envs(), 200 * n, args.seed)
    shared = learn_profile(SB3VecEnv(n, config=config, seed=args.seed), args.steps, args.seed)
    pendulum = learn_profile(
        DummyVecEnv([lambda: gym.make("Pendulum-v1") for _ in range(n)]), args.steps, args.seed
    )
    print(f"machine: {machine_line()}")
    print(f"torch threads {torch.get_num_threads()}, {n} envs, {args.steps} PPO steps each\n")
    print(f"{'env':<26}{'steps/s':>10}{'wall s':>9}{'CPU s':>9}{'env s':>8}{'env share':>11}")
    for name, row in (
        ("SharedControl (SB3VecEnv)", shared),
        ("Pendulum-v1 (DummyVecEnv)", pendulum),
    ):
        print(
            f"{name:<26}{row['steps_per_s']:>10.0f}{row['wall_s']:>9.1f}{row['cpu_s']:>9.1f}"
            f"{row['env_s']:>8.2f}{100 * row['env_share']:>10.1f}%"
        )
    print(
        f"\nlearn-time ratio SharedControl / Pendulum: {shared['wall_s'] / pendulum['wall_s']:.2f}"
    )
    print(
        f"env stepping alone (random actions): SB3VecEnv {batched_rate:,.0f} steps/s, "
        f"DummyVecEnv of single envs {dummy_rate:,.0f} steps/s "
        f"(x{batched_rate / dummy_rate:.1f})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
