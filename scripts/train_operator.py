"""Train a PPO surrogate operator on SharedControl-v0 with stable-baselines3.

Kinds:
  cooperative    filter OFF, reach the operator's own target (a competent surrogate that never
                 learned to lean on the filter)
  filter-aware   harmonic filter ON, with the intervention penalty w (omega - u_h)^2 dt
                 (--intervention w)
  adversary      against the harmonic filter with reward "adversary"; --naturalness w > 0 keeps
                 it near a competent (goal-seeking) operator, 0 lets it be purely adversarial
  bc             behaviour cloning from recorded sessions (--sessions runs/teleop/*.json): the
                 observations are rebuilt by replaying each session, SB3's MlpPolicy is fitted
                 to the actions by supervised learning (agents/cloning.py)
  demonstrations record --episodes sessions of a scripted operator (--operator, default
                 goal-seeking) pressing arrow keys through the keyboard ramp, for ``bc`` (they
                 are scripted, not human data)

Writes <out>/<name>.zip (the SB3 model) next to <out>/<name>.json (how it was trained, with
wall and CPU time). Torch runs on one thread unless --threads says otherwise (one thread was
several times faster than torch's default on 2 cores for these small MLPs).

    python scripts/train_operator.py cooperative --steps 300000 --out agents/models
    python scripts/train_operator.py adversary --naturalness 1.0 --name ppo-adversary-natural
    python scripts/train_operator.py demonstrations --episodes 12 --out agents/models/demonstrations
    python scripts/train_operator.py bc --sessions agents/models/demonstrations/*.json \
        --name bc-scripted --out agents/models
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from agents.training import KINDS, TrainSpec, save_record, train
from shared_env.analysis.io import write_json
from shared_env.analysis.paths import argument_type, config_text, file_stem, output_folder
from shared_env.config import overrides_from_text


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "kind", choices=[*KINDS, "bc", "demonstrations"], help="what the surrogate is trained to do"
    )
    parser.add_argument("--sessions", nargs="+", default=None, help="session files (bc)")
    parser.add_argument("--epochs", type=int, default=200, help="passes over the data (bc)")
    parser.add_argument(
        "--episodes", type=int, default=12, help="demonstration episodes (demonstrations)"
    )
    parser.add_argument(
        "--operator", default="goal-seeking", help="scripted operator (demonstrations)"
    )
    parser.add_argument(
        "--filter", default="harmonic", help="filter the demonstrations are recorded behind"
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
    parser.add_argument("--scenario", default="paper-room", help="training scenario")
    parser.add_argument(
        "--mix",
        nargs="*",
        default=[],
        help="further scenarios trained on side by side (the envs are split evenly)",
    )
    parser.add_argument(
        "--time-limit",
        type=float,
        default=None,
        help="stop training after this many seconds of wall time",
    )
    parser.add_argument(
        "--init", default=None, help="continue from the weights of this PPO model (.zip)"
    )
    parser.add_argument(
        "--net-arch", type=int, nargs="+", default=None, help="hidden layer sizes (default 64 64)"
    )
    parser.add_argument("--steps", type=int, default=300_000, help="environment steps in total")
    parser.add_argument("--num-envs", type=int, default=16, help="parallel envs in the batch")
    parser.add_argument("--seed", type=int, default=0, help="seed of the envs and of PPO")
    parser.add_argument(
        "--intervention", type=float, default=0.1, help="intervention penalty (filter-aware)"
    )
    parser.add_argument(
        "--naturalness", type=float, default=0.0, help="naturalness weight (adversary)"
    )
    parser.add_argument(
        "--config",
        default=None,
        type=argument_type(config_text, "--config"),
        help="JSON EnvConfig overrides",
    )
    parser.add_argument("--ppo", default=None, help="JSON PPO keyword overrides, e.g. n_steps")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default 1)")
    parser.add_argument(
        "--tensorboard",
        default=None,
        type=argument_type(output_folder, "--tensorboard"),
        help="TensorBoard log folder",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser.parse_args(argv)


def record_demos(args: argparse.Namespace, command: str) -> int:
    """The ``demonstrations`` kind: scripted sessions through the keyboard ramp."""
    from agents import make_operator
    from agents.cloning import KeyedOperator, record_demonstrations
    from shared_env.config import EnvConfig

    overrides = {"guarantees": "ignore", **overrides_from_text(args.config)}
    config = EnvConfig.from_mapping(overrides)
    operator = KeyedOperator(
        make_operator(args.operator, config=config), u_h_max=config.U_h, dt=config.dt
    )
    meta = {
        "source": f"scripted: {args.operator} through the keyboard ramp (not human data)",
        "command": command,
    }
    sessions = record_demonstrations(
        operator, args.episodes, args.scenario, args.filter, overrides, args.seed, meta
    )
    out = Path(args.out)
    for session in sessions:
        write_json(
            out / f"{args.operator}-keys-{args.scenario}-{session.seed}.json", session.to_dict()
        )
    successes = sum(bool(s.steps[-1]["success"]) for s in sessions)
    print(f"recorded {len(sessions)} sessions ({successes} reached the target) in {out}")
    return 0


def clone(args: argparse.Namespace, command: str) -> int:
    """The ``bc`` kind."""
    from agents.cloning import train_bc
    from agents.training import choose_threads

    if not args.sessions:
        raise SystemExit("bc needs --sessions FILE ...")
    choose_threads(args.threads)
    name = args.name or "bc"
    try:
        model_record = train_bc(args.sessions, args.out, name, epochs=args.epochs, seed=args.seed)
    except ValueError as error:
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
    command = shlex.join(["python", "scripts/train_operator.py", *(argv or sys.argv[1:])])
    if args.kind == "demonstrations":
        return record_demos(args, command)
    if args.kind == "bc":
        return clone(args, command)
    defaults = TrainSpec(kind=args.kind)
    ppo = {**defaults.ppo, **(json.loads(args.ppo) if args.ppo else {})}
    spec = TrainSpec(
        kind=args.kind,
        scenario=args.scenario,
        mix=tuple(args.mix),
        total_steps=args.steps,
        num_envs=args.num_envs,
        seed=args.seed,
        intervention=args.intervention,
        naturalness=args.naturalness,
        config=overrides_from_text(args.config),
        ppo=ppo,
        **({"net_arch": tuple(args.net_arch)} if args.net_arch else {}),
    )
    name = args.name or f"ppo-{args.kind}"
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


if __name__ == "__main__":
    raise SystemExit(main())
