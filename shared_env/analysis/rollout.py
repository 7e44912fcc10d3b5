"""Run an operator in an environment and record what happened, step by step."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from shared_env.env import SharedControlEnv
from shared_env.sim.layout import RECORDED_KEYS

__all__ = ["RECORDED_KEYS", "Trajectory", "run_episode"]


@dataclass
class Trajectory:
    """One episode: the start, then one record per step (info values, pose, action, reward)."""

    start: tuple[float, float, float]
    target: tuple[float, float]
    obstacles: np.ndarray
    bounds: tuple[float, float, float, float]
    start_clearance: float
    start_center_distance: float
    records: list[dict[str, Any]] = field(default_factory=list)
    goal_events: list[dict[str, float]] = field(default_factory=list)
    truncated: bool = False
    last_info: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.records)

    def column(self, key: str) -> np.ndarray:
        """The values of one recorded key over the steps."""
        return np.asarray([r[key] for r in self.records])

    def rows(self) -> list[dict[str, Any]]:
        """Per-step rows (for CSV)."""
        return list(self.records)


def run_episode(
    env: SharedControlEnv,
    operator: Any,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    max_steps: int | None = None,
) -> Trajectory:
    """Run one episode of ``operator`` in ``env`` (unwrapped or wrapped) and record it."""
    base = env.unwrapped
    obs, info = env.reset(seed=seed, options=options)
    if hasattr(operator, "reset"):
        operator.reset(seed)
    episode = base.episode
    trajectory = Trajectory(
        start=episode.start,
        target=episode.target,
        obstacles=episode.obstacles.copy(),
        bounds=episode.bounds,
        start_clearance=info["clearance"],
        start_center_distance=info["step_center_distance"],
    )
    steps = 0
    limit = max_steps if max_steps is not None else base.config.max_steps
    while steps < limit:
        action = operator.act(obs, info)
        pose_before = info["pose"]
        obs, reward, terminated, truncated, info = env.step(action)
        record = {key: info[key] for key in RECORDED_KEYS}
        record["x"], record["y"], record["theta"] = info["pose"]
        record["action"] = float(np.asarray(action).reshape(-1)[0])
        record["reward"] = reward
        trajectory.records.append(record)
        if info["goal_switched"] and info["goal_point"] is not None:
            trajectory.goal_events.append(
                {
                    "t": info["t"],
                    "entry_x": pose_before[0],
                    "entry_y": pose_before[1],
                    "goal_x": info["goal_point"][0],
                    "goal_y": info["goal_point"][1],
                    "obstacle": info["active_obstacle"],
                }
            )
        steps += 1
        if terminated or truncated:
            trajectory.truncated = bool(truncated)
            break
    else:
        trajectory.truncated = True
    trajectory.last_info = info
    return trajectory
