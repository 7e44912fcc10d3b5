"""A discrete-time step guard: no step's exact arc enters an obstacle (docs/guarantees.md).

Theorem 1 of Ton, Kan & Mehta (2017) is a continuous-time statement; the environment holds
omega constant over each control period dt (zero-order hold) and moves the robot on the exact arc
of Eq. (1). The guard makes the promise hold per step: before a rate is applied, its arc over dt
is checked, and a rate whose arc would leave the robot without a safe way to continue is replaced
by the nearest one that keeps it.

Invariant. Let Omega be the largest rate the plant can hold (``omega_max``, or 2 pi / dt when
omega is unbounded: one full turn per step) and R = v / Omega. A pose is *recoverable* when one
of its two turning circles of radius R (centre R to the left or to the right of the heading) is
clear of every obstacle: |c_s - c_j| >= r_o,j + R. A rate omega is *admissible* when

* its exact arc over dt keeps clearance >= 0 from every obstacle, and
* the pose it ends in is recoverable.

If the current pose is recoverable on side s, the rate s Omega moves the robot along that same
circle (radius v / Omega = R): its arc is clear and it ends on the same clear circle, so it is
admissible. Hence, from a recoverable start, an admissible rate exists at every step, and
applying only admissible rates keeps clearance >= 0 along every arc for every operator input and
every dt (by induction). The guard applies the operator-filter command when it is admissible and
otherwise the admissible candidate closest to it.

What the argument needs (reported by :func:`shared_env.model.theory.check_guarantees`): the pose
the guard checks is the true pose (no measurement noise), the rate it picks is the rate applied
(no actuator lag, Omega within omega_max), the speed is the one it assumes (no speed noise), and
the start is recoverable (every start lies in M_s, at least r_h - r_o from each boundary, so
2 R <= r_h - r_o suffices).
"""

from __future__ import annotations

import math

from shared_env.model.allocation import OB_RO, OB_X, OB_Y
from shared_env.model.dynamics import arc_min_distance, arc_step
from shared_env.sim.jit import jit

#: Clearance (m) the guard keeps beyond 0, so that the plant's own evaluation of the same arc
#: (rounded differently) cannot fall below 0.
GUARD_MARGIN = 1e-9
#: Candidate rates tried when the command is not admissible: 2 * GUARD_CANDIDATES + 1 over
#: [-Omega, Omega], plus the command clipped into that range.
GUARD_CANDIDATES = 16


@jit
def holding_rate(omega_max: float, dt: float) -> float:
    """Omega: the largest rate the guard may use (omega_max, or one full turn per step)."""
    full_turn = 2.0 * math.pi / dt
    return min(omega_max, full_turn)


@jit
def circle_clear(x: float, y: float, theta: float, side: float, radius: float, obstacles, n):
    """The turning circle of ``radius`` on ``side`` (+1 left, -1 right) misses every obstacle."""
    cx = x - side * radius * math.sin(theta)
    cy = y + side * radius * math.cos(theta)
    for j in range(n):
        dx = cx - obstacles[j, OB_X]
        dy = cy - obstacles[j, OB_Y]
        limit = obstacles[j, OB_RO] + radius + GUARD_MARGIN
        if dx * dx + dy * dy < limit * limit:
            return False
    return True


@jit
def recoverable(x: float, y: float, theta: float, radius: float, obstacles, n) -> bool:
    """One of the pose's two turning circles of ``radius`` is clear of every obstacle."""
    return circle_clear(x, y, theta, 1.0, radius, obstacles, n) or circle_clear(
        x, y, theta, -1.0, radius, obstacles, n
    )


@jit
def arc_clearance(x, y, theta, v, omega, dt, obstacles, n) -> float:
    """Least clearance d - r_o over all obstacles along the exact arc of Eq. (1) over dt."""
    best = math.inf
    for j in range(n):
        d = arc_min_distance(x, y, theta, v, omega, dt, obstacles[j, OB_X], obstacles[j, OB_Y])
        best = min(best, d - obstacles[j, OB_RO])
    return best


@jit
def admissible(x, y, theta, v, omega, dt, radius, obstacles, n) -> bool:
    """The arc of ``omega`` is clear and ends in a recoverable pose (module docstring)."""
    if arc_clearance(x, y, theta, v, omega, dt, obstacles, n) < GUARD_MARGIN:
        return False
    ex, ey, etheta = arc_step(x, y, theta, v, omega, dt)
    return recoverable(ex, ey, etheta, radius, obstacles, n)


@jit
def guard_rate(x, y, theta, v, omega, dt, omega_max, obstacles, n):
    """(rate to apply, replaced): ``omega`` if admissible, else the nearest admissible candidate.

    Candidates: 2 GUARD_CANDIDATES + 1 rates evenly over [-Omega, Omega] and ``omega`` clipped
    into that range. Without any admissible candidate (a start that was not recoverable) the
    candidate with the largest arc clearance is used.
    """
    limit = holding_rate(omega_max, dt)
    command = min(limit, max(-limit, omega))
    if v <= 0.0:
        return command, command != omega
    radius = v / limit
    if admissible(x, y, theta, v, command, dt, radius, obstacles, n):
        return command, command != omega
    best = math.nan
    best_gap = math.inf
    fallback = command
    fallback_clearance = -math.inf
    for k in range(-GUARD_CANDIDATES, GUARD_CANDIDATES + 1):
        candidate = limit * k / GUARD_CANDIDATES
        gap = abs(candidate - command)
        if admissible(x, y, theta, v, candidate, dt, radius, obstacles, n):
            if gap < best_gap:
                best = candidate
                best_gap = gap
        else:
            clearance = arc_clearance(x, y, theta, v, candidate, dt, obstacles, n)
            if clearance > fallback_clearance:
                fallback = candidate
                fallback_clearance = clearance
    if best_gap < math.inf:
        return best, True
    return fallback, True
