"""Run an operator in an environment and record what happened, step by step.

:func:`run_episode` records one episode of a single env as a :class:`Trajectory` (a dict per
step). :func:`run_batch_episodes` runs one episode in each env of a vector env with one batched
operator and records each as an :class:`EpisodeColumns` (an array per key); both give the
metrics of :mod:`shared_env.analysis.metrics` the same values (``column``, ``start``,
``last_info``, ...), since env i of a vector env follows the single env with the same seed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from shared_env.env import SharedControlEnv
from shared_env.sim.layout import INFO_OUTPUTS, RECORDED_KEYS, STATE_INFO_COLUMNS, output_column
from shared_env.vector import SharedControlVectorEnv

__all__ = [
    "RECORDED_KEYS",
    "EpisodeColumns",
    "EpisodeStart",
    "Trajectory",
    "run_batch_episodes",
    "run_episode",
]


@dataclass
class EpisodeStart:
    """What every recorded episode holds besides its steps: the map, the start, the clearances
    at the start, the goal points generated on the way, how it ended and its last info."""

    start: tuple[float, float, float]
    target: tuple[float, float]
    obstacles: np.ndarray
    bounds: tuple[float, float, float, float]
    start_clearance: float
    start_center_distance: float
    goal_events: list[dict[str, float]] = field(default_factory=list)
    truncated: bool = False
    last_info: dict[str, Any] = field(default_factory=dict)


@dataclass
class Trajectory(EpisodeStart):
    """One episode: the start, then one record per step (info values, pose, action, reward)."""

    records: list[dict[str, Any]] = field(default_factory=list)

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


@dataclass
class EpisodeColumns(EpisodeStart):
    """One episode as one array per recorded key (what :meth:`Trajectory.column` returns for
    the same episode): the info keys of :data:`RECORDED_KEYS`, the pose after each step (``x``,
    ``y``, ``theta``), the operator's ``action`` and the ``reward``."""

    columns: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.columns.get("t", ()))

    def column(self, key: str) -> np.ndarray:
        """The values of one recorded key over the steps (a new array, as from a Trajectory)."""
        return self.columns[key].copy()

    @property
    def records(self) -> list[dict[str, Any]]:
        """The steps as :class:`Trajectory` holds them (a dict per step, Python scalars)."""
        lists = {key: values.tolist() for key, values in self.columns.items()}
        return [{key: lists[key][k] for key in lists} for k in range(len(self))]

    def rows(self) -> list[dict[str, Any]]:
        """Per-step rows (for CSV)."""
        return self.records


#: How the recorded info keys are read from the kernel's output rows: (key, column, kind).
_RECORDED = tuple((key, *INFO_OUTPUTS[key]) for key in RECORDED_KEYS)
_RECORDED_COLUMNS = np.array([col for _, col, _ in _RECORDED], dtype=np.int64)


def run_batch_episodes(
    env: SharedControlVectorEnv, operator: Any, seeds: Sequence[int]
) -> list[EpisodeColumns]:
    """One episode per env of ``env`` (``num_envs == len(seeds)``), env i reset with
    ``seeds[i]``, all driven by one call of ``operator.act`` per step.

    The operator is reset with the list of seeds, so an operator whose envs of a batch act as
    independent operators seeded ``seeds[i]`` (``agents.StatefulOperator``) makes episode i the
    one :func:`run_episode` records for ``seeds[i]``. The envs are stepped until every one has
    ended once (an env that ended is autoreset by the vector env and no longer recorded), at
    most ``config.max_steps`` steps.
    """
    n = env.num_envs
    if len(seeds) != n:
        raise ValueError(f"seeds has {len(seeds)} entries: expected num_envs={n}")
    if env.autoreset_mode != AutoresetMode.NEXT_STEP:
        raise ValueError(
            f"autoreset_mode={env.autoreset_mode.value!r} is invalid: run_batch_episodes reads "
            "each episode's last step after it, which SameStep has already replaced; use NextStep"
        )
    seeds = [int(seed) for seed in seeds]
    obs, infos = env.reset(seed=seeds)
    if hasattr(operator, "reset"):
        operator.reset(seeds)
    state = env.state
    episodes = [state.episode(i) for i in range(n)]
    start_clearance = np.asarray(infos["clearance"], dtype=np.float64)
    start_center = np.asarray(infos["step_center_distance"], dtype=np.float64)
    start_poses = np.asarray(infos["pose"], dtype=np.float64)
    limit = env.config.max_steps
    # One (n, k) array per step, stacked at the end: memory grows with the steps run.
    outputs: list[np.ndarray] = []
    poses: list[np.ndarray] = []
    actions: list[np.ndarray] = []
    rewards: list[np.ndarray] = []
    lengths = np.full(n, limit, dtype=np.int64)
    truncated = np.ones(n, dtype=bool)
    last_infos: list[dict[str, Any]] = [{} for _ in range(n)]
    running = np.ones(n, dtype=bool)
    for step in range(limit):
        action = operator.act(obs, infos)
        obs, reward, terminated, truncated_now, infos = env.step(action)
        outputs.append(state.outputs[:, _RECORDED_COLUMNS])
        poses.append(state.fstate[:, STATE_INFO_COLUMNS])  # pose, then goal point
        actions.append(np.asarray(action, dtype=np.float64).reshape(n))
        rewards.append(np.asarray(reward, dtype=np.float64))
        ended = running & (terminated | truncated_now)
        for i in np.flatnonzero(ended):
            lengths[i] = step + 1
            truncated[i] = truncated_now[i]
            last_infos[i] = state.info(int(i))
        running &= ~ended
        if not running.any():
            break
    for i in np.flatnonzero(running):  # the step limit without the env's own truncation
        last_infos[i] = state.info(int(i))
    recorded = [np.stack(steps) for steps in (outputs, poses, actions, rewards)]
    return [
        _episode_columns(
            episodes[i],
            start_poses[i],
            float(start_clearance[i]),
            float(start_center[i]),
            *(values[: lengths[i], i] for values in recorded),
            bool(truncated[i]),
            last_infos[i],
        )
        for i in range(n)
    ]


def _episode_columns(
    episode: Any,
    start_pose: np.ndarray,
    start_clearance: float,
    start_center: float,
    outputs: np.ndarray,
    poses: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    truncated: bool,
    last_info: dict[str, Any],
) -> EpisodeColumns:
    """One env's recorded steps as an :class:`EpisodeColumns` (goal events as
    :func:`run_episode` finds them)."""
    columns = {
        key: output_column(kind, outputs[:, k]) for k, (key, _, kind) in enumerate(_RECORDED)
    }
    columns["x"], columns["y"], columns["theta"] = (poses[:, k].copy() for k in range(3))
    columns["action"] = actions.copy()
    columns["reward"] = rewards.copy()
    goal_x, goal_y = poses[:, 3], poses[:, 4]
    before = np.vstack([start_pose[None, :2], poses[:-1, :2]])
    events = [
        {
            "t": float(columns["t"][k]),
            "entry_x": float(before[k, 0]),
            "entry_y": float(before[k, 1]),
            "goal_x": float(goal_x[k]),
            "goal_y": float(goal_y[k]),
            "obstacle": int(columns["active_obstacle"][k]),
        }
        for k in np.flatnonzero(columns["goal_switched"] & ~np.isnan(goal_x))
    ]
    return EpisodeColumns(
        start=episode.start,
        target=episode.target,
        obstacles=episode.obstacles.copy(),
        bounds=episode.bounds,
        start_clearance=start_clearance,
        start_center_distance=start_center,
        columns=columns,
        goal_events=events,
        truncated=truncated,
        last_info=last_info,
    )
