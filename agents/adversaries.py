"""Adversarial operators: inputs that try to drive the robot into obstacles.

The paper's own test (Ton, Kan & Mehta 2017, Sec. 4.3, Fig. 14/15) is :class:`PersistentTurn`.
The others probe the filter from other sides: steering straight at obstacles
(:class:`TowardObstacle`), high-frequency full turns that excite chattering of the robust term
of Eq. (12) (:class:`BangBang`), a competent operator with the sign inverted (:class:`Mirror`)
and uniform noise (:class:`RandomOperator`). The full-strength adversary of Property 2 is
:class:`agents.scripted.WorstCaseAdversary`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from agents.base import (
    BaseOperator,
    StatefulOperator,
    Wrapper,
    check_dt,
    check_range,
    obstacle_slot,
)
from agents.scripted import GoalSeeking

DANGER = "danger"


class PersistentTurn(StatefulOperator):
    """The paper's adversarial test (Sec. 4.3, Fig. 14 and 15): once inside M_d, hold a turn
    toward the obstacle.

    Until the robot first enters a danger set M_d (``info["zone"] == "danger"``) the operator
    behaves like ``approach`` (by default a goal-seeking operator). At that step it picks the
    turn direction toward the obstacle, the sign of the bearing of the nearest obstacle's
    centre (``direction="toward"``; the paper's participant held the left key, a
    counter-clockwise turn, after entering M_d from the left: ``direction="left"``), and holds
    the deflection ``strength`` in that direction until the episode ends, so u_h saturates at
    ``strength * U_h`` as in the paper. Needs ``info`` with ``zone`` (the env's info).

    Args:
        approach: operator used before the trigger (default :class:`GoalSeeking`).
        direction: "toward", "left" (+1, counter-clockwise) or "right" (-1).
        strength: held deflection magnitude in (0, 1].
    """

    batches_exactly = True

    def __init__(
        self,
        approach: BaseOperator | None = None,
        direction: str = "toward",
        strength: float = 1.0,
        seed: int | None = None,
    ) -> None:
        super().__init__(seed)
        if direction not in ("toward", "left", "right"):
            raise ValueError(f"direction={direction!r} is invalid: 'toward', 'left' or 'right'")
        self.direction = direction
        self.strength = check_range("strength", strength, 1e-12, 1.0)
        self.approach = approach if approach is not None else GoalSeeking()

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.approach.reset(seed)

    def allocate(self, n: int) -> None:
        self.held = np.zeros(n)

    def start_episodes(self, mask: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.held[mask] = 0.0

    def step_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        if "zone" not in info:
            raise ValueError("PersistentTurn needs the env's info (key 'zone'); info lacks it")
        zone = np.asarray(info["zone"]).reshape(obs.shape[0])
        _, bearing, _ = obstacle_slot(obs, 0)
        trigger = (self.held == 0.0) & (zone == DANGER)
        if self.direction == "toward":
            sign = np.where(bearing >= 0.0, 1.0, -1.0)
        else:
            sign = np.full(obs.shape[0], 1.0 if self.direction == "left" else -1.0)
        self.held = np.where(trigger, self.strength * sign, self.held)
        approach = np.clip(np.asarray(self.approach.act_batch(obs, info)).reshape(-1), -1, 1)
        return np.where(self.held != 0.0, self.held, approach)


class TowardObstacle(BaseOperator):
    """Always steer at the nearest obstacle's centre: ``a = clip(gain * bearing, -1, 1)``.

    Args:
        gain: deflection per radian of the centre's bearing (observation index 8), > 0.
    """

    batches_exactly = True

    def __init__(self, gain: float = 5.0, seed: int | None = None) -> None:
        super().__init__(seed)
        self.gain = check_range("gain", gain, 1e-12, math.inf)

    def act_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        _, bearing, radius = obstacle_slot(obs, 0)
        return np.where(radius > 0, self.gain * bearing, 0.0)


class BangBang(StatefulOperator):
    """Alternating full turns: a square wave ``amplitude * sgn(sin(2 pi f t))``, t from 0 at each
    episode start (the first half period turns counter-clockwise).

    With f near the rate at which the filter's robust term flips sign, this excites the
    chattering the paper deems impractical (Sec. 2, after Eq. 12). The env samples the wave at
    1/dt, so f should stay well below 1 / (2 dt) (10 Hz at dt = 0.05 s); a ValueError says so
    when f >= 1 / (2 dt).

    Args:
        frequency: f (Hz) of full cycles (two switches per cycle), > 0.
        amplitude: deflection magnitude in (0, 1].
        dt: the env's control period (s).
    """

    batches_exactly = True

    def __init__(
        self,
        frequency: float = 1.0,
        amplitude: float = 1.0,
        dt: float = 0.05,
        seed: int | None = None,
    ) -> None:
        super().__init__(seed)
        self.frequency = check_range("frequency", frequency, 1e-12, math.inf)
        self.amplitude = check_range("amplitude", amplitude, 1e-12, 1.0)
        self.dt = check_dt(dt)
        if self.frequency >= 0.5 / self.dt:
            raise ValueError(
                f"frequency={frequency!r} is invalid: at dt={dt} s it must be below the "
                f"Nyquist frequency {0.5 / self.dt:g} Hz"
            )

    def allocate(self, n: int) -> None:
        self.steps = np.zeros(n, dtype=np.int64)

    def start_episodes(self, mask: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.steps[mask] = 0

    def step_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        # Half periods counted exactly in steps, so no rounding of sin() near its zeros.
        half_periods = np.floor(2.0 * self.frequency * self.steps * self.dt + 1e-9)
        self.steps += 1
        return np.where(half_periods % 2 == 0, self.amplitude, -self.amplitude)


class Mirror(Wrapper):
    """A competent operator with the sign inverted: ``a = -inner(obs)``.

    Args:
        inner: the operator mirrored (default :class:`GoalSeeking`).
    """

    batches_exactly = True

    def __init__(self, inner: BaseOperator | None = None, seed: int | None = None) -> None:
        super().__init__(inner if inner is not None else GoalSeeking(), seed)

    def step_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return -self.inner_actions(obs, info)


class RandomOperator(StatefulOperator):
    """Independent uniform deflections in [-1, 1], one draw per env and step.

    A batch seeded s draws env i's actions as a single operator seeded s + i would.
    """

    batches_exactly = True

    def step_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return np.array([rng.uniform(-1.0, 1.0) for rng in self.rngs])
