"""Headless episodes of a scenario with a chosen operator and safety filter.

Prints one row per episode (steps, collision, success, R_m of Eq. 29, least clearance, mean k_s,
time in M_d) and writes the table as CSV next to the configuration that produced it.

    python scripts/rollout.py --scenario paper-room --operator worst-case --filter harmonic
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import gymnasium as gym

import shared_env
from agents import OPERATORS, make_operator
from shared_env.io import write_csv, write_json
from shared_env.metrics import CORE_METRICS, episode_summary, format_table
from shared_env.rollout import run_episode


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--scenario", default="paper-room", help=f"one of {sorted(shared_env.list_scenarios())}"
    )
    parser.add_argument("--start", default=None, help="named start (paper-single: Z1, Z2, Z3)")
    parser.add_argument("--operator", default="goal-seeking", help=f"one of {sorted(OPERATORS)}")
    parser.add_argument("--filter", default="harmonic", help=f"one of {shared_env.list_filters()}")
    parser.add_argument(
        "--episodes", type=int, default=10, help="number of episodes (seeds seed..seed+n-1)"
    )
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument("--config", default=None, help="JSON overrides or a .json/.toml/.yaml file")
    parser.add_argument("--out", default="runs/rollout", help="output folder")
    return parser.parse_args(argv)


def load_overrides(text: str | None) -> dict:
    """Config overrides from a JSON string or a file path."""
    if text is None:
        return {}
    path = Path(text)
    if path.suffix.lower() in (".json", ".toml", ".yaml", ".yml") and path.exists():
        return shared_env.load_config(path).to_dict()
    return json.loads(text)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.episodes < 1:
        raise SystemExit(f"--episodes={args.episodes} is invalid: must be >= 1")
    overrides = load_overrides(args.config)
    scenario = shared_env.make_scenario(args.scenario)
    if args.start is not None:
        scenario = scenario.with_start(args.start)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", shared_env.GuaranteeWarning)
        env = gym.make(shared_env.ENV_ID, scenario=scenario, filter=args.filter, config=overrides)
    for warning in caught:
        print(f"note: {warning.message}", file=sys.stderr)
    base = env.unwrapped
    operator = make_operator(
        args.operator, **({"u_h_max": base.config.U_h} if args.operator == "goal-seeking" else {})
    )
    rows = []
    for k in range(args.episodes):
        seed = args.seed + k
        trajectory = run_episode(env, operator, seed=seed)
        rows.append({"episode": k, "seed": seed, **episode_summary(trajectory, base.config.dt)})
    env.close()
    print(format_table(rows, ["episode", "seed", *CORE_METRICS]))
    out = Path(args.out)
    write_csv(out / "episodes.csv", rows)
    write_json(
        out / "config.json",
        {
            "scenario": scenario.to_dict(),
            "filter": args.filter,
            "operator": args.operator,
            "episodes": args.episodes,
            "seed": args.seed,
            "config": base.config.to_dict(),
            "shared_env_version": shared_env.__version__,
        },
    )
    print(f"\nwrote {out / 'episodes.csv'} and {out / 'config.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
