"""Recorded sessions: everything needed to play an episode back exactly, and the playback.

A :class:`Session` holds the scenario, the filter's name, the full configuration, the seed and
every step of an episode (the recorded info values, the pose reached, the action sent and the
outcome flags, see :data:`shared_env.analysis.rollout.RECORDED_KEYS` and :data:`OUTCOME_KEYS`),
plus free-form metadata. It is saved as one
JSON file
(floats written with ``repr``, so they read back bit for bit) with a CSV of the steps next to it.

Because the env is deterministic (same seed, same actions, same trajectory), :func:`replay`
rebuilds the env, resets it with the recorded seed, sends the recorded actions and checks that
every step lands on the recorded pose.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from shared_env.analysis.io import write_csv, write_json
from shared_env.analysis.rollout import Trajectory, run_episode
from shared_env.config import EnvConfig
from shared_env.env import SharedControlEnv
from shared_env.filters import FILTERS
from shared_env.scenarios import Scenario, scenario_from_mapping

#: Identifies the file layout.
SESSION_FORMAT = "shared_env.analysis.session/1"
#: The pose reached, recorded at every step.
POSE_KEYS = ("x", "y", "theta")
#: How the episode ended, recorded at every step (True only at the last one).
OUTCOME_KEYS = ("collision", "success", "out_of_bounds")


def _is_finite_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dataclass
class Session:
    """One recorded episode and how to reproduce it.

    Attributes:
        scenario: :meth:`Scenario.to_dict` of the scenario.
        filter: name of a built-in filter (see :func:`shared_env.list_filters`).
        config: :meth:`EnvConfig.to_dict` of the configuration.
        seed: the seed the episode was reset with.
        steps: one dict per step (recorded info values, x, y, theta, action, reward, ...).
        meta: where the session came from (free-form).
    """

    scenario: dict[str, Any]
    filter: str
    config: dict[str, Any]
    seed: int
    steps: list[dict[str, Any]] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Check every field before anything is built or run: ValueError (or ConfigError)
        naming the field and the value; the scenario and the configuration are built once here,
        so an absurd value is refused at load time, never by a hang or a huge allocation."""
        if not isinstance(self.filter, str) or self.filter not in FILTERS:
            raise ValueError(
                f"filter={self.filter!r} is invalid for a session: use a built-in filter name "
                f"from {sorted(FILTERS)}"
            )
        if (
            not isinstance(self.seed, int)
            or isinstance(self.seed, bool)
            or not 0 <= self.seed < 2**63
        ):
            raise ValueError(f"seed={self.seed!r} is invalid: must be an integer in [0, 2**63)")
        for name in ("scenario", "config", "meta"):
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"{name}={getattr(self, name)!r} is invalid: must be a mapping")
        if not isinstance(self.steps, list):
            raise ValueError(f"steps={self.steps!r} is invalid: must be a list of step records")
        max_steps = self.make_config().max_steps
        self.make_scenario()
        if len(self.steps) > max_steps:
            raise ValueError(
                f"steps has {len(self.steps)} records: more than max_steps={max_steps} of the "
                "session's configuration"
            )
        for k, row in enumerate(self.steps):
            if not isinstance(row, dict):
                raise ValueError(f"steps[{k}]={row!r} is invalid: must be a mapping")
            for key in ("action", *POSE_KEYS):
                value = row.get(key)
                if not _is_finite_number(value):
                    raise ValueError(f"steps[{k}].{key}={value!r} is invalid: must be finite")
            for key in OUTCOME_KEYS:
                if key in row and not isinstance(row[key], bool):
                    raise ValueError(f"steps[{k}].{key}={row[key]!r} is invalid: must be a bool")

    @classmethod
    def from_trajectory(
        cls,
        trajectory: Trajectory,
        env: SharedControlEnv,
        filter_name: str,
        seed: int,
        meta: dict[str, Any] | None = None,
    ) -> Session:
        """The session of an episode recorded in ``env`` (reset with ``seed``).

        Each step also records the outcome flags (``collision``, ``success``,
        ``out_of_bounds``): False before the last step, the episode's outcome at the last.
        """
        base = env.unwrapped
        steps = [dict(row) for row in trajectory.records]
        for k, row in enumerate(steps):
            last = k == len(steps) - 1
            for key in OUTCOME_KEYS:
                row[key] = bool(trajectory.last_info.get(key, False)) if last else False
        return cls(
            scenario=base.scenario.to_dict(),
            filter=filter_name,
            config=base.config.to_dict(),
            seed=int(seed),
            steps=steps,
            meta=dict(meta or {}),
        )

    # --- files ------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "format": SESSION_FORMAT,
            "scenario": self.scenario,
            "filter": self.filter,
            "config": self.config,
            "seed": self.seed,
            "meta": self.meta,
            "steps": self.steps,
        }

    def save(self, path: str | Path) -> list[Path]:
        """Write ``path`` (JSON) and the steps as CSV next to it; returns both paths."""
        path = Path(path)
        if path.suffix.lower() != ".json":
            raise ValueError(f"session path={str(path)!r} is invalid: use a .json file")
        written = [write_json(path, self.to_dict())]
        if self.steps:
            written.append(write_csv(path.with_suffix(".csv"), self.steps))
        return written

    @classmethod
    def load(cls, path: str | Path) -> Session:
        """Read a session written by :meth:`save`; ValueError naming what is wrong."""
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError) as error:
            raise ValueError(f"session file {str(path)!r} is unreadable: {error}") from error
        except json.JSONDecodeError as error:
            raise ValueError(f"session file {str(path)!r} is invalid JSON: {error}") from error
        if not isinstance(data, dict) or data.get("format") != SESSION_FORMAT:
            found = data.get("format") if isinstance(data, dict) else type(data).__name__
            raise ValueError(
                f"session file {str(path)!r}: format={found!r} is invalid: "
                f"expected {SESSION_FORMAT!r}"
            )
        missing = [k for k in ("scenario", "filter", "config", "seed", "steps") if k not in data]
        if missing:
            raise ValueError(f"session file {str(path)!r} is invalid: missing {missing}")
        try:
            return cls(
                scenario=data["scenario"],
                filter=data["filter"],
                config=data["config"],
                seed=data["seed"],
                steps=data["steps"],
                meta=data.get("meta", {}),
            )
        except ValueError as error:
            raise type(error)(f"session file {str(path)!r}: {error}") from error

    # --- playback ---------------------------------------------------------------------------
    @property
    def actions(self) -> np.ndarray:
        """The recorded actions, shape (steps,)."""
        return np.asarray([row["action"] for row in self.steps], dtype=np.float64)

    def make_scenario(self) -> Scenario:
        return scenario_from_mapping(self.scenario)

    def make_config(self) -> EnvConfig:
        return EnvConfig.from_mapping(self.config)

    def make_env(self, render_mode: str | None = None) -> SharedControlEnv:
        """A fresh env with the session's scenario, filter and configuration."""
        return SharedControlEnv(
            scenario=self.make_scenario(),
            filter=self.filter,
            config=self.make_config(),
            render_mode=render_mode,
        )


