"""Evaluate operators (PPO surrogates and scripted ones) over seeded episodes, filter OFF and ON.

For each operator: success / collision / out-of-bounds / timeout rates with the filter OFF and
ON (default gains, k_a2 = 1.2 > U_h/2); adversaries also against k_a2 = 0.8 < U_h/2. The
lean-on-the-filter gap is success ON minus success OFF. Episodes run on the batched env; every
operator meets the same seeded episodes.

Writes <out>/evaluation.csv, <out>/evaluation.md and <out>/evaluation.json (the settings).

With --heldout SCENARIO ...: every operator on each of those scenarios, on seeds no training
used, every rate with its 95% Wilson interval and the gap with Newcombe's interval; each row
says whether the scenario itself was held out (read from the model's training record). Writes
<out>/heldout.csv, <out>/heldout.md and <out>/heldout.json.

With --likeness: the human-likeness measures of every operator (agents/likeness.py: input
bandwidth, jerk, reaction latency on entering M_h, time to target) behind the harmonic filter,
and of the recorded sessions given with --sessions. Writes <out>/likeness.csv, likeness.md and
likeness.png.

    python scripts/evaluate_operator.py --out agents/models
    python scripts/evaluate_operator.py --operators ppo-cooperative goal-seeking --episodes 500
    python scripts/evaluate_operator.py --heldout paper-room random --episodes 1000 \
        --seed 200000 --out agents/models
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import shared_env
from agents import MODELS_DIR, OPERATORS, PPO_MODELS, make_operator
from agents.evaluation import (
    OUTCOMES,
    evaluation_rows,
    heldout_markdown,
    heldout_rows,
    markdown_table,
    training_scenarios,
)
from shared_env.analysis.io import atomic_write_text, write_csv, write_json
from shared_env.analysis.paths import argument_type, output_folder
from shared_env.config import EnvConfig, overrides_from_text

ADVERSARIES = {"ppo-adversary", "ppo-adversary-natural", "worst-case", "persistent-turn"}
DEFAULT_OPERATORS = [*PPO_MODELS, "goal-seeking", "worst-case", "persistent-turn"]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--operators",
        nargs="+",
        default=DEFAULT_OPERATORS,
        help=f"operator names (default: {' '.join(DEFAULT_OPERATORS)}); one of {sorted(OPERATORS)}",
    )
    parser.add_argument("--episodes", type=int, default=200, help="episodes per condition")
    parser.add_argument("--seed", type=int, default=100_000, help="first episode seed")
    parser.add_argument("--scenario", default="paper-room", help="evaluation scenario")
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
    parser.add_argument("--likeness", action="store_true", help="measure human-likeness")
    parser.add_argument(
        "--sessions", nargs="*", default=[], help="recorded session files (--likeness)"
    )
    parser.add_argument(
        "--heldout",
        nargs="+",
        default=None,
        help="scenarios of the held-out evaluation (with 95%% intervals)",
    )
    return parser.parse_args(argv)


def trained_on(names: list[str]) -> dict[str, list[str]]:
    """Scenarios each shipped model was trained on, from its training record."""
    found = {}
    for name in names:
        stem = PPO_MODELS.get(name)
        record = MODELS_DIR / f"{stem}.json"
        if stem is None or not record.is_file():
            continue
        found[name] = training_scenarios(json.loads(record.read_text()))
    return found


def heldout(
    args: argparse.Namespace,
    operators: dict[str, tuple[object, bool]],
    overrides: dict[str, object],
    argv: list[str] | None,
) -> int:
    """The held-out evaluation: rows with intervals over ``args.heldout`` scenarios."""
    rows = heldout_rows(
        operators,
        args.heldout,
        trained_on(list(operators)),
        args.episodes,
        args.seed,
        config=overrides,
    )
    table = heldout_markdown(rows)
    print(table)
    out = Path(args.out)
    write_csv(out / "heldout.csv", rows)
    atomic_write_text(
        out / "heldout.md",
        f"# Held-out evaluation\n\n{args.episodes} seeded episodes per row (seeds {args.seed}.."
        f"{args.seed + args.episodes - 1}, none used in training); rates with 95% Wilson "
        "intervals; lean_on_filter_gap = success with the filter ON (k_a2 = 1.2) minus success "
        "with it OFF, with Newcombe's 95% interval (conservative: both conditions meet the same "
        "episodes). held_out: `scenario` = the operator never trained on that scenario, `seeds` "
        "= trained on the scenario but not on these seeds, `-` = not trained.\n\n" + table,
    )
    write_json(
        out / "heldout.json",
        {
            "operators": args.operators,
            "scenarios": args.heldout,
            "episodes": args.episodes,
            "seed": args.seed,
            "config": overrides,
            "command": " ".join(
                ["python", "scripts/evaluate_operator.py", *(argv or sys.argv[1:])]
            ),
            "shared_env_version": shared_env.__version__,
        },
    )
    print(f"wrote {out / 'heldout.csv'}, {out / 'heldout.md'} and {out / 'heldout.json'}")
    return 0


def likeness(
    args: argparse.Namespace,
    operators: dict[str, tuple[object, bool]],
    overrides: dict[str, object],
    argv: list[str] | None,
) -> int:
    """The human-likeness table and figure of the operators and the sessions."""
    from agents.likeness import (
        TABLE_COLUMNS,
        likeness_figure,
        measures,
        operator_signals,
        session_signals,
    )
    from shared_env.analysis.session import Session

    config = {**overrides, "guarantees": "ignore"}
    dt = EnvConfig.from_mapping(config).dt
    table = []
    for name, (operator, _) in operators.items():
        signals = operator_signals(operator, args.episodes, args.seed, args.scenario, config=config)
        table.append({"operator": name, "source": "simulated", **measures(signals, dt)})
    by_source: dict[str, list] = {}
    for path in args.sessions:
        session = Session.load(path)
        source = str(session.meta.get("source", "recorded session"))
        by_source.setdefault(source, []).append(session)
    for source, sessions in by_source.items():
        signals = [session_signals(s.steps) for s in sessions]
        step_dt = sessions[0].make_config().dt
        label = "sessions: " + source.split(":")[0]
        table.append({"operator": label, "source": source, **measures(signals, step_dt)})
    columns = list(TABLE_COLUMNS)
    text = markdown_table(table, columns)
    print(text)
    out = Path(args.out)
    write_csv(out / "likeness.csv", [{c: row[c] for c in columns} for row in table])
    atomic_write_text(
        out / "likeness.md",
        f"# Human-likeness of the operators' inputs\n\n{args.episodes} seeded episodes per "
        f"operator on {args.scenario} behind the harmonic filter (seeds {args.seed}..), and the "
        "recorded sessions. bandwidth_hz: frequency below which 90% of the power of u_h lies "
        "(episode median); jerk_rms: RMS of d^2 u_h/dt^2 (rad/s^3); latency_s: median time from "
        "entering M_h to the first change of u_h by more than 0.05 rad/s (no_reaction: share of "
        "entries with none); time_to_target: successful episodes' duration (s).\n\n" + text,
    )
    likeness_figure(table, out / "likeness.png")
    write_json(
        out / "likeness.json",
        {
            "operators": args.operators,
            "sessions": args.sessions,
            "episodes": args.episodes,
            "seed": args.seed,
            "scenario": args.scenario,
            "config": overrides,
            "command": " ".join(
                ["python", "scripts/evaluate_operator.py", *(argv or sys.argv[1:])]
            ),
            "shared_env_version": shared_env.__version__,
        },
    )
    print(f"wrote {out / 'likeness.csv'}, {out / 'likeness.md'} and {out / 'likeness.png'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.episodes < 1:
        raise SystemExit(f"--episodes={args.episodes} is invalid: must be >= 1")
    if any(name.startswith("ppo-") for name in args.operators):
        import torch

        torch.set_num_threads(args.threads)
    overrides = overrides_from_text(args.config)
    try:
        config = EnvConfig.from_mapping({**overrides, "guarantees": "ignore"})
        operators = {
            name: (make_operator(name, config=config), name in ADVERSARIES)
            for name in args.operators
        }
    except ValueError as error:
        raise SystemExit(str(error)) from error
    if args.likeness:
        return likeness(args, operators, overrides, argv)
    if args.heldout:
        return heldout(args, operators, overrides, argv)
    rows = evaluation_rows(operators, args.episodes, args.seed, args.scenario, config=overrides)
    columns = ["operator", "condition", *OUTCOMES, "lean_on_filter_gap", "mean_steps"]
    table = markdown_table(rows, columns)
    print(table)
    out = Path(args.out)
    write_csv(out / "evaluation.csv", rows)
    atomic_write_text(
        out / "evaluation.md",
        f"# Operator evaluation on {args.scenario}\n\n{args.episodes} seeded episodes per row "
        f"(seeds {args.seed}..{args.seed + args.episodes - 1}); lean_on_filter_gap = success "
        "with the filter ON (k_a2 = 1.2) minus success with it OFF.\n\n" + table,
    )
    write_json(
        out / "evaluation.json",
        {
            "operators": args.operators,
            "episodes": args.episodes,
            "seed": args.seed,
            "scenario": args.scenario,
            "config": overrides,
            "command": " ".join(
                ["python", "scripts/evaluate_operator.py", *(argv or sys.argv[1:])]
            ),
            "shared_env_version": shared_env.__version__,
        },
    )
    print(f"wrote {out / 'evaluation.csv'}, {out / 'evaluation.md'} and {out / 'evaluation.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
