"""Train a PPO surrogate operator on SharedControl-v1 with stable-baselines3.

Kinds:
  cooperative    filter OFF, reach the operator's own target (a competent surrogate that never
                 learned to lean on the filter)
  filter-aware   harmonic filter ON, with the intervention penalty w (omega - u_h)^2 dt
                 (--intervention w)
  adversary      against a safety filter (--against, harmonic by default) with reward
                 "adversary"; --sweep W1,W2,... trains one adversary per naturalness weight and
                 per filter of --against (comma-separated) and draws the natural-versus-
                 adversarial frontier, one figure per filter; --naturalness w > 0 keeps
                 it near a competent (goal-seeking) operator, 0 lets it be purely adversarial
  bc             behaviour cloning from recorded sessions (--sessions runs/teleop/*.json): the
                 observations are rebuilt by replaying each session, SB3's MlpPolicy is fitted
                 to the actions by supervised learning (agents/cloning.py)
  demonstrations record --episodes sessions of a scripted operator (--operator, default
                 goal-seeking) pressing arrow keys through the keyboard ramp, for ``bc`` (they
                 are scripted, not human data)

--mix SCENARIO ... trains one policy on several scenarios side by side (the envs split evenly);
--init MODEL.zip continues from a saved model; --time-limit S stops after S seconds of wall time.

Writes <out>/<name>.zip (the SB3 model) next to <out>/<name>.json (how it was trained, with
wall and CPU time). Torch runs on one thread unless --threads says otherwise (one thread was
several times faster than torch's default on 2 cores for these small MLPs).

    shared-env train cooperative --steps 300000 --out agents/models
    shared-env train adversary --naturalness 1.0 --name ppo-adversary-natural
    shared-env train demonstrations --episodes 16 --out agents/models/demonstrations
    shared-env train bc --sessions agents/models/demonstrations/*.json --name bc-scripted \
        --out agents/models
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from pathlib import Path
from typing import Any

from shared_env.analysis.paths import argument_type, config_text, file_stem, output_folder
from shared_env.cli.common import (
    CommandParser,
    integer_at_least,
    model_file,
    operator_name,
    positive_seconds,
    require,
    scenario_name,
)
from shared_env.config import overrides_from_text

#: The surrogate kinds of ``agents.training.KINDS`` (repeated here so that ``--help`` does not
#: import torch; a test keeps the two equal).
KINDS = ("cooperative", "filter-aware", "adversary")
#: Kinds that are not PPO trainings.
OTHER_KINDS = ("bc", "demonstrations")


def ppo_overrides(text: str | None) -> dict[str, Any]:
    """--ppo as a mapping of PPO keywords; SystemExit naming the option if it is not one."""
    if text is None:
        return {}
    try:
        data = json.loads(text)
    except ValueError as error:
        raise SystemExit(f"--ppo={text!r} is invalid: not JSON ({error})") from error
    if not isinstance(data, dict):
        raise SystemExit(f"--ppo={text!r} is invalid: give a JSON object of PPO keywords")
    policy = data.get("policy_kwargs", {})
    if not isinstance(policy, dict):
        raise SystemExit(f"--ppo={text!r} is invalid: policy_kwargs must be an object")
    return data


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = CommandParser(
        prog="shared-env train",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "kind", choices=[*KINDS, *OTHER_KINDS], help="what the surrogate is trained to do"
    )
    parser.add_argument(
        "--name",
        default=None,
        type=argument_type(file_stem, "--name"),
        help="file stem of the model (default ppo-KIND)",
    )
    parser.add_argument(
        "--out",
        default="runs/operators",
        type=argument_type(output_folder, "--out"),
        help="output folder",
    )
    parser.add_argument(
        "--scenario",
        default="paper-room",
        type=scenario_name,
        help="training scenario: a name or a scenario file (.toml/.yaml/.json)",
    )
    parser.add_argument(
        "--mix",
        nargs="+",
        default=[],
        type=scenario_name,
        help="further scenarios trained on side by side (the envs are split evenly)",
    )
    parser.add_argument(
        "--time-limit",
        type=positive_seconds,
        default=None,
        help="stop after this many seconds of wall time",
    )
    parser.add_argument(
        "--init",
        default=None,
        type=model_file,
        help="continue from the weights of this PPO model (.zip)",
    )
    parser.add_argument("--sessions", nargs="+", default=None, help="session files (bc)")
    parser.add_argument(
        "--epochs", type=integer_at_least(1), default=200, help="passes over the data (bc)"
    )
    parser.add_argument(
        "--operator", default="goal-seeking", help="scripted operator (demonstrations)"
    )
    parser.add_argument(
        "--filter", default="harmonic", help="filter the demonstrations are recorded behind"
    )
    parser.add_argument(
        "--steps", type=integer_at_least(1), default=300_000, help="environment steps in total"
    )
    parser.add_argument(
        "--num-envs", type=integer_at_least(1), default=16, help="parallel envs in the batch"
    )
    parser.add_argument(
        "--seed", type=integer_at_least(0), default=0, help="seed of the envs and of PPO"
    )
    parser.add_argument(
        "--intervention", type=float, default=0.1, help="intervention penalty (filter-aware)"
    )
    parser.add_argument(
        "--naturalness", type=float, default=0.0, help="naturalness weight (adversary)"
    )
    parser.add_argument(
        "--against",
        default="harmonic",
        help="filter an adversary trains against (comma-separated with --sweep)",
    )
    parser.add_argument(
        "--sweep",
        default=None,
        help="comma-separated naturalness weights: train one adversary per weight and filter",
    )
    parser.add_argument(
        "--episodes",
        type=integer_at_least(1),
        default=None,
        help="evaluation episodes per model (--sweep, default 400); sessions to record "
        "(demonstrations, default 12)",
    )
    parser.add_argument(
        "--likeness-reference",
        default="keyed",
        type=operator_name,
        help="operator whose input bandwidth and jerk calibrate the naturalness weight (--sweep)",
    )
    parser.add_argument(
        "--figures",
        default=None,
        type=argument_type(output_folder, "--figures"),
        help="folder of the frontier figures and table (--sweep; default --out)",
    )
    parser.add_argument(
        "--config",
        default=None,
        type=argument_type(config_text, "--config"),
        help="JSON EnvConfig overrides",
    )
    parser.add_argument(
        "--ppo",
        default=None,
        help='JSON PPO keyword overrides, e.g. \'{"n_steps": 512, "policy_kwargs": '
        '{"net_arch": [64, 64]}}\'',
    )
    parser.add_argument(
        "--threads", type=integer_at_least(1), default=None, help="torch threads (default 1)"
    )
    parser.add_argument(
        "--tensorboard",
        default=None,
        type=argument_type(output_folder, "--tensorboard"),
        help="TensorBoard log folder",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser.parse_args(argv)


def parse_weights(text: str) -> list[float]:
    """Comma-separated naturalness weights, each finite and >= 0."""
    try:
        weights = [float(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise SystemExit(f"--sweep={text!r} is invalid: give numbers, e.g. 0,0.25,1,4") from None
    if not weights or any(not math.isfinite(w) or w < 0 for w in weights):
        raise SystemExit(f"--sweep={text!r} is invalid: give finite weights >= 0")
    return weights


def record_demos(args: argparse.Namespace, command: str) -> int:
    """The ``demonstrations`` kind: scripted sessions through the keyboard ramp."""
    from agents import make_operator
    from agents.cloning import KeyedOperator, record_demonstrations
    from shared_env.analysis.io import write_json
    from shared_env.config import EnvConfig

    episodes = 12 if args.episodes is None else args.episodes
    overrides = {"guarantees": "ignore", **overrides_from_text(args.config)}
    try:
        config = EnvConfig.from_mapping(overrides)
        operator = KeyedOperator(
            make_operator(args.operator, config=config), u_h_max=config.U_h, dt=config.dt
        )
    except ValueError as error:
        raise SystemExit(str(error)) from error
    meta = {
        "source": f"scripted: {args.operator} through the keyboard ramp (not human data)",
        "command": command,
    }
    sessions = record_demonstrations(
        operator, episodes, args.scenario, args.filter, overrides, args.seed, meta
    )
    out = Path(args.out)
    for session in sessions:
        write_json(
            out / f"{args.operator}-keys-{Path(args.scenario).stem}-{session.seed}.json",
            session.to_dict(),
        )
    successes = sum(bool(s.steps[-1]["success"]) for s in sessions)
    print(f"recorded {len(sessions)} sessions ({successes} reached the target) in {out}")
    return 0


def clone(args: argparse.Namespace, command: str) -> int:
    """The ``bc`` kind: behaviour cloning from the --sessions files."""
    if not args.sessions:
        raise SystemExit("shared-env train bc needs --sessions FILE ...")
    require("shared-env train", "stable_baselines3", "torch")
    from agents.cloning import train_bc
    from agents.training import choose_threads, save_record

    choose_threads(args.threads)
    name = args.name or "bc"
    try:
        model_record = train_bc(args.sessions, args.out, name, epochs=args.epochs, seed=args.seed)
    except (OSError, ValueError) as error:
        raise SystemExit(str(error)) from error
    model_record["command"] = command
    path = save_record(model_record, args.out)
    fit = model_record["fit"]
    print(
        f"cloned {name} from {fit['pairs']} steps of {len(args.sessions)} sessions in "
        f"{model_record['wall_time_s']} s wall (validation MSE {fit['validation_mse']:.4f}, "
        f"action variance {fit['action_variance']:.4f}); wrote "
        f"{args.out}/{model_record['model']} and {path}"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    command = shlex.join(["shared-env", "train", *(argv or sys.argv[1:])])
    if args.kind == "demonstrations":
        return record_demos(args, command)
    if args.kind == "bc":
        return clone(args, command)
    from shared_env.cli.falsify import parse_list
    from shared_env.filters import list_filters

    against = parse_list(args.against, list_filters(), "--against")
    if args.kind != "adversary" and (args.against != "harmonic" or args.sweep):
        raise SystemExit(f"--against and --sweep are for kind 'adversary', not {args.kind!r}")
    if len(against) > 1 and not args.sweep:
        raise SystemExit(f"--against={args.against!r} is invalid: one filter without --sweep")
    require("shared-env train", "stable_baselines3", "torch")
    from agents.training import TrainSpec, save_record, train

    defaults = TrainSpec(kind=args.kind)
    overrides = ppo_overrides(args.ppo)
    policy = dict(overrides.pop("policy_kwargs", {}))
    net_arch = tuple(policy.pop("net_arch", defaults.net_arch))
    log_std_init = float(policy.pop("log_std_init", defaults.log_std_init))
    check_ppo_keys(args.ppo, overrides)
    ppo = {**defaults.ppo, **overrides}
    if policy:
        ppo["policy_kwargs"] = policy
    try:
        spec = _spec(args, TrainSpec, net_arch, log_std_init, ppo, against[0])
    except (TypeError, ValueError) as error:
        raise SystemExit(f"--ppo={args.ppo!r} is invalid: {error}") from error
    if args.sweep:
        from agents.frontier import frontier

        result = frontier(
            spec,
            against,
            parse_weights(args.sweep),
            args.out,
            figures=args.figures,
            episodes=400 if args.episodes is None else args.episodes,
            threads=args.threads,
            progress=not args.no_progress,
            command=command,
            likeness_reference=args.likeness_reference,
        )
        print(result["table_markdown"], end="")
        print("wrote " + ", ".join(str(p) for p in result["written"]))
        return 0
    name = args.name or (
        f"ppo-{args.kind}"
        if spec.kind != "adversary" or spec.against == "harmonic"
        else f"ppo-adversary-{spec.against}"
    )
    record = train(
        spec,
        args.out,
        name,
        threads=args.threads,
        tensorboard=args.tensorboard,
        progress=not args.no_progress,
        time_limit_s=args.time_limit,
        init=args.init,
    )
    record["command"] = command
    path = save_record(record, args.out)
    print(
        f"trained {name}: {record['steps_trained']} steps in {record['wall_time_s']} s wall, "
        f"{record['cpu_time_s']} s CPU; wrote {args.out}/{record['model']} and {path}"
    )
    return 0


def check_ppo_keys(text: str | None, overrides: dict[str, Any]) -> None:
    """SystemExit naming --ppo when a key is not a keyword of SB3's PPO (or one the training
    sets itself)."""
    import inspect

    from stable_baselines3 import PPO

    known = set(inspect.signature(PPO.__init__).parameters) - {"self", "policy", "env"}
    reserved = {"seed", "device", "verbose", "tensorboard_log"}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise SystemExit(f"--ppo={text!r} is invalid: {unknown} are not PPO keywords")
    taken = sorted(set(overrides) & reserved)
    if taken:
        raise SystemExit(
            f"--ppo={text!r} is invalid: {taken} are set by --seed, --tensorboard and the trainer"
        )


def _spec(
    args: argparse.Namespace,
    spec_class: Any,
    net_arch: tuple[int, ...],
    log_std_init: float,
    ppo: dict[str, Any],
    against: str = "harmonic",
) -> Any:
    """The TrainSpec of the command line."""
    return spec_class(
        kind=args.kind,
        scenario=args.scenario,
        mix=tuple(args.mix),
        total_steps=args.steps,
        num_envs=args.num_envs,
        seed=args.seed,
        intervention=args.intervention,
        naturalness=args.naturalness,
        config=overrides_from_text(args.config),
        net_arch=net_arch,
        log_std_init=log_std_init,
        ppo=ppo,
        against=against,
    )


if __name__ == "__main__":
    raise SystemExit(main())
