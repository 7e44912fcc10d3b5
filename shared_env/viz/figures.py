"""Paper-style matplotlib figures of a recorded episode (a rollout ``Trajectory``).

Following Ton, Kan & Mehta (2017):

* :func:`trajectory_figure`: the trajectory plot of Figs. 7-9 (obstacles filled yellow, the
  danger and hysteresis boundaries dotted green, the path in blue with a hollow start and a solid
  end circle, black arrows of the operator's input u_h across the path, to the left for a
  counter-clockwise command, of length proportional to |u_h|); with ``goal_points=True`` the goal
  points of Fig. 10 (cyan boxes) joined by dotted black lines to where they were generated on
  entering M_d (purple boxes).
* :func:`theta_tilde_figure`: the heading error theta_tilde = theta - theta_d (Eq. 6) while the
  robot is inside a danger set M_d, as in Fig. 12.
* :func:`signals_figure`: u_h, u_a, omega (Eq. 2, 12) and k_s (Eq. 13-16) over time, with the
  time spent in M_h and M_d shaded.

Figures are built on :class:`matplotlib.figure.Figure` (no pyplot, no GUI backend) and written
as PNG and SVG atomically by :func:`save_figure`. Requires the ``figures`` extra.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

from shared_env.analysis.io import atomic_write_bytes
from shared_env.model.allocation import OB_RD, OB_RH, OB_RO, OB_X, OB_Y
from shared_env.viz.drawing import input_arrows

#: Colours of the paper's figures.
OBSTACLE_COLOUR = "#f0c81e"
BOUNDARY_COLOUR = "#2a9642"
PATH_COLOUR = "#1f46c8"
GOAL_COLOUR = "#00bed2"
ENTRY_COLOUR = "#8c28aa"
TARGET_COLOUR = "#c81e1e"
ZONE_SHADES = {"hysteresis": "#f5d9a8", "danger": "#f4b4b4"}

#: Input arrows: length (m) at |u_h| = U_h and spacing (steps) along the path.
ARROW_LENGTH = 0.2
ARROW_EVERY = 8


def poses_before_steps(trajectory: Any) -> np.ndarray:
    """(N, 3) pose from which each step's input was applied: the start, then each step's end."""
    n = len(trajectory)
    poses = np.empty((n, 3))
    if n == 0:
        return poses
    poses[0] = trajectory.start
    if n > 1:
        poses[1:, 0] = trajectory.column("x")[:-1]
        poses[1:, 1] = trajectory.column("y")[:-1]
        poses[1:, 2] = trajectory.column("theta")[:-1]
    return poses


def decision_times(trajectory: Any) -> np.ndarray:
    """Time at which the filter decided each step (the step's start): 0, t_1, ..., t_{N-1}."""
    t = trajectory.column("t").astype(np.float64)
    return np.concatenate([[0.0], t[:-1]]) if t.size else t


def visits(mask: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs [start, stop) of consecutive True values."""
    mask = np.asarray(mask, dtype=bool)
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def trajectory_figure(
    trajectory: Any,
    u_h_max: float | None = None,
    arrows: bool = True,
    goal_points: bool = False,
    target_radius: float | None = None,
    arrow_length: float = ARROW_LENGTH,
    arrow_every: int = ARROW_EVERY,
    title: str | None = None,
) -> Figure:
    """The trajectory plot of Figs. 7-9 (and, with ``goal_points``, the goal points of Fig. 10).

    Args:
        trajectory: a recorded episode.
        u_h_max: U_h (rad/s), the |u_h| drawn at ``arrow_length``; default the largest |u_h|.
        arrows: draw the operator's input as arrows across the path.
        goal_points: draw the goal points and where they were generated.
        target_radius: radius (m) of the operator's target ring; None draws a cross only.
        arrow_length: arrow length (m) at |u_h| = u_h_max.
        arrow_every: steps between arrows.
        title: axes title.
    """
    fig = Figure(figsize=(6.4, 6.0), layout="constrained")
    ax = fig.add_subplot()
    x_min, x_max, y_min, y_max = trajectory.bounds
    ax.add_patch(
        Rectangle((x_min, y_min), x_max - x_min, y_max - y_min, fill=False, edgecolor="0.4", lw=1.2)
    )
    for j, row in enumerate(trajectory.obstacles):
        centre = (row[OB_X], row[OB_Y])
        ax.add_patch(Circle(centre, row[OB_RO], facecolor=OBSTACLE_COLOUR, edgecolor="none"))
        for radius in (row[OB_RD], row[OB_RH]):
            ax.add_patch(
                Circle(centre, radius, fill=False, edgecolor=BOUNDARY_COLOUR, ls=":", lw=1.3)
            )
        ax.annotate(
            str(j + 1),
            (row[OB_X] + 0.7 * row[OB_RO], row[OB_Y] + 0.7 * row[OB_RO]),
            color="0.3",
            fontsize=9,
        )
    tx, ty = trajectory.target
    if target_radius is not None:
        ax.add_patch(Circle((tx, ty), target_radius, fill=False, edgecolor=TARGET_COLOUR, lw=1.2))
    ax.plot([tx], [ty], "x", color=TARGET_COLOUR, ms=7, label="operator's target")

    sx, sy, _ = trajectory.start
    xs = np.concatenate([[sx], trajectory.column("x")]) if len(trajectory) else np.array([sx])
    ys = np.concatenate([[sy], trajectory.column("y")]) if len(trajectory) else np.array([sy])
    ax.plot(xs, ys, "-", color=PATH_COLOUR, lw=1.6, label="trajectory")
    ax.plot([sx], [sy], "o", mfc="white", mec=PATH_COLOUR, mew=1.6, ms=8, label="start")
    ax.plot([xs[-1]], [ys[-1]], "o", color=PATH_COLOUR, ms=8, label="end")

    if arrows and len(trajectory):
        u_h = trajectory.column("u_h").astype(np.float64)
        scale = u_h_max if u_h_max is not None else float(np.max(np.abs(u_h)))
        if scale > 0:
            poses = poses_before_steps(trajectory)
            rows = input_arrows(
                poses[:, 0], poses[:, 1], poses[:, 2], u_h, scale, arrow_length, arrow_every
            )
            if len(rows):
                ax.quiver(
                    rows[:, 0],
                    rows[:, 1],
                    rows[:, 2],
                    rows[:, 3],
                    angles="xy",
                    scale_units="xy",
                    scale=1.0,
                    width=0.0025,
                    headwidth=4,
                    headlength=4,
                    headaxislength=3.5,
                    color="black",
                    zorder=3,
                )
                ax.plot(
                    [],
                    [],
                    ls="none",
                    marker=r"$\leftarrow$",
                    ms=12,
                    color="black",
                    label="u_h (left of motion = ccw)",
                )
    if goal_points:
        for n, event in enumerate(trajectory.goal_events, start=1):
            ex, ey, gx, gy = event["entry_x"], event["entry_y"], event["goal_x"], event["goal_y"]
            ax.plot([ex, gx], [ey, gy], ":", color="black", lw=1.0)
            for px, py, colour in ((ex, ey, ENTRY_COLOUR), (gx, gy, GOAL_COLOUR)):
                ax.text(
                    px,
                    py,
                    str(n),
                    ha="center",
                    va="center",
                    fontsize=8,
                    color="white" if colour == ENTRY_COLOUR else "black",
                    bbox={"boxstyle": "square,pad=0.25", "fc": colour, "ec": "black", "lw": 0.6},
                    zorder=4,
                )
        ax.plot([], [], "s", color=GOAL_COLOUR, mec="black", label="goal point")
        ax.plot([], [], "s", color=ENTRY_COLOUR, mec="black", label="entry into M_d")
    ax.plot([], [], ":", color=BOUNDARY_COLOUR, label="M_d, M_h boundaries")
    pad = 0.03 * max(x_max - x_min, y_max - y_min)
    ax.set_xlim(x_min - pad, x_max + pad)
    ax.set_ylim(y_min - pad, y_max + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, color="0.92", lw=0.6)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def theta_tilde_figure(trajectory: Any, title: str | None = None) -> Figure:
    """theta_tilde(t) for the time the robot spends inside a danger set M_d (Fig. 12).

    theta_tilde = wrap(theta - theta_d) (Eq. 6) is plotted at the time the filter decided each
    step; every stay in M_d is its own curve, labelled with the obstacle whose field was on.
    """
    fig = Figure(figsize=(6.4, 3.4), layout="constrained")
    ax = fig.add_subplot()
    if len(trajectory):
        t = decision_times(trajectory)
        tt = trajectory.column("theta_tilde").astype(np.float64)
        zone = trajectory.column("zone")
        active = trajectory.column("active_obstacle")
        runs = visits(zone == "danger")
    else:
        runs = []
    for n, (a, b) in enumerate(runs, start=1):
        label = f"stay {n} in M_d (obstacle {int(active[a]) + 1})"
        ax.plot(t[a:b], tt[a:b], "-", lw=1.4, label=label)
    if not runs:
        ax.text(
            0.5,
            0.5,
            "the robot never entered a danger set M_d",
            ha="center",
            va="center",
            transform=ax.transAxes,
            color="0.4",
        )
    else:
        ax.legend(fontsize=8, frameon=False, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(r"$\tilde\theta$ (rad)")
    ax.grid(True, color="0.92", lw=0.6)
    ax.set_title(title or r"heading error $\tilde\theta$ inside $M_d$ (Fig. 12)", fontsize=10)
    return fig


def signals_figure(trajectory: Any, u_h_max: float | None = None) -> Figure:
    """u_h, u_a, omega and k_s over time; the time spent in M_h and M_d is shaded."""
    fig = Figure(figsize=(6.4, 6.4), layout="constrained")
    axes = fig.subplots(4, 1, sharex=True)
    if len(trajectory):
        t = decision_times(trajectory)
        dt = float(trajectory.column("t")[0])
        zone = trajectory.column("zone")
        series = [
            ("u_h", trajectory.column("u_h"), r"$u_h$ (rad/s)"),
            ("u_a", trajectory.column("u_a"), r"$u_a$ (rad/s)"),
            ("omega", trajectory.column("omega"), r"$\omega$ (rad/s)"),
            ("k_s", trajectory.column("k_s"), r"$k_s$"),
        ]
        for ax, (key, values, label) in zip(axes, series, strict=True):
            for name, shade in ZONE_SHADES.items():
                for a, b in visits(zone == name):
                    ax.axvspan(t[a], t[b - 1] + dt, color=shade, lw=0)
            ax.step(t, values, where="post", color=PATH_COLOUR, lw=1.1)
            if key in ("u_a", "omega"):
                mark_outliers(ax, t, values.astype(np.float64))
            if key == "omega":
                command = trajectory.column("omega_command")
                if not np.array_equal(command, values):
                    ax.step(t, command, where="post", color="0.5", lw=0.8, label="command")
                    ax.legend(fontsize=7, frameon=False)
            ax.set_ylabel(label)
            ax.grid(True, color="0.92", lw=0.6)
        if u_h_max is not None:
            axes[0].set_ylim(-1.1 * u_h_max, 1.1 * u_h_max)
        axes[3].set_ylim(-0.05, 1.05)
    axes[-1].set_xlabel("t (s)")
    handles = [Rectangle((0, 0), 1, 1, color=c) for c in ZONE_SHADES.values()]
    fig.legend(
        handles,
        ["robot in M_h", "robot in M_d"],
        fontsize=8,
        frameon=False,
        loc="outside lower center",
        ncol=2,
    )
    fig.suptitle(r"operator $u_h$, autonomy $u_a$, applied $\omega$ and allocation $k_s$")
    return fig


def mark_outliers(ax: Any, t: np.ndarray, values: np.ndarray, factor: float = 5.0) -> None:
    """Zoom the y axis to the bulk of ``values`` when a few samples dwarf it, and mark those.

    When max |v| exceeds ``factor`` times the 95th percentile of |v| (plus 1), the axis is limited
    to +-1.3 times that percentile (plus 1), each sample beyond is drawn as a red triangle at the
    edge (pointing the way it left), and the most extreme one is written out with its time:
    nothing is dropped silently.
    """
    magnitude = np.abs(values)
    if magnitude.size == 0:
        return
    bulk = float(np.percentile(magnitude, 95)) + 1.0
    if magnitude.max() <= factor * bulk:
        return
    limit = 1.3 * bulk
    ax.set_ylim(-limit, limit)
    beyond = magnitude > limit
    for sign, marker in ((1.0, "^"), (-1.0, "v")):
        side = beyond & (np.sign(values) == sign)
        edge = np.full(int(side.sum()), sign * 0.93 * limit)
        ax.plot(t[side], edge, marker, color=TARGET_COLOUR, ms=5, ls="none")
    k = int(np.argmax(magnitude))
    ax.annotate(
        f"peak {values[k]:.4g} at t = {t[k]:.2f} s (off scale)",
        (0.01, 0.04),
        xycoords="axes fraction",
        fontsize=7,
        color=TARGET_COLOUR,
    )


def save_figure(
    fig: Figure, stem: str | Path, formats: Sequence[str] = ("png", "svg"), dpi: int = 150
) -> list[Path]:
    """Write ``fig`` as ``stem.png``, ``stem.svg`` (each atomically); returns the paths."""
    paths = []
    for fmt in formats:
        if fmt not in ("png", "svg", "pdf"):
            raise ValueError(f"format={fmt!r} is invalid: use 'png', 'svg' or 'pdf'")
        buffer = io.BytesIO()
        fig.savefig(buffer, format=fmt, dpi=dpi, bbox_inches="tight")
        paths.append(atomic_write_bytes(Path(f"{stem}.{fmt}"), buffer.getvalue()))
    return paths


def write_episode_figures(
    trajectory: Any,
    folder: str | Path,
    prefix: str = "episode0",
    u_h_max: float | None = None,
    target_radius: float | None = None,
    formats: Sequence[str] = ("png", "svg"),
) -> list[Path]:
    """All figures of one episode into ``folder``: ``{prefix}_trajectory``, ``_goal_points``,
    ``_theta_tilde`` and ``_signals``, each in every format; returns the paths written."""
    folder = Path(folder)
    figures = {
        "trajectory": trajectory_figure(
            trajectory, u_h_max, arrows=True, target_radius=target_radius
        ),
        "goal_points": trajectory_figure(
            trajectory, u_h_max, arrows=False, goal_points=True, target_radius=target_radius
        ),
        "theta_tilde": theta_tilde_figure(trajectory),
        "signals": signals_figure(trajectory, u_h_max),
    }
    paths: list[Path] = []
    for name, fig in figures.items():
        paths += save_figure(fig, folder / f"{prefix}_{name}", formats)
    return paths
