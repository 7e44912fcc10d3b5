"""Zones and the near-continuous control allocation k_s (Ton, Kan & Mehta 2017, Eq. 9-16, Sec. 3.4).

For obstacle j at distance d_j from the robot::

    safe        M_s:  d_j >= r_h                      (Eq. 9)
    danger      M_d:  r_o <= d_j <= r_d               (Eq. 10; d_j < r_o is a collision)
    hysteresis  M_h:  r_d <= d_j < r_h                (Eq. 11)

    k_s = 0 in M_s,  k_s1 in M_d,  k_s0 in M_h                                        (Eq. 13)
    k_s0 = k_s2 if the robot entered M_h from M_d, 0 if it entered from M_s           (Eq. 14)
    k_s1 = tanh(beta (r_d - d)/(r_d - r_o) + eps)                                       (Eq. 15)
    k_s2 = tanh(eps) tanh(gamma (r_h - d)/(r_h - r_d))                                  (Eq. 16)

Switching (Sec. 3.4): an obstacle's field switches on when the robot enters its M_d and off when
the robot leaves its M_h or enters the M_d of another obstacle; where danger sets overlap the
nearest obstacle (smallest clearance d - r_o) is used. The "came from M_d" memory of Eq. (14) is
exactly "this obstacle's field is on", so the machine's whole state is the index of the active
obstacle (-1 when none).
"""

from __future__ import annotations

import math

from shared_env.sim.jit import jit

#: Zone codes used by the kernel; names as reported in ``info["zone"]``.
ZONE_SAFE = 0
ZONE_HYSTERESIS = 1
ZONE_DANGER = 2
ZONE_NAMES = ("safe", "hysteresis", "danger")

#: Column layout of an obstacle row: centre, and the three radii (robot radius already added).
OB_X = 0
OB_Y = 1
OB_RO = 2
OB_RD = 3
OB_RH = 4
OB_COLUMNS = 5


@jit
def k_s1(d: float, r_o: float, r_d: float, beta: float, eps: float) -> float:
    """Allocation inside the danger set, Eq. (15); tanh(eps) at d = r_d, towards 1 at d = r_o."""
    return math.tanh(beta * (r_d - d) / (r_d - r_o) + eps)


@jit
def k_s2(d: float, r_d: float, r_h: float, gamma: float, eps: float) -> float:
    """Allocation in the hysteresis set when leaving M_d, Eq. (16); 0 at d = r_h."""
    return math.tanh(eps) * math.tanh(gamma * (r_h - d) / (r_h - r_d))


@jit
def fill_distances(px: float, py: float, obstacles, n_obstacles: int, distances) -> None:
    """distances[j] = |p - c_j| for the first n_obstacles rows."""
    for j in range(n_obstacles):
        dx = px - obstacles[j, OB_X]
        dy = py - obstacles[j, OB_Y]
        distances[j] = math.sqrt(dx * dx + dy * dy)


@jit
def update_allocation(
    distances,
    obstacles,
    n_obstacles: int,
    active: int,
    beta: float,
    gamma: float,
    eps: float,
    hysteresis: bool,
):
    """One step of the allocation state machine of Eq. (13)-(16) and Sec. 3.4.

    Args:
        distances: distance d_j from the measured robot position to each obstacle centre.
        obstacles: array (n_max, 5) of obstacle rows (see ``OB_*``).
        n_obstacles: number of valid rows.
        active: index of the obstacle whose field is on, -1 if none.
        beta, gamma, eps: allocation constants of Eq. (15), (16).
        hysteresis: False turns M_h off (the field switches off on leaving M_d; an ablation).

    Returns:
        ``(active, switched_on, k_s, zone)``: the new active obstacle, whether its field was
        switched on at this step (a new goal point is needed), the allocation and the zone code.
    """
    nearest = -1
    nearest_clearance = math.inf
    in_hysteresis = False
    for j in range(n_obstacles):
        d = distances[j]
        if d <= obstacles[j, OB_RD]:
            clearance = d - obstacles[j, OB_RO]
            if clearance < nearest_clearance:
                nearest_clearance = clearance
                nearest = j
        elif d < obstacles[j, OB_RH]:
            in_hysteresis = True

    if nearest >= 0:
        switched_on = nearest != active
        r_o = obstacles[nearest, OB_RO]
        k_s = k_s1(distances[nearest], r_o, obstacles[nearest, OB_RD], beta, eps)
        return nearest, switched_on, k_s, ZONE_DANGER

    zone = ZONE_HYSTERESIS if in_hysteresis else ZONE_SAFE
    if active >= 0 and hysteresis:
        d = distances[active]
        r_h = obstacles[active, OB_RH]
        if d < r_h:
            k_s = k_s2(d, obstacles[active, OB_RD], r_h, gamma, eps)
            return active, False, k_s, ZONE_HYSTERESIS
    return -1, False, 0.0, zone
