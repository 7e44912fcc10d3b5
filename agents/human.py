"""Competent human models: pure pursuit along waypoints and the Fajen-Warren steering dynamics.

(Proportional heading control with a reaction delay, the crossover model, is
:class:`agents.scripted.GoalSeeking` with ``reaction_delay``.)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from agents.base import StatefulOperator, check_dt, check_range, heading, obstacle_slot
from shared_env.model.field import wrap_angle
from shared_env.sim.layout import ObservationSpec


def pure_pursuit_curvature(
    x: np.ndarray, y: np.ndarray, theta: np.ndarray, px: np.ndarray, py: np.ndarray
) -> np.ndarray:
    """Curvature of the circle through the robot, tangent to its heading, through (px, py).

    ``kappa = 2 sin(alpha) / l`` with alpha the point's bearing in the robot frame and l its
    distance (Coulter, "Implementation of the Pure Pursuit Path Tracking Algorithm", CMU 1992).
    """
    dx, dy = px - x, py - y
    distance = np.hypot(dx, dy)
    alpha = np.arctan2(dy, dx) - theta
    return np.where(distance > 0, 2.0 * np.sin(alpha) / np.maximum(distance, 1e-12), 0.0)


class Waypoints(StatefulOperator):
    """Pure pursuit along a list of points, then (optionally) to the operator's own target.

    The pursued point is the first waypoint not yet reached; a waypoint counts as reached once
    the robot is within ``lookahead`` of it. The operator commands the rate that puts the robot
    on the circle through the pursued point, ``u_h = v kappa`` (see
    :func:`pure_pursuit_curvature`), as the deflection ``u_h / U_h`` (clipped to [-1, 1]).
    After the last waypoint it steers at the operator's target with proportional heading
    control (``target_gain`` rad/s per rad of bearing) if ``then_target``, else it lets go.

    Args:
        points: the waypoints [(x, y), ...] in the world frame (the same for every env).
        lookahead: distance (m) at which a waypoint counts as reached, > 0.
        then_target: head for the operator's target after the last waypoint.
        target_gain: proportional gain toward the target, > 0.
        u_h_max: U_h of the env (rad/s).
    """

    batches_exactly = True

    def __init__(
        self,
        points: Sequence[Sequence[float]],
        lookahead: float = 0.3,
        then_target: bool = True,
        target_gain: float = 2.0,
        u_h_max: float = 2.0,
        seed: int | None = None,
    ) -> None:
        super().__init__(seed)
        try:
            array = np.asarray(points, dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            array = np.empty((0, 0))
        if array.ndim != 2 or array.shape[1] != 2 or len(array) == 0:
            raise ValueError(f"points={points!r} is invalid: give a non-empty list of (x, y)")
        if not np.isfinite(array).all():
            raise ValueError(f"points={points!r} is invalid: must be finite")
        self.points = array
        self.lookahead = check_range("lookahead", lookahead, 1e-9, math.inf)
        self.then_target = bool(then_target)
        self.target_gain = check_range("target_gain", target_gain, 1e-12, math.inf)
        self.u_h_max = check_range("u_h_max", u_h_max, 1e-12, math.inf)

    def allocate(self, n: int) -> None:
        self.index = np.zeros(n, dtype=np.int64)

    def start_episodes(self, mask: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.index[mask] = 0

    def step_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        spec = ObservationSpec.of(obs)
        x, y, theta, v = obs[:, spec.x], obs[:, spec.y], heading(obs), obs[:, spec.v]
        n_points = len(self.points)
        for i in range(obs.shape[0]):
            while self.index[i] < n_points:
                px, py = self.points[self.index[i]]
                if math.hypot(px - x[i], py - y[i]) > self.lookahead:
                    break
                self.index[i] += 1
        done = self.index >= n_points
        pursued = self.points[np.minimum(self.index, n_points - 1)]
        kappa = pure_pursuit_curvature(x, y, theta, pursued[:, 0], pursued[:, 1])
        actions = v * kappa / self.u_h_max
        bearing = obs[:, ObservationSpec.of(obs).target_bearing]
        after = self.target_gain * bearing / self.u_h_max if self.then_target else 0.0
        return np.where(done, after, actions)


#: Fajen & Warren (2003) parameters fitted to human walkers (their Experiments 1-4).
FAJEN_WARREN_2003 = {
    "b": 3.25,
    "k_g": 7.50,
    "c_1": 0.40,
    "c_2": 0.40,
    "k_o": 198.0,
    "c_3": 6.5,
    "c_4": 0.8,
}


def fajen_warren_acceleration(
    phi_dot: np.ndarray,
    goal_angle: np.ndarray,
    goal_distance: np.ndarray,
    obstacle_angles: np.ndarray,
    obstacle_distances: np.ndarray,
    b: float,
    k_g: float,
    c_1: float,
    c_2: float,
    k_o: float,
    c_3: float,
    c_4: float,
) -> np.ndarray:
    """Angular acceleration of the heading in the steering dynamics of Fajen & Warren (2003)::

        phi'' = - b phi'
                - k_g (phi - psi_g) (exp(-c_1 d_g) + c_2)
                + sum_o k_o (phi - psi_o) exp(-c_3 |phi - psi_o|) exp(-c_4 d_o)

    ``goal_angle`` is phi - psi_g and ``obstacle_angles`` (N, K) are phi - psi_o (wrapped to
    (-pi, pi]); distances in metres. The goal attracts the heading like a damped spring whose
    stiffness grows as the goal gets near; each obstacle repels it, less so the farther it is in
    angle and in distance.
    """
    attraction = -k_g * goal_angle * (np.exp(-c_1 * goal_distance) + c_2)
    repulsion = k_o * obstacle_angles * np.exp(-c_3 * np.abs(obstacle_angles))
    repulsion = repulsion * np.exp(-c_4 * obstacle_distances)
    return -b * phi_dot + attraction + repulsion.sum(axis=1)


class FajenWarren(StatefulOperator):
    """A human steering model: the behavioural dynamics of Fajen & Warren (2003).

    B. R. Fajen and W. H. Warren, "Behavioral dynamics of steering, obstacle avoidance, and
    route selection", J. Exp. Psychol.: Human Perception and Performance 29(2), 2003. The
    heading phi obeys :func:`fajen_warren_acceleration` with the goal the operator's own target
    (observation indices 5, 6) and the obstacles the K observed ones (their clearance d - r_o
    as d_o, since the model was fitted to thin poles; the bearing of their centres as psi_o).

    The operator keeps the turn rate phi' as its state: each step it integrates
    ``phi' += phi'' dt`` (semi-implicit Euler, phi from the observed heading) and commands
    ``u_h = phi'``, i.e. deflection ``phi' / U_h``. phi' is kept within [-U_h, U_h], the
    joystick's range, so it does not wind up while the stick is at its stop. phi' starts at 0
    each episode. Defaults: :data:`FAJEN_WARREN_2003` (b = 3.25, k_g = 7.5, c_1 = 0.4,
    c_2 = 0.4, k_o = 198, c_3 = 6.5, c_4 = 0.8), fitted to people walking at about 1 m/s.

    Args:
        b, k_g, c_1, c_2, k_o, c_3, c_4: the model's parameters (all >= 0).
        u_h_max: U_h of the env (rad/s).
        dt: the env's control period (s).
    """

    batches_exactly = True

    def __init__(
        self,
        b: float = FAJEN_WARREN_2003["b"],
        k_g: float = FAJEN_WARREN_2003["k_g"],
        c_1: float = FAJEN_WARREN_2003["c_1"],
        c_2: float = FAJEN_WARREN_2003["c_2"],
        k_o: float = FAJEN_WARREN_2003["k_o"],
        c_3: float = FAJEN_WARREN_2003["c_3"],
        c_4: float = FAJEN_WARREN_2003["c_4"],
        u_h_max: float = 2.0,
        dt: float = 0.05,
        seed: int | None = None,
    ) -> None:
        super().__init__(seed)
        values = {"b": b, "k_g": k_g, "c_1": c_1, "c_2": c_2, "k_o": k_o, "c_3": c_3, "c_4": c_4}
        self.parameters = {k: check_range(k, v, 0.0, math.inf) for k, v in values.items()}
        self.u_h_max = check_range("u_h_max", u_h_max, 1e-12, math.inf)
        self.dt = check_dt(dt)

    def allocate(self, n: int) -> None:
        self.phi_dot = np.zeros(n)

    def start_episodes(self, mask: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.phi_dot[mask] = 0.0

    def step_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        k_obstacles = ObservationSpec.of(obs).k_obstacles
        angles = np.zeros((obs.shape[0], k_obstacles))
        distances = np.zeros((obs.shape[0], k_obstacles))
        present = np.zeros((obs.shape[0], k_obstacles), dtype=bool)
        for k in range(k_obstacles):
            clearance, bearing, radius = obstacle_slot(obs, k)
            angles[:, k] = -bearing
            distances[:, k] = np.maximum(clearance, 0.0)
            present[:, k] = radius > 0
        angles = np.where(present, angles, 0.0)
        spec = ObservationSpec.of(obs)
        goal_angle = -np.asarray([wrap_angle(b) for b in obs[:, spec.target_bearing]])
        acceleration = fajen_warren_acceleration(
            self.phi_dot,
            goal_angle,
            obs[:, spec.target_distance],
            angles,
            distances,
            **self.parameters,
        )
        self.phi_dot = np.clip(self.phi_dot + acceleration * self.dt, -self.u_h_max, self.u_h_max)
        return self.phi_dot / self.u_h_max