class ActionReplay:
    """Plays back a fixed sequence of actions, one per call (a driver for :func:`run_episode`)."""

    def __init__(self, actions: np.ndarray) -> None:
        self.actions = np.asarray(actions, dtype=np.float64).reshape(-1)
        self.index = 0

    def reset(self, seed: int | None = None) -> None:
        self.index = 0

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        if self.index >= self.actions.size:
            raise ValueError(f"replay ran past the {self.actions.size} recorded actions")
        action = np.array([self.actions[self.index]], dtype=np.float64)
        self.index += 1
        return action


@dataclass
class ReplayResult:
    """The replayed episode and how it compares with the recording.

    Attributes:
        trajectory: the replayed episode.
        matches: True when the replay has as many steps and lands on every recorded pose
            exactly, with the same outcome.
        max_pose_error: largest |difference| of x, y or theta over the steps (m or rad).
        first_mismatch: index of the first step whose pose differs, or None.
        message: one line saying what was checked and the result.
    """

    trajectory: Trajectory
    matches: bool
    max_pose_error: float
    first_mismatch: int | None
    message: str


def replay(session: Session, env: Any = None) -> ReplayResult:
    """Play ``session`` back (in ``env`` if given, e.g. one wrapped to record video).

    The env is reset with the recorded seed and driven by the recorded actions; the check is that
    the same seed and the same actions give the same trajectory, step for step.
    """
    env = env if env is not None else session.make_env()
    steps = len(session.steps)
    trajectory = run_episode(env, ActionReplay(session.actions), seed=session.seed, max_steps=steps)
    recorded = np.asarray([[r[k] for k in POSE_KEYS] for r in session.steps], dtype=np.float64)
    replayed = np.asarray([[r[k] for k in POSE_KEYS] for r in trajectory.records], dtype=np.float64)
    n = min(len(recorded), len(replayed))
    errors = np.abs(recorded[:n] - replayed[:n]).max(axis=1) if n else np.zeros(0)
    max_error = float(errors.max()) if n else 0.0
    differing = np.flatnonzero(errors != 0.0)
    first = int(differing[0]) if differing.size else None
    same_length = len(recorded) == len(replayed)
    # Sessions saved before the outcome flags were recorded carry none: only poses are compared.
    same_outcome = all(
        bool(session.steps[-1][key]) == bool(trajectory.last_info.get(key, False))
        for key in OUTCOME_KEYS
        if steps and key in session.steps[-1]
    )
    matches = same_length and first is None and same_outcome
    if matches:
        message = (
            f"replay matches the recording: {steps} steps, same seed ({session.seed}) and "
            f"actions gave the same poses exactly (max |error| = {max_error:.3g})"
        )
    else:
        parts = []
        if not same_length:
            parts.append(f"{len(replayed)} steps replayed vs {len(recorded)} recorded")
        if first is not None:
            parts.append(f"poses differ from step {first} (max |error| = {max_error:.3g})")
        if not same_outcome:
            parts.append("the outcome differs")
        message = "replay does NOT match the recording: " + "; ".join(parts)
    return ReplayResult(trajectory, matches, max_error, first, message)
