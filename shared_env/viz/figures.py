"""Paper-style matplotlib figures of a recorded episode (a rollout ``Trajectory``).

Following Ton, Kan & Mehta (2017):

* :func:`trajectory_figure`: the trajectory plot of Figs. 7-9 (obstacles filled yellow, the
  danger boundary dashed and the hysteresis boundary dotted, in two greens; the path in blue with
  a hollow start and a solid end circle; black arrows of the operator's input u_h across the
  path, to the left for a counter-clockwise command, of length proportional to |u_h|, thinned so
  that no two lie closer than ARROW_SPACING); with ``goal_points=True`` the goal points of Fig. 10
  (cyan boxes) joined by dotted black lines to where they were generated on entering M_d (purple
  boxes), nearly coinciding boxes merged into one.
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
from matplotlib.patheffects import withStroke

from shared_env.analysis.io import atomic_write_bytes
from shared_env.model.allocation import OB_RD, OB_RH, OB_RO, OB_X, OB_Y
from shared_env.viz.drawing import input_arrows

#: Colours of the paper's figures.
OBSTACLE_COLOUR = "#f0c81e"
BOUNDARY_COLOUR = "#2a9642"
HYSTERESIS_COLOUR = "#8cc79a"
PATH_COLOUR = "#1f46c8"
GOAL_COLOUR = "#00bed2"
ENTRY_COLOUR = "#8c28aa"
TARGET_COLOUR = "#c81e1e"
ZONE_SHADES = {"hysteresis": "#f5d9a8", "danger": "#f4b4b4"}

#: Input arrows: length (m) at |u_h| = U_h, spacing (steps) along the path, and the least
#: distance (m) between two arrows' bases (a path that passes a place many times gets one arrow
#: there, not one per pass).
ARROW_LENGTH = 0.2
ARROW_EVERY = 8
ARROW_SPACING = 0.3

#: Goal points (and entry points) closer than this fraction of the workspace's larger side share
#: one marker, labelled with all their numbers.
MARKER_MERGE_FRACTION = 0.04


def thin_arrows(rows: np.ndarray, spacing: float) -> np.ndarray:
    """The arrows of ``rows`` (x0, y0, dx, dy), in order, keeping one only when its base is at
    least ``spacing`` metres from every base kept before it."""
    kept: list[int] = []
    for k in range(len(rows)):
        if all(np.hypot(*(rows[k, :2] - rows[j, :2])) >= spacing for j in kept):
            kept.append(k)
    return rows[kept]


def merge_points(points: Sequence[tuple[float, float]], tolerance: float) -> list[list[int]]:
    """Indices of ``points`` grouped so that each group's points lie within ``tolerance`` of its
    first point (greedy, in order); groups in order of their first point."""
    groups: list[list[int]] = []
    for k, (px, py) in enumerate(points):
        for group in groups:
            gx, gy = points[group[0]]
            if np.hypot(px - gx, py - gy) <= tolerance:
                group.append(k)
                break
        else:
            groups.append([k])
    return groups


def compact_numbers(numbers: Sequence[int]) -> str:
    """A short label of sorted event numbers: "4", "1,3,5", or "1..13 (7)" for more than 3."""
    if len(numbers) <= 3:
        return ",".join(str(n) for n in numbers)
    return f"{numbers[0]}..{numbers[-1]} ({len(numbers)})"


def label_position(
    centre: tuple[float, float], r_o: float, r_h: float, path: np.ndarray
) -> tuple[float, float]:
    """Where to write an obstacle's number: its centre, unless the path comes within ``0.6 r_o``
    of it; then the one of eight points just outside the hysteresis boundary farthest from the
    path. ``path`` is (N, 2)."""
    cx, cy = centre
    if len(path) == 0:
        return cx, cy

    def clearance(px: float, py: float) -> float:
        return float(np.min(np.hypot(path[:, 0] - px, path[:, 1] - py)))

    if clearance(cx, cy) >= 0.6 * r_o:
        return cx, cy
    angles = np.linspace(0.25 * np.pi, 2.25 * np.pi, 8, endpoint=False)
    ring = r_h + 0.12
    candidates = [(cx + ring * np.cos(a), cy + ring * np.sin(a)) for a in angles]
    return max(candidates, key=lambda c: clearance(*c))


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
    arrow_spacing: float = ARROW_SPACING,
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
        arrow_spacing: least distance (m) between two arrows' bases (:func:`thin_arrows`).

    The danger boundary (M_d) is dashed dark green, the hysteresis boundary (M_h) dotted light
    green; each obstacle's number sits where the path does not pass (:func:`label_position`);
    goal points that nearly coincide share one marker (:func:`merge_points`).
    """
    fig = Figure(figsize=(6.4, 6.0), layout="constrained")
    ax = fig.add_subplot()
    x_min, x_max, y_min, y_max = trajectory.bounds
    ax.add_patch(
        Rectangle((x_min, y_min), x_max - x_min, y_max - y_min, fill=False, edgecolor="0.4", lw=1.2)
    )
    sx, sy, _ = trajectory.start
    xs = np.concatenate([[sx], trajectory.column("x")]) if len(trajectory) else np.array([sx])
    ys = np.concatenate([[sy], trajectory.column("y")]) if len(trajectory) else np.array([sy])
    path = np.column_stack([xs, ys])
    for j, row in enumerate(trajectory.obstacles):
        centre = (row[OB_X], row[OB_Y])
        ax.add_patch(Circle(centre, row[OB_RO], facecolor=OBSTACLE_COLOUR, edgecolor="none"))
        ax.add_patch(
            Circle(centre, row[OB_RD], fill=False, edgecolor=BOUNDARY_COLOUR, ls="--", lw=1.3)
        )
        ax.add_patch(
            Circle(centre, row[OB_RH], fill=False, edgecolor=HYSTERESIS_COLOUR, ls=":", lw=1.3)
        )
        ax.text(
            *label_position(centre, row[OB_RO], row[OB_RH], path),
            str(j + 1),
            color="0.2",
            fontsize=9,
            fontweight="bold",
            ha="center",
            va="center",
            zorder=5,
            path_effects=[withStroke(linewidth=2.5, foreground="white")],
        )
    tx, ty = trajectory.target
    if target_radius is not None:
        ax.add_patch(Circle((tx, ty), target_radius, fill=False, edgecolor=TARGET_COLOUR, lw=1.2))
    ax.plot([tx], [ty], "x", color=TARGET_COLOUR, ms=7, label="operator's target")

    ax.plot(xs, ys, "-", color=PATH_COLOUR, lw=1.6, label="trajectory", zorder=4)
    ax.plot([sx], [sy], "o", mfc="white", mec=PATH_COLOUR, mew=1.6, ms=8, label="start", zorder=6)
    ax.plot([xs[-1]], [ys[-1]], "o", color=PATH_COLOUR, ms=8, label="end", zorder=6)

    if arrows and len(trajectory):
        u_h = trajectory.column("u_h").astype(np.float64)
        scale = u_h_max if u_h_max is not None else float(np.max(np.abs(u_h)))
        if scale > 0:
            poses = poses_before_steps(trajectory)
            rows = input_arrows(
                poses[:, 0], poses[:, 1], poses[:, 2], u_h, scale, arrow_length, arrow_every
            )
            rows = thin_arrows(rows, arrow_spacing)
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
                    color="0.15",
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
        events = trajectory.goal_events
        tolerance = MARKER_MERGE_FRACTION * max(x_max - x_min, y_max - y_min)
        for event in events:
            ex, ey, gx, gy = event["entry_x"], event["entry_y"], event["goal_x"], event["goal_y"]
            ax.plot([ex, gx], [ey, gy], ":", color="black", lw=0.8, zorder=3)
        for keys, colour in (
            (("entry_x", "entry_y"), ENTRY_COLOUR),
            (("goal_x", "goal_y"), GOAL_COLOUR),
        ):
            points = [(e[keys[0]], e[keys[1]]) for e in events]
            for group in merge_points(points, tolerance):
                px, py = points[group[0]]
                ax.text(
                    px,
                    py,
                    compact_numbers([k + 1 for k in group]),
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="white" if colour == ENTRY_COLOUR else "black",
                    bbox={"boxstyle": "square,pad=0.25", "fc": colour, "ec": "black", "lw": 0.6},
                    zorder=5,
                )
        ax.plot([], [], "s", color=GOAL_COLOUR, mec="black", label="goal point")
        ax.plot([], [], "s", color=ENTRY_COLOUR, mec="black", label="entry into M_d")
    ax.plot([], [], "--", color=BOUNDARY_COLOUR, label="M_d boundary (r_d)")
    ax.plot([], [], ":", color=HYSTERESIS_COLOUR, lw=1.6, label="M_h boundary (r_h)")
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
    step; every stay in M_d is its own curve, coloured by the obstacle whose field was on, with
    one legend entry per obstacle.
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
    colours = {}
    stays: dict[int, int] = {}
    for a, _ in runs:
        obstacle = int(active[a])
        stays[obstacle] = stays.get(obstacle, 0) + 1
    for a, b in runs:
        obstacle = int(active[a])
        first = obstacle not in colours
        if first:
            colours[obstacle] = f"C{len(colours) % 10}"
        count = stays[obstacle]
        label = f"obstacle {obstacle + 1} ({count} stay{'s' if count > 1 else ''})"
        ax.plot(
            t[a:b],
            tt[a:b],
            "-",
            lw=1.2,
            color=colours[obstacle],
            label=label if first else None,
            gid=f"stay in M_d of obstacle {obstacle + 1}",
        )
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
    ax.set_title(
        title or r"heading error $\tilde\theta$ while inside a danger set $M_d$", fontsize=10
    )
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
    edge (pointing the way it left), and the count and the most extreme one, with its time, are
    written above the panel: nothing is dropped silently.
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
    ax.set_title(
        f"{int(beyond.sum())} samples off scale (red triangles); peak {values[k]:.3g} "
        f"at t = {t[k]:.2f} s",
        loc="right",
        fontsize=8,
        color=TARGET_COLOUR,
        pad=3,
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
