"""Per-episode metrics of a recorded rollout (one definition each, used by scripts and benchmarks).

A :class:`~shared_env.rollout.Trajectory` holds one row per step; each metric here reads it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: Metric names in the order tables print them.
CORE_METRICS = (
    "steps",
    "collision",
    "success",
    "out_of_bounds",
    "timeout",
    "R_m",
    "min_clearance",
    "mean_k_s",
    "time_in_danger",
)


def min_center_distance(trajectory: Any) -> float:
    """R_m of Eq. (29): the least distance from the robot to an obstacle centre (m).

    Taken over the exact arcs of every step (``step_center_distance``), with the start pose.
    """
    values = trajectory.column("step_center_distance")
    start = trajectory.start_center_distance
    return float(min(np.min(values), start)) if values.size else float(start)


def min_clearance(trajectory: Any) -> float:
    """The least clearance d - r_o over the episode (m); negative means a collision."""
    values = trajectory.column("step_clearance")
    start = trajectory.start_clearance
    return float(min(np.min(values), start)) if values.size else float(start)


def mean_allocation(trajectory: Any) -> float:
    """Mean k_s over the steps of the episode."""
    values = trajectory.column("k_s")
    return float(np.mean(values)) if values.size else 0.0


def time_in_danger(trajectory: Any, dt: float) -> float:
    """Seconds the filter spent deciding inside a danger set M_d."""
    zones = trajectory.column("zone")
    return float(np.count_nonzero(zones == "danger") * dt)


def episode_summary(trajectory: Any, dt: float) -> dict[str, Any]:
    """The core metrics of one episode."""
    last = trajectory.last_info
    collision = bool(last.get("collision", False))
    success = bool(last.get("success", False))
    out_of_bounds = bool(last.get("out_of_bounds", False))
    return {
        "steps": len(trajectory),
        "collision": collision,
        "success": success,
        "out_of_bounds": out_of_bounds,
        "timeout": bool(trajectory.truncated and not (collision or success or out_of_bounds)),
        "R_m": min_center_distance(trajectory),
        "min_clearance": min_clearance(trajectory),
        "mean_k_s": mean_allocation(trajectory),
        "time_in_danger": time_in_danger(trajectory, dt),
    }


def format_table(rows: list[dict[str, Any]], columns: list[str] | None = None) -> str:
    """A plain-text table of dict rows (floats to 4 significant digits)."""
    if not rows:
        return "(no rows)"
    columns = columns or list(rows[0])

    def cell(value: Any) -> str:
        if isinstance(value, bool):
            return "yes" if value else "no"
        if isinstance(value, float):
            return "nan" if math.isnan(value) else f"{value:.4g}"
        return str(value)

    body = [[cell(row.get(c, "")) for c in columns] for row in rows]
    widths = [max(len(c), *(len(r[k]) for r in body)) for k, c in enumerate(columns)]
    lines = ["  ".join(c.rjust(w) for c, w in zip(columns, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(v.rjust(w) for v, w in zip(r, widths, strict=True)) for r in body]
    return "\n".join(lines)
