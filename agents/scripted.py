"""Scripted operators: the silent operator, a competent goal seeker, the worst-case adversary."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from agents.base import (
    BaseOperator,
    StatefulOperator,
    check_dt,
    check_range,
    heading,
    obstacle_slot,
)
from shared_env.model.field import desired_heading, wrap_angle
from shared_env.sim.jit import jit
from shared_env.sim.layout import ObservationSpec


class Idle(BaseOperator):
    """u_h = 0: the operator lets go (Property 1 of the paper)."""

    batches_exactly = True

    def act_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return np.zeros(obs.shape[0])


class GoalSeeking(StatefulOperator):
    """Proportional heading control toward the operator's own target, blind to obstacles.

    a = clip(gain * bearing(t - tau) / U_h, -1, 1), bearing the target's bearing in the robot
    frame (observation index 6) and tau the reaction delay. With tau > 0 this is the crossover
    model of manual control (McRuer & Jex, IEEE Trans. Human Factors in Electronics, 1967):
    a human closing a loop behaves like a gain with a pure delay near the crossover frequency,
    tau of about 0.1-0.3 s. The delay is ``round(tau / dt)`` control periods; until that much of
    the episode has passed the operator acts on the episode's first bearing.

    Args:
        gain: proportional gain (rad/s of u_h per rad of bearing).
        u_h_max: U_h of the env (rad/s), to turn the rate into a deflection.
        reaction_delay: tau (s), >= 0.
        dt: the env's control period (s), used for the delay.
    """

    batches_exactly = True

    def __init__(
        self,
        gain: float = 2.0,
        u_h_max: float = 2.0,
        reaction_delay: float = 0.0,
        dt: float = 0.05,
        seed: int | None = None,
    ) -> None:
        super().__init__(seed)
        self.gain = check_range("gain", gain, 1e-12, math.inf)
        self.u_h_max = check_range("u_h_max", u_h_max, 1e-12, math.inf)
        self.reaction_delay = check_range("reaction_delay", reaction_delay, 0.0, math.inf)
        self.dt = check_dt(dt)
        self.delay_steps = int(round(self.reaction_delay / self.dt))
        self.cursor = 0

    def allocate(self, n: int) -> None:
        self.bearings = np.zeros((self.delay_steps + 1, n))

    def start_episodes(self, mask: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.bearings[:, mask] = obs[mask, ObservationSpec.of(obs).target_bearing]

    def step_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        slots = self.delay_steps + 1
        self.bearings[self.cursor % slots] = obs[:, ObservationSpec.of(obs).target_bearing]
        seen = self.bearings[(self.cursor - self.delay_steps) % slots]
        self.cursor += 1
        return self.gain * seen / self.u_h_max


class Crossover(GoalSeeking):
    """:class:`GoalSeeking` with a human reaction delay, by default 0.2 s (crossover model)."""

    batches_exactly = True

    def __init__(
        self,
        gain: float = 2.0,
        u_h_max: float = 2.0,
        reaction_delay: float = 0.2,
        dt: float = 0.05,
        seed: int | None = None,
    ) -> None:
        super().__init__(gain, u_h_max, reaction_delay, dt, seed)


class WorstCaseAdversary(BaseOperator):
    """The adversary of Property 2 at full strength.

    While the filter's field is on, u_h = U_h sgn(theta_tilde): the full rate that grows the
    heading error (Eq. 19). theta_tilde is computed afresh at the current pose from the field of
    the active obstacle (the nearest one in the observation) and the goal point in ``info``, so
    the sign is never one step stale. While the field is off, a full turn toward the nearest
    obstacle's centre (saturated proportional steering, so it then drives straight at it rather
    than circling).

    Args:
        aim_gain: deflection per radian of bearing error while aiming at the obstacle.
    """

    batches_exactly = True

    def __init__(self, aim_gain: float = 5.0, seed: int | None = None) -> None:
        super().__init__(seed)
        self.aim_gain = check_range("aim_gain", aim_gain, 1e-12, math.inf)

    def act_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        _, bearing, _ = obstacle_slot(obs, 0)
        toward = np.clip(self.aim_gain * bearing, -1.0, 1.0)
        active = np.asarray(info.get("active_obstacle", np.full(obs.shape[0], -1))) >= 0
        if not active.any():
            return toward
        goals = np.asarray(info.get("goal_point"), dtype=np.float64).reshape(obs.shape[0], -1)
        actions = toward.copy()
        clearance, _, radius = obstacle_slot(obs, 0)
        spec = ObservationSpec.of(obs)
        heading_error_signs(
            np.ascontiguousarray(obs[:, spec.x]),
            np.ascontiguousarray(obs[:, spec.y]),
            heading(obs),
            np.ascontiguousarray(bearing),
            np.ascontiguousarray(clearance),
            np.ascontiguousarray(radius),
            np.ascontiguousarray(goals[:, :2]),
            np.flatnonzero(active),
            actions,
        )
        return actions


@jit
def heading_error_signs(xs, ys, theta, bearing, clearance, radius, goals, rows, actions) -> None:
    """actions[i] = sgn(theta_tilde) (+1 at 0) for each row i with a finite goal point: the
    nearest obstacle's centre from its clearance, bearing and radius, the field's heading
    theta_d there (Eq. 5) and theta_tilde = wrap(theta - theta_d) (Eq. 19). One compiled loop
    over the batch, the same arithmetic as one row at a time."""
    for k in range(rows.shape[0]):
        i = rows[k]
        gx = goals[i, 0]
        gy = goals[i, 1]
        if not (math.isfinite(gx) and math.isfinite(gy)):
            continue
        distance = clearance[i] + radius[i]
        cx = xs[i] + distance * math.cos(theta[i] + bearing[i])
        cy = ys[i] + distance * math.sin(theta[i] + bearing[i])
        theta_d = desired_heading(xs[i], ys[i], gx, gy, cx, cy, radius[i])
        theta_tilde = wrap_angle(theta[i] - theta_d)
        actions[i] = 1.0 if theta_tilde >= 0.0 else -1.0
