"""Drive the robot yourself: the left/right arrow keys steer it through the safety filter.

The paper's input device (Ton, Kan & Mehta 2017, Sec. 4.1): holding an arrow key grows the
turn-rate command u_h linearly (``--rate`` rad/s^2) until it saturates at U_h; releasing it
returns u_h to 0. Left turns counter-clockwise, right clockwise. The robot drives at constant
speed; the filter takes over near obstacles. Escape or closing the window ends the session.

The session (scenario, filter, configuration, seed, the key held and every step) is written to
``OUT/session.json`` with ``OUT/session.csv`` next to it, and the paper-style figures of the
episode next to them. Play it back, checked step for step, with

    shared-env rollout --replay OUT/session.json --video

Example:

    shared-env teleop --scenario paper-single --start Z2 --filter harmonic --seed 0
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import warnings
from pathlib import Path

import shared_env
from agents.keyboard import DEFAULT_RATE, TeleopSession
from shared_env.analysis.paths import argument_type, config_text, output_folder
from shared_env.cli.common import CommandParser, filter_name, integer_at_least, scenario_name
from shared_env.config import overrides_from_text


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = CommandParser(
        prog="shared-env teleop",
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
        "--filter",
        default="harmonic",
        type=filter_name,
        help=f"one of {shared_env.list_filters()}",
    )
    parser.add_argument(
        "--seed", type=integer_at_least(0), default=0, help="episode seed (start and target)"
    )
    parser.add_argument(
        "--config",
        default=None,
        type=argument_type(config_text, "--config"),
        help="JSON overrides, e.g. '{\"k_a1\": 0.7}'",
    )
    parser.add_argument(
        "--rate",
        type=float,
        default=DEFAULT_RATE,
        help=f"growth of |u_h| while a key is held, rad/s^2 (default {DEFAULT_RATE})",
    )
    parser.add_argument(
        "--max-steps",
        type=integer_at_least(1),
        default=None,
        help="end the session after this many steps",
    )
    parser.add_argument(
        "--streamlines", action="store_true", help="draw the active obstacle's field lines"
    )
    parser.add_argument(
        "--out",
        default="runs/teleop",
        type=argument_type(output_folder, "--out"),
        help="output folder",
    )
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    overrides = overrides_from_text(args.config)
    try:
        scenario = shared_env.make_scenario(args.scenario)
        if args.start is not None:
            scenario = scenario.with_start(args.start)
    except ValueError as error:
        raise SystemExit(str(error)) from error
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", shared_env.GuaranteeWarning)
        env = shared_env.SharedControlEnv(
            scenario=scenario, filter=args.filter, config=overrides, render_mode="human"
        )
    for warning in caught:
        print(f"note: {warning.message}", file=sys.stderr)
    session = TeleopSession(env, args.filter, seed=args.seed, rate=args.rate)
    from shared_env.viz.render import renderer_of

    renderer_of(env).show_streamlines = args.streamlines
    print("steer with the left/right arrow keys; Escape ends the session", file=sys.stderr)
    try:
        session.run(args.max_steps)
    finally:
        env.close()
    out = Path(args.out)
    written = session.save(out / "session.json")
    if importlib.util.find_spec("matplotlib") is not None and len(session.trajectory):
        from shared_env.viz.figures import write_episode_figures

        written += write_episode_figures(
            session.trajectory,
            out,
            "session",
            u_h_max=env.config.U_h,
            target_radius=env.config.target_radius,
        )
    print(f"{len(session.trajectory)} steps, ended by {session.ended_by}")
    print("wrote " + ", ".join(str(p) for p in written))
    print(f"replay with: shared-env rollout --replay {out / 'session.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
