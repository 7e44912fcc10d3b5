"""Evaluate operators (PPO surrogates and scripted ones) over seeded episodes, filter OFF and ON.

For each operator: success / collision / out-of-bounds / timeout rates with the filter OFF and
ON (default gains, k_a2 = 1.2 > U_h/2); adversaries also against k_a2 = 0.8 < U_h/2. The
lean-on-the-filter gap is success ON minus success OFF. Every number has its 95% confidence
interval (Wilson for rates). Episodes run on the batched env; every
operator meets the same seeded episodes.

Writes <out>/evaluation.csv, <out>/evaluation.md and <out>/evaluation.json (the settings).

    shared-env evaluate --out agents/models
    shared-env evaluate --operators ppo-cooperative goal-seeking --episodes 500
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import shared_env
from agents import OPERATORS, PPO_MODELS, make_operator
from agents.evaluation import TABLE_NOTE, evaluation_rows, markdown_table
from shared_env.analysis.io import atomic_write_text, write_csv, write_json
from shared_env.analysis.paths import argument_type, output_folder
from shared_env.cli.common import CommandParser, model_file, operator_name, require, scenario_name
from shared_env.config import EnvConfig, overrides_from_text

ADVERSARIES = {"ppo-adversary", "ppo-adversary-natural", "worst-case", "persistent-turn"}
DEFAULT_OPERATORS = [*PPO_MODELS, "goal-seeking", "worst-case", "persistent-turn"]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = CommandParser(
        prog="shared-env evaluate",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--operators",
        nargs="+",
        type=operator_name,
        default=None,
        help=f"operator names (default: {' '.join(DEFAULT_OPERATORS)}, or none with --model); "
        f"one of {sorted(OPERATORS)}",
    )
    parser.add_argument("--episodes", type=int, default=200, help="episodes per condition")
    parser.add_argument("--seed", type=int, default=100_000, help="first episode seed")
    parser.add_argument(
        "--model",
        action="append",
        default=[],
        metavar="PATH",
        type=model_file,
        help="a stable-baselines3 PPO .zip (shared-env train) evaluated as the operator named "
        "by its file stem (repeatable; with --operators, those as well)",
    )
    parser.add_argument(
        "--trust-model",
        action="store_true",
        help="let --model unpickle entries acting does not need (only for files you trust)",
    )
    parser.add_argument(
        "--adversary-model",
        action="store_true",
        help="evaluate the --model files also against k_a2 = 0.8 < U_h/2, as adversaries",
    )
    parser.add_argument(
        "--scenario",
        default="paper-room",
        type=scenario_name,
        help="evaluation scenario: a name or a scenario file (.toml/.yaml)",
    )
    parser.add_argument(
        "--out",
        default="runs/evaluation",
        type=argument_type(output_folder, "--out"),
        help="output folder",
    )
    parser.add_argument(
        "--config",
        default=None,
        help="JSON overrides or a .json/.toml/.yaml file, applied in every condition",
    )
    parser.add_argument("--threads", type=int, default=1, help="torch threads for PPO policies")
    return parser.parse_args(argv)


def model_operators(paths: list[str], trust: bool, adversary: bool) -> dict[str, tuple]:
    """The --model files as operators, named by their file stems."""
    from agents.sb3 import PPOOperator

    operators: dict[str, tuple] = {}
    for path in paths:
        name = Path(path).stem
        if name in operators:
            raise ValueError(f"--model={path!r} is invalid: another model is named {name!r}")
        try:
            operators[name] = (PPOOperator(path, trust=trust), adversary)
        except ValueError as error:
            raise ValueError(f"--model={path!r}: {error}") from error
    return operators


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.episodes < 1:
        raise SystemExit(f"--episodes={args.episodes} is invalid: must be >= 1")
    default = [] if args.model else DEFAULT_OPERATORS
    names = default if args.operators is None else args.operators
    if args.model or any(name.startswith("ppo-") for name in names):
        require("shared-env evaluate", "stable_baselines3", "torch")
        import torch

        torch.set_num_threads(args.threads)
    overrides = overrides_from_text(args.config)
    try:
        config = EnvConfig.from_mapping({**overrides, "guarantees": "ignore"})
        operators = {
            name: (make_operator(name, config=config), name in ADVERSARIES) for name in names
        }
        operators.update(model_operators(args.model, args.trust_model, args.adversary_model))
    except ValueError as error:
        raise SystemExit(str(error)) from error
    args.operators = list(operators)
    rows = evaluation_rows(operators, args.episodes, args.seed, args.scenario, config=overrides)
    table = markdown_table(rows)
    print(table)
    out = Path(args.out)
    write_csv(out / "evaluation.csv", rows)
    atomic_write_text(
        out / "evaluation.md",
        f"# Operator evaluation on {args.scenario}\n\n{args.episodes} seeded episodes per row "
        f"(seeds {args.seed}..{args.seed + args.episodes - 1}). {TABLE_NOTE}\n\n" + table,
    )
    write_json(
        out / "evaluation.json",
        {
            "operators": args.operators,
            "models": args.model,
            "episodes": args.episodes,
            "seed": args.seed,
            "scenario": args.scenario,
            "config": overrides,
            "command": " ".join(
                ["shared-env", "evaluate", *(argv if argv is not None else sys.argv[1:])]
            ),
            "shared_env_version": shared_env.__version__,
        },
    )
    print(f"wrote {out / 'evaluation.csv'}, {out / 'evaluation.md'} and {out / 'evaluation.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
