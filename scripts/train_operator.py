"""Train a PPO surrogate operator on SharedControl-v0 with stable-baselines3.

Kinds:
  cooperative    filter OFF, reach the operator's own target (a competent surrogate that never
                 learned to lean on the filter)
  filter-aware   harmonic filter ON, with the intervention penalty w (omega - u_h)^2 dt
                 (--intervention w)
  adversary      against the harmonic filter with reward "adversary"; --naturalness w > 0 keeps
                 it near a competent (goal-seeking) operator, 0 lets it be purely adversarial

Writes <out>/<name>.zip (the SB3 model) next to <out>/<name>.json (how it was trained, with
wall and CPU time). Torch runs on one thread unless --threads says otherwise (one thread was
several times faster than torch's default on 2 cores for these small MLPs).

    python scripts/train_operator.py cooperative --steps 300000 --out agents/models
    python scripts/train_operator.py adversary --naturalness 1.0 --name ppo-adversary-natural
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys

from agents.training import KINDS, TrainSpec, save_record, train
from shared_env.analysis.paths import argument_type, config_text, file_stem, output_folder
from shared_env.config import overrides_from_text


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("kind", choices=KINDS, help="what the surrogate is trained to do")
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


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    defaults = TrainSpec(kind=args.kind)
    ppo = {**defaults.ppo, **(json.loads(args.ppo) if args.ppo else {})}
    spec = TrainSpec(
        kind=args.kind,
        scenario=args.scenario,
        total_steps=args.steps,
        num_envs=args.num_envs,
        seed=args.seed,
        intervention=args.intervention,
        naturalness=args.naturalness,
        config=overrides_from_text(args.config),
        ppo=ppo,
    )
    name = args.name or f"ppo-{args.kind}"
    record = train(
        spec,
        args.out,
        name,
        threads=args.threads,
        tensorboard=args.tensorboard,
        progress=not args.no_progress,
    )
    record["command"] = shlex.join(["python", "scripts/train_operator.py", *(argv or sys.argv[1:])])
    path = save_record(record, args.out)
    print(
        f"trained {name}: {record['steps_trained']} steps in {record['wall_time_s']} s wall, "
        f"{record['cpu_time_s']} s CPU; wrote {args.out}/{record['model']} and {path}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
