"""The paper's keyboard operator: arrow keys whose command ramps up while held (Sec. 4.1).

Ton, Kan & Mehta (2017), Sec. 4.1: the operator steers with the left and right arrow keys (left =
counter-clockwise, right = clockwise); "the longer the human held down the button, the control
input grew linearly in magnitude until it reached a designed saturation level". Here, with the
key held for the n-th consecutive control period of length dt::

    u_h = s * min(rate * n * dt, U_sat),   s = +1 (left) or -1 (right)

and u_h = 0 in a period with no key held (release returns to 0 at once). ``rate`` (rad/s^2) and
``U_sat`` are not given in the paper; the defaults saturate at the env's U_h = 2 rad/s after
0.5 s. Pressing the other key while one is held switches to it and restarts its ramp from zero;
releasing it falls back to the key still held, restarting that one's ramp.

The keys come from a *key source*: a :class:`KeySchedule` of (t_start, t_end, key) presses for
tests and scripted reproductions (e.g. Table II's persistent left key), or :class:`PygameKeys`,
the live arrow-key state of a pygame window. :class:`TeleopSession` drives a rendered env with
live keys and records the session for ``scripts/rollout.py --replay``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from agents.base import BaseOperator

#: Key names and the sign of the command they give (left = counter-clockwise = positive).
KEY_SIGNS = {"left": 1, "right": -1}
KEY_NAMES = {1: "left", -1: "right", 0: "none"}

#: Ramp rate (rad/s^2) when none is given: U_h = 2 rad/s is reached after 0.5 s.
DEFAULT_RATE = 4.0


def ramp_value(held_periods: int, rate: float, dt: float, saturation: float) -> float:
    """|u_h| after the key has been held for ``held_periods`` control periods (Sec. 4.1)."""
    return min(rate * held_periods * dt, saturation)


class KeySource(Protocol):
    """Which arrow key is held at time t: +1 (left), -1 (right) or 0 (none)."""

    def direction(self, t: float) -> int: ...


@dataclass(frozen=True)
class KeySchedule:
    """Scripted key presses: (t_start, t_end, "left" | "right"), held for t_start <= t < t_end.

    Where presses overlap, the one that started last is the key in effect (as a person pressing
    the second key while still holding the first). ``t_end`` may be ``inf`` (held to the end).
    """

    presses: tuple[tuple[float, float, str], ...]

    def __post_init__(self) -> None:
        rows = []
        for k, press in enumerate(self.presses):
            if len(press) != 3:
                raise ValueError(
                    f"presses[{k}]={press!r} is invalid: expected (t_start, t_end, key)"
                )
            t_start, t_end, key = float(press[0]), float(press[1]), press[2]
            if not (math.isfinite(t_start) and t_start >= 0):
                raise ValueError(f"presses[{k}].t_start={press[0]!r} is invalid: must be >= 0")
            if math.isnan(t_end) or t_end <= t_start:
                raise ValueError(
                    f"presses[{k}].t_end={press[1]!r} is invalid: must be > t_start={t_start!r}"
                )
            if key not in KEY_SIGNS:
                raise ValueError(f"presses[{k}].key={key!r} is invalid: use 'left' or 'right'")
            rows.append((t_start, t_end, key))
        object.__setattr__(self, "presses", tuple(rows))

    @classmethod
    def of(cls, presses: KeySchedule | Iterable[Sequence[Any]]) -> KeySchedule:
        """A schedule from a schedule or an iterable of (t_start, t_end, key)."""
        if isinstance(presses, KeySchedule):
            return presses
        return cls(tuple(tuple(p) for p in presses))

    def direction(self, t: float) -> int:
        latest, sign = -math.inf, 0
        for t_start, t_end, key in self.presses:
            if t_start <= t < t_end and t_start >= latest:
                latest, sign = t_start, KEY_SIGNS[key]
        return sign


class PygameKeys:
    """Live arrow-key state from pygame KEYDOWN / KEYUP events (posted or typed).

    Feed every event of the window to :meth:`handle`; the key in effect is the most recently
    pressed arrow key still held. pygame is imported on creation.
    """

    def __init__(self) -> None:
        import pygame

        self.pygame = pygame
        self.codes = {pygame.K_LEFT: "left", pygame.K_RIGHT: "right"}
        self.held: list[str] = []

    def handle(self, event: Any) -> None:
        """Update the held keys from one pygame event (others are ignored)."""
        name = self.codes.get(getattr(event, "key", None))
        if name is None:
            return
        if event.type == self.pygame.KEYDOWN and name not in self.held:
            self.held.append(name)
        elif event.type == self.pygame.KEYUP and name in self.held:
            self.held.remove(name)

    def release_all(self) -> None:
        """Forget every held key (e.g. when the window loses focus)."""
        self.held.clear()

    def direction(self, t: float) -> int:
        return KEY_SIGNS[self.held[-1]] if self.held else 0


class KeyboardRamp(BaseOperator):
    """The paper's keyboard input device as an operator (Sec. 4.1, see the module docstring).

    The action is the deflection ``u_h / u_h_max`` (u_h_max: the env's U_h). Time comes from
    ``info["t"]`` when given (a time that does not increase marks a new episode of that env),
    else from the operator's own count of calls since :meth:`reset`. With a batch of N
    observations every env has its own ramp; all read the same key source.

    Args:
        schedule: scripted presses (a :class:`KeySchedule` or (t_start, t_end, key) tuples).
        keys: a live key source (e.g. :class:`PygameKeys`); give ``schedule`` or ``keys``, or
            neither for an operator that never presses a key.
        rate: growth of |u_h| while a key is held (rad/s^2, > 0).
        u_h_max: the env's U_h (rad/s): the |u_h| of a full deflection.
        saturation: largest |u_h| of the device (rad/s); default ``u_h_max``.
        dt: control period of the env (s).
    """

    batches_exactly = True

    def __init__(
        self,
        schedule: KeySchedule | Iterable[Sequence[Any]] | None = None,
        keys: KeySource | None = None,
        rate: float = DEFAULT_RATE,
        u_h_max: float = 2.0,
        saturation: float | None = None,
        dt: float = 0.05,
        seed: int | None = None,
    ) -> None:
        super().__init__(seed)
        if schedule is not None and keys is not None:
            raise ValueError("schedule and keys are both given: choose one key source")
        saturation = u_h_max if saturation is None else saturation
        for name, value in (("rate", rate), ("u_h_max", u_h_max), ("saturation", saturation)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name}={value!r} is invalid: must be a finite number > 0")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt={dt!r} is invalid: must be a finite number > 0")
        self.source: KeySource = (
            keys if keys is not None else KeySchedule.of(schedule if schedule is not None else ())
        )
        self.rate = float(rate)
        self.u_h_max = float(u_h_max)
        self.saturation = float(saturation)
        self.dt = float(dt)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.calls = 0
        self.held_periods = np.zeros(0, dtype=np.int64)
        self.held_sign = np.zeros(0, dtype=np.int64)
        self.last_t = np.zeros(0)
        self.last_directions = np.zeros(0, dtype=np.int64)
        self.last_u_h = np.zeros(0)

    def _resize(self, n: int) -> None:
        if self.held_periods.size != n:
            self.held_periods = np.zeros(n, dtype=np.int64)
            self.held_sign = np.zeros(n, dtype=np.int64)
            self.last_t = np.full(n, math.inf)

    def act_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        n = obs.shape[0]
        self._resize(n)
        if info and "t" in info:
            times = np.asarray(info["t"], dtype=np.float64).reshape(n)
        else:
            times = np.full(n, self.calls * self.dt)
        self.calls += 1
        directions = np.zeros(n, dtype=np.int64)
        u_h = np.zeros(n)
        for i in range(n):
            if times[i] <= self.last_t[i]:
                self.held_periods[i] = 0
                self.held_sign[i] = 0
            self.last_t[i] = times[i]
            sign = int(self.source.direction(float(times[i])))
            if sign not in (-1, 0, 1):
                raise ValueError(f"key source direction={sign!r} is invalid: use -1, 0 or 1")
            if sign == 0:
                self.held_periods[i] = 0
            elif sign == self.held_sign[i]:
                self.held_periods[i] += 1
            else:
                self.held_periods[i] = 1
            self.held_sign[i] = sign
            directions[i] = sign
            u_h[i] = sign * ramp_value(
                int(self.held_periods[i]), self.rate, self.dt, self.saturation
            )
        self.last_directions = directions
        self.last_u_h = u_h
        return u_h / self.u_h_max


class TeleopSession:
    """Drive a ``render_mode="human"`` SharedControlEnv with the arrow keys and record it.

    Each :meth:`step` reads the window's pending events (arrow keys; Escape or closing the window
    ends the session), lets :class:`KeyboardRamp` turn the held key into u_h, steps the env and
    records the step (with the key held). :meth:`session` returns the recording as a
    :class:`shared_env.analysis.session.Session`, which ``scripts/rollout.py --replay`` plays back.

    Args:
        env: a SharedControlEnv (unwrapped) with ``render_mode="human"`` and a named filter.
        filter_name: the name of its filter (recorded so the replay rebuilds it).
        seed: episode seed.
        rate, saturation: of the keyboard ramp (see :class:`KeyboardRamp`).
    """

    def __init__(
        self,
        env: Any,
        filter_name: str,
        seed: int = 0,
        rate: float = DEFAULT_RATE,
        saturation: float | None = None,
    ) -> None:
        import pygame

        from shared_env.analysis.rollout import RECORDED_KEYS, Trajectory

        if env.render_mode != "human":
            raise ValueError(f"render_mode={env.render_mode!r} is invalid for teleop: use 'human'")
        self.pygame = pygame
        self.env = env
        self.filter_name = filter_name
        self.seed = seed
        self.keys = PygameKeys()
        self.operator = KeyboardRamp(
            keys=self.keys,
            rate=rate,
            u_h_max=env.config.U_h,
            saturation=saturation,
            dt=env.config.dt,
        )
        self.recorded_keys = RECORDED_KEYS
        self.obs, self.info = env.reset(seed=seed)
        self.operator.reset(seed)
        episode = env.episode
        self.trajectory = Trajectory(
            start=episode.start,
            target=episode.target,
            obstacles=episode.obstacles.copy(),
            bounds=episode.bounds,
            start_clearance=self.info["clearance"],
            start_center_distance=self.info["step_center_distance"],
        )
        self.done = False
        self.ended_by = ""

    def handle_events(self) -> None:
        """Process the window's pending events (keys, quit)."""
        pygame = self.pygame
        for event in pygame.event.get():
            if event.type == pygame.QUIT or (
                event.type == pygame.KEYDOWN and event.key == pygame.K_ESCAPE
            ):
                self.done = True
                self.ended_by = "user"
            elif event.type == getattr(pygame, "WINDOWFOCUSLOST", None):
                self.keys.release_all()
            else:
                self.keys.handle(event)

    def step(self) -> bool:
        """One control period; returns True while the session goes on."""
        if self.done:
            return False
        self.handle_events()
        if self.done:
            return False
        action = self.operator.act(self.obs, self.info)
        pose_before = self.info["pose"]
        self.obs, reward, terminated, truncated, self.info = self.env.step(action)
        record = {key: self.info[key] for key in self.recorded_keys}
        record["x"], record["y"], record["theta"] = self.info["pose"]
        record["action"] = float(action[0])
        record["reward"] = reward
        record["key"] = KEY_NAMES[int(self.operator.last_directions[0])]
        self.trajectory.records.append(record)
        if self.info["goal_switched"] and self.info["goal_point"] is not None:
            self.trajectory.goal_events.append(
                {
                    "t": self.info["t"],
                    "entry_x": pose_before[0],
                    "entry_y": pose_before[1],
                    "goal_x": self.info["goal_point"][0],
                    "goal_y": self.info["goal_point"][1],
                    "obstacle": self.info["active_obstacle"],
                }
            )
        self.trajectory.last_info = self.info
        if terminated or truncated:
            self.trajectory.truncated = bool(truncated)
            self.done = True
            self.ended_by = "truncated" if truncated else "terminated"
        return not self.done

    def run(self, max_steps: int | None = None) -> None:
        """Step until the episode ends, the user quits, or ``max_steps`` steps."""
        limit = max_steps if max_steps is not None else self.env.config.max_steps
        while len(self.trajectory) < limit and self.step():
            pass
        if not self.done:
            self.trajectory.truncated = True
            self.ended_by = "max_steps"

    def session(self) -> Any:
        """The recording (scenario, filter, config, seed, every step) as a Session."""
        from shared_env.analysis.session import Session

        return Session.from_trajectory(
            self.trajectory,
            self.env,
            self.filter_name,
            self.seed,
            meta={
                "source": "shared-env teleop",
                "operator": "KeyboardRamp",
                "rate": self.operator.rate,
                "saturation": self.operator.saturation,
                "ended_by": self.ended_by,
            },
        )

    def save(self, path: str | Path) -> list[Path]:
        """Write the session (JSON, with a CSV of the steps next to it)."""
        return self.session().save(path)
