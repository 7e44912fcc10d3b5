"""Evaluate operators (PPO surrogates and scripted ones) over seeded episodes, filter OFF and ON.

For each operator: success / collision / out-of-bounds / timeout rates with the filter OFF and
ON (default gains, k_a2 = 1.2 > U_h/2); adversaries also against k_a2 = 0.8 < U_h/2. The
lean-on-the-filter gap is success ON minus success OFF. Every number has its 95% confidence
interval (Wilson for rates). Episodes run on the batched env; every
operator meets the same seeded episodes.

Writes <out>/evaluation.csv, <out>/evaluation.md and <out>/evaluation.json (the settings).

With --heldout SCENARIO ...: the same table on each of those scenarios, on seeds no training
used; each row says whether the scenario itself was held out (read from the shipped model's
training record). Writes <out>/heldout.csv, <out>/heldout.md and <out>/heldout.json.

With --likeness: the human-likeness measures of every operator (agents/likeness.py: input
bandwidth, jerk, reaction latency on entering M_h, time to target) behind the harmonic filter,
and of the recorded sessions given with --sessions. Writes <out>/likeness.csv, likeness.md,
likeness.png and likeness.json.

    shared-env evaluate --out agents/models
    shared-env evaluate --operators ppo-cooperative goal-seeking --episodes 500
    shared-env evaluate --heldout paper-room random --episodes 1000 --seed 200000
    shared-env evaluate --likeness --sessions agents/models/demonstrations/*.json
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import shared_env
from agents import MODELS_DIR, OPERATORS, PPO_MODELS, make_operator
from agents.evaluation import (
    HELDOUT_COLUMNS,
    TABLE_NOTE,
    evaluation_rows,
    heldout_rows,
    markdown_table,
    training_scenarios,
)
from shared_env.analysis.io import (
    atomic_write_text,
    deferred_interrupts,
    remove_outputs,
    write_csv,
    write_json,
)
from shared_env.analysis.paths import argument_type, output_folder
from shared_env.cli.common import (
    CommandParser,
    integer_at_least,
    model_file,
    operator_name,
    require,
    scenario_name,
)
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
    parser.add_argument(
        "--episodes", type=integer_at_least(1), default=200, help="episodes per condition"
    )
    parser.add_argument(
        "--seed", type=integer_at_least(0), default=100_000, help="first episode seed"
    )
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
        help="evaluation scenario: a name or a scenario file (.toml/.yaml/.json)",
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
    parser.add_argument(
        "--threads", type=integer_at_least(1), default=1, help="torch threads for PPO policies"
    )
    parser.add_argument(
        "--heldout",
        nargs="+",
        default=None,
        type=scenario_name,
        metavar="SCENARIO",
        help="evaluate on each of these scenarios, marking what the models never trained on",
    )
    parser.add_argument(
        "--likeness", action="store_true", help="measure the human-likeness of the inputs"
    )
    parser.add_argument(
        "--sessions", nargs="*", default=[], help="recorded session files (--likeness)"
    )
    return parser.parse_args(argv)


def trained_on(names: list[str]) -> dict[str, list[str]]:
    """The scenarios each shipped model was trained on, from its training record."""
    found = {}
    for name in names:
        stem = PPO_MODELS.get(name)
        record = None if stem is None else MODELS_DIR / f"{stem}.json"
        if record is not None and record.is_file():
            found[name] = training_scenarios(json.loads(record.read_text()))
    return found


def write_table(
    out: Path,
    stem: str,
    rows: list[dict],
    markdown: str,
    record: dict,
    figure: Callable[[Path], Any] | None = None,
) -> None:
    """``<stem>.csv``, ``<stem>.md``, ``<stem>.png`` (when ``figure`` draws one) and
    ``<stem>.json`` (the settings) into ``out``, written together with Ctrl-C held, after the
    files an earlier evaluation of that kind left there are removed."""
    with deferred_interrupts():
        remove_outputs(out, (f"{stem}.*",))
        written = [
            write_csv(out / f"{stem}.csv", rows),
            atomic_write_text(out / f"{stem}.md", markdown),
        ]
        if figure is not None:
            figure(out / f"{stem}.png")
            written.append(out / f"{stem}.png")
        written.append(write_json(out / f"{stem}.json", record))
    print("wrote " + ", ".join(str(path) for path in written))


def settings(args: argparse.Namespace, overrides: dict, argv: list[str] | None) -> dict:
    """What the JSON file beside a table records."""
    return {
        "operators": args.operators,
        "models": args.model,
        "episodes": args.episodes,
        "seed": args.seed,
        "scenario": args.scenario,
        "heldout": args.heldout,
        "sessions": args.sessions,
        "config": overrides,
        "command": shlex.join(
            ["shared-env", "evaluate", *(argv if argv is not None else sys.argv[1:])]
        ),
        "shared_env_version": shared_env.__version__,
    }


def heldout(args: argparse.Namespace, operators: dict, overrides: dict, argv: list[str] | None):
    """The held-out evaluation: the table over every ``--heldout`` scenario."""
    rows = heldout_rows(
        operators,
        args.heldout,
        trained_on(list(operators)),
        args.episodes,
        args.seed,
        config=overrides,
    )
    table = markdown_table(rows, HELDOUT_COLUMNS)
    print(table)
    markdown = (
        f"# Held-out evaluation\n\n{args.episodes} seeded episodes per row (seeds {args.seed}.."
        f"{args.seed + args.episodes - 1}). held out: `scenario` = the model never trained on "
        "that scenario, `seeds` = trained on the scenario but not on these seeds, `-` = no "
        f"training record (scripted operators). {TABLE_NOTE}\n\n" + table
    )
    write_table(Path(args.out), "heldout", rows, markdown, settings(args, overrides, argv))
    return 0


def likeness(args: argparse.Namespace, operators: dict, overrides: dict, argv: list[str] | None):
    """The human-likeness table and figure of the operators and the recorded sessions."""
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
        try:
            session = Session.load(path)
        except (OSError, ValueError) as error:
            raise SystemExit(f"--sessions: {path!r} is invalid: {error}") from error
        by_source.setdefault(str(session.meta.get("source", "recorded session")), []).append(
            session
        )
    for source, sessions in by_source.items():
        signals = [session_signals(s.steps) for s in sessions]
        step_dt = sessions[0].make_config().dt
        label = "sessions: " + source.split(":")[0]
        table.append({"operator": label, "source": source, **measures(signals, step_dt)})
    columns = [(c, c, "text" if c in ("operator", "source") else "number") for c in TABLE_COLUMNS]
    text = markdown_table(table, columns)
    print(text)
    markdown = (
        f"# Human-likeness of the operators' inputs\n\n{args.episodes} seeded episodes per "
        f"operator on {args.scenario} behind the harmonic filter (seeds {args.seed}..), and the "
        "recorded sessions. bandwidth_hz: frequency below which 90% of the power of u_h lies "
        "(episode median); jerk_rms: RMS of d^2 u_h/dt^2 (rad/s^3); latency_s: median time from "
        "entering M_h to the first change of u_h by more than 0.05 rad/s (no_reaction: share of "
        "entries with none); time_to_target: successful episodes' duration (s).\n\n" + text
    )
    write_table(
        Path(args.out),
        "likeness",
        [{c: row[c] for c in TABLE_COLUMNS} for row in table],
        markdown,
        settings(args, overrides, argv),
        figure=lambda path: likeness_figure(table, path),
    )
    return 0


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
    if args.likeness:
        return likeness(args, operators, overrides, argv)
    if args.heldout:
        return heldout(args, operators, overrides, argv)
    rows = evaluation_rows(operators, args.episodes, args.seed, args.scenario, config=overrides)
    table = markdown_table(rows)
    print(table)
    markdown = (
        f"# Operator evaluation on {args.scenario}\n\n{args.episodes} seeded episodes per row "
        f"(seeds {args.seed}..{args.seed + args.episodes - 1}). {TABLE_NOTE}\n\n" + table
    )
    write_table(Path(args.out), "evaluation", rows, markdown, settings(args, overrides, argv))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
