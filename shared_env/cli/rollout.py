"""Headless episodes of a scenario with a chosen operator and safety filter, or the replay of a
recorded session.

Prints one row per episode (steps, collision, success, R_m of Eq. 29, least clearance, mean k_s,
time in M_d) and writes the table as CSV next to the configuration that produced it. For the
first episode it also writes the paper-style figures (trajectory as in Figs. 7-9, goal points as
in Fig. 10, theta_tilde inside M_d as in Fig. 12, and u_h, u_a, omega, k_s over time) as PNG and
SVG; without the ``figures`` extra it writes the rendered final frame as a PNG instead.
``--video`` saves the first episode as MP4 (or GIF).

    shared-env rollout --scenario paper-room --operator worst-case --filter harmonic
    shared-env rollout --scenario paper-single --start Z2 --operator idle --video
    shared-env rollout --replay runs/teleop/session.json --video

``--replay FILE`` plays back a session recorded by ``shared-env teleop`` (its scenario, filter,
configuration, seed and actions; the other episode options are ignored), checks that every step
lands on the recorded pose and says so; the exit status is 1 when it does not. Replays write to
runs/replay unless --out says otherwise.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym

import shared_env
from agents import OPERATORS, make_operator
from shared_env.analysis.io import remove_outputs, write_csv, write_json
from shared_env.analysis.metrics import CORE_METRICS, episode_summary, format_table
from shared_env.analysis.paths import argument_type, config_text, input_file, output_folder
from shared_env.analysis.rollout import Trajectory, run_episode
from shared_env.cli.common import (
    CommandParser,
    filter_name,
    integer_at_least,
    model_file,
    operator_name,
    out_folder,
    require,
    scenario_name,
)
from shared_env.config import overrides_from_text

#: Output folder of rollouts, and of replays (so a replay never overwrites a rollout's files).
DEFAULT_OUT = "runs/rollout"
DEFAULT_REPLAY_OUT = "runs/replay"
#: Frame stride of videos when --video-stride is not given.
DEFAULT_STRIDE = {"mp4": 1, "gif": 3}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = CommandParser(
        prog="shared-env rollout",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--scenario",
        default="paper-room",
        type=scenario_name,
        help=f"one of {sorted(shared_env.list_scenarios())}, or a .toml/.yaml/.json scenario file",
    )
    parser.add_argument("--start", default=None, help="named start (paper-single: Z1, Z2, Z3)")
    parser.add_argument(
        "--operator",
        default="goal-seeking",
        type=operator_name,
        help=f"one of {sorted(OPERATORS)}, optionally with arguments: 'delayed(tau=0.3)'",
    )
    parser.add_argument(
        "--model",
        default=None,
        metavar="PATH",
        type=model_file,
        help="a stable-baselines3 PPO .zip (shared-env train) as the operator, instead of "
        "--operator",
    )
    parser.add_argument(
        "--trust-model",
        action="store_true",
        help="let --model unpickle entries acting does not need (only for files you trust)",
    )
    parser.add_argument(
        "--filter",
        default="harmonic",
        type=filter_name,
        help=f"one of {shared_env.list_filters()}",
    )
    parser.add_argument(
        "--episodes",
        type=integer_at_least(1),
        default=10,
        help="number of episodes (seeds seed..seed+n-1)",
    )
    parser.add_argument("--seed", type=integer_at_least(0), default=0, help="first seed")
    parser.add_argument(
        "--config",
        default=None,
        type=argument_type(config_text, "--config"),
        help="JSON overrides or a .json/.toml/.yaml file",
    )
    parser.add_argument(
        "--out",
        default=None,
        type=argument_type(output_folder, "--out"),
        help="output folder (default runs/rollout, runs/replay with --replay)",
    )
    parser.add_argument(
        "--replay",
        default=None,
        metavar="FILE",
        type=argument_type(input_file, "--replay", (".json",)),
        help="play back a session file of shared-env teleop and check it matches",
    )
    parser.add_argument(
        "--video",
        nargs="?",
        const="mp4",
        default=None,
        choices=["mp4", "gif"],
        help="save the first episode as a video (default format mp4): OUT/episode0.mp4",
    )
    parser.add_argument(
        "--video-stride",
        type=int,
        default=None,
        help="keep every n-th frame of the video (default 1 for mp4, 3 for gif)",
    )
    parser.add_argument(
        "--streamlines",
        action="store_true",
        help="draw the active obstacle's field lines in the video",
    )
    parser.add_argument(
        "--no-figures", action="store_true", help="do not write the first episode's figures"
    )
    return parser.parse_args(argv)


def has_figures_extra() -> bool:
    """Whether matplotlib (the ``figures`` extra) is installed."""
    return importlib.util.find_spec("matplotlib") is not None


def wrap_for_video(env: gym.Env, args: argparse.Namespace, out: Path) -> gym.Env:
    """Wrap ``env`` to record its first episode when --video is given."""
    if args.video is None:
        return env
    if importlib.util.find_spec("imageio") is None:
        raise SystemExit("--video needs the figures extra: pip install -e '.[figures]'")
    from shared_env.viz.render import renderer_of
    from shared_env.viz.video import RecordEpisodeVideo

    renderer_of(env).show_streamlines = args.streamlines
    stride = args.video_stride if args.video_stride is not None else DEFAULT_STRIDE[args.video]
    if stride < 1:
        raise SystemExit(f"--video-stride={stride} is invalid: must be >= 1")
    return RecordEpisodeVideo(env, out, episodes=(0,), fmt=args.video, stride=stride)


def write_first_episode_figures(
    trajectory: Trajectory, env: gym.Env, out: Path, prefix: str = "episode0"
) -> list[Path]:
    """The paper-style figures of ``trajectory`` (or the final frame without matplotlib)."""
    base = env.unwrapped
    if has_figures_extra():
        from shared_env.viz.figures import write_episode_figures

        return write_episode_figures(
            trajectory,
            out,
            prefix,
            u_h_max=base.config.U_h,
            target_radius=base.config.target_radius,
        )
    from shared_env.viz.render import save_frame_png

    print(
        "note: matplotlib is not installed (pip install -e '.[figures]'); "
        "writing the rendered final frame instead of the paper-style figures",
        file=sys.stderr,
    )
    return [save_frame_png(base.render(), out / f"{prefix}_final_frame.png")]


def render_mode_for(args: argparse.Namespace) -> str | None:
    """rgb_array when a video or the frame fallback of the figures is needed."""
    if args.video is not None or (not args.no_figures and not has_figures_extra()):
        return "rgb_array"
    return None


def report(paths: list[Path]) -> None:
    """Say which files were written."""
    print("\nwrote " + ", ".join(str(p) for p in paths))


def model_operator(path: str, trust: bool) -> Any:
    """The operator acting with the saved policy at ``path`` (needs the ``rl`` extra)."""
    require("shared-env --model", "stable_baselines3", "torch")
    from agents.sb3 import PPOOperator

    try:
        return PPOOperator(path, trust=trust)
    except ValueError as error:
        raise SystemExit(f"--model={path!r}: {error}") from error


#: What a rollout writes into its folder (an earlier rollout's are removed when one starts).
ROLLOUT_OUTPUTS = ("config.json", "episodes.csv", "episode0.*", "episode0_*")


def run_rollouts(args: argparse.Namespace) -> int:
    overrides = overrides_from_text(args.config)
    try:
        scenario = shared_env.make_scenario(args.scenario)
        if args.start is not None:
            scenario = scenario.with_start(args.start)
    except ValueError as error:
        raise SystemExit(str(error)) from error
    out = out_folder(args.out, DEFAULT_OUT)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", shared_env.GuaranteeWarning)
        env = gym.make(
            shared_env.ENV_ID,
            scenario=scenario,
            filter=args.filter,
            config=overrides,
            render_mode=render_mode_for(args),
        )
    for warning in caught:
        print(f"note: {warning.message}", file=sys.stderr)
    base = env.unwrapped
    if args.model is not None:
        operator = model_operator(args.model, args.trust_model)
    else:
        try:
            operator = make_operator(args.operator, config=base.config)
        except ValueError as error:
            raise SystemExit(str(error)) from error
    # The folder holds this run alone: what an earlier rollout wrote there goes first, and the
    # configuration is written before any result.
    remove_outputs(out, ROLLOUT_OUTPUTS)
    config_path = write_json(
        out / "config.json",
        {
            "scenario": scenario.to_dict(),
            "filter": args.filter,
            "operator": args.operator if args.model is None else None,
            "model": args.model,
            "episodes": args.episodes,
            "seed": args.seed,
            "config": base.config.to_dict(),
            "shared_env_version": shared_env.__version__,
        },
    )
    env = wrap_for_video(env, args, out)
    rows = []
    written: list[Path] = []
    try:
        for k in range(args.episodes):
            seed = args.seed + k
            trajectory = run_episode(env, operator, seed=seed)
            summary = episode_summary(trajectory, base.config.dt)
            rows.append({"episode": k, "seed": seed, **summary})
            if k == 0 and not args.no_figures:
                written += write_first_episode_figures(trajectory, env, out)
    except BaseException:
        abort = getattr(env, "abort", None)  # RecordEpisodeVideo: drop an unfinished video
        if abort is not None:
            abort()
        raise
    env.close()
    written += getattr(env, "paths", [])
    print(format_table(rows, ["episode", "seed", *CORE_METRICS]))
    written.append(write_csv(out / "episodes.csv", rows))
    written.append(config_path)
    report(written)
    return 0


def run_replay(args: argparse.Namespace) -> int:
    from shared_env.analysis.session import Session, replay

    path = Path(args.replay)
    if not path.exists():
        raise SystemExit(f"--replay={args.replay!r} is invalid: no such file")
    try:
        session = Session.load(path)
    except ValueError as error:
        raise SystemExit(f"--replay={args.replay!r} is invalid: {error}") from error
    out = out_folder(args.out, DEFAULT_REPLAY_OUT)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", shared_env.GuaranteeWarning)
        env: Any = session.make_env(render_mode=render_mode_for(args))
    env = wrap_for_video(env, args, out)
    result = replay(session, env)
    base = env.unwrapped
    written: list[Path] = []
    if not args.no_figures:
        written += write_first_episode_figures(result.trajectory, env, out)
    env.close()
    written += getattr(env, "paths", [])
    row = {"episode": 0, "seed": session.seed, **episode_summary(result.trajectory, base.config.dt)}
    print(format_table([row], ["episode", "seed", *CORE_METRICS]))
    print(f"\n{result.message}")
    written.append(write_csv(out / "episodes.csv", [row]))
    written.append(
        write_json(
            out / "config.json",
            {
                "replay_of": str(path),
                "replay_matches": result.matches,
                "replay_message": result.message,
                "scenario": session.scenario,
                "filter": session.filter,
                "seed": session.seed,
                "config": session.config,
                "session_meta": session.meta,
                "shared_env_version": shared_env.__version__,
            },
        )
    )
    report(written)
    return 0 if result.matches else 1


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.replay is not None:
        return run_replay(args)
    return run_rollouts(args)


if __name__ == "__main__":
    raise SystemExit(main())
