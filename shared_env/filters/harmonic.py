"""The paper's shared controller as a filter, with its ablations (Eq. 2, 12-16, Sec. 3.4).

:func:`step` is the compiled decision the kernel runs for :class:`HarmonicFilter`;
the class writes its settings into the filter's parameter block (``P.FILTER_0`` onward).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from shared_env.config import EnvConfig
from shared_env.filters.compiled import CompiledFilter
from shared_env.model.allocation import OB_RO, OB_X, OB_Y, ZONE_DANGER, update_allocation
from shared_env.model.control import is_adversarial, shared_command
from shared_env.model.field import (
    goal_charge,
    heading_from_field,
    heading_rate_cs,
    sink_terms,
    source_terms,
    wrap_angle,
)
from shared_env.model.goal import goal_point
from shared_env.model.guard import guard_rate, holding_rate
from shared_env.sim.jit import jit
from shared_env.sim.layout import I, O, P, S, filter_param

#: Kernel code of this filter (``P.FILTER``).
CODE = 1

#: The filter's settings in its parameter block.
HYSTERESIS = filter_param(0)
ALLOCATION = filter_param(1)
ALLOCATION_CONST = filter_param(2)
SUPERPOSE = filter_param(3)
ROBUST = filter_param(4)
GUARD = filter_param(5)

#: Allocation modes: the paper's k_s, a constant wherever the field is on, or traded 0/1.
ALLOCATION_PAPER = 0
ALLOCATION_FIXED = 1
ALLOCATION_TRADED = 2
_ALLOCATIONS = {
    "paper": ALLOCATION_PAPER,
    "fixed": ALLOCATION_FIXED,
    "traded": ALLOCATION_TRADED,
}


@jit
def allocation_weight(k_s_paper: float, zone: int, params) -> float:
    """The allocation actually used: the paper's k_s, a constant in M_d, or traded 0/1."""
    mode = int(params[ALLOCATION])
    if mode == ALLOCATION_PAPER or k_s_paper <= 0.0:
        return k_s_paper
    if mode == ALLOCATION_FIXED:
        return params[ALLOCATION_CONST]
    return 1.0 if zone == ZONE_DANGER else 0.0


@jit
def goal_geometry(i: int, active: int, gx: float, gy: float, a):
    """(q, u_x, u_y) for the active obstacle and the goal point g: its charge
    q = r_o / (r_o + D) of Eq. (4), D = |c - g|, and the unit vector from g to its centre c (the
    singular line's direction, :func:`singular_line_offset`).

    They change only when the goal point or the active obstacle does, so they are kept in env
    i's state (``S.FIELD_*``) with the goal and the obstacle they were computed for, and
    computed again when either differs; the same operations give the same values, so the
    results are those of computing them every step. A NaN goal is never equal to itself: its
    values are computed each time (they are NaN)."""
    fstate = a.fstate
    istate = a.istate
    kept = (
        istate[i, I.FIELD_OBSTACLE] == active
        and fstate[i, S.FIELD_GOAL_X] == gx
        and fstate[i, S.FIELD_GOAL_Y] == gy
    )
    if not kept:
        cx = a.obstacles[i, active, OB_X]
        cy = a.obstacles[i, active, OB_Y]
        fstate[i, S.FIELD_CHARGE] = goal_charge(a.obstacles[i, active, OB_RO], cx, cy, gx, gy)
        ux = cx - gx
        uy = cy - gy
        norm = math.sqrt(ux * ux + uy * uy)
        fstate[i, S.FIELD_UX] = ux / norm
        fstate[i, S.FIELD_UY] = uy / norm
        fstate[i, S.FIELD_GOAL_X] = gx
        fstate[i, S.FIELD_GOAL_Y] = gy
        istate[i, I.FIELD_OBSTACLE] = active
    return fstate[i, S.FIELD_CHARGE], fstate[i, S.FIELD_UX], fstate[i, S.FIELD_UY]


@jit
def field_heading(
    px, py, cos_t, sin_t, v, gx, gy, obstacles, n_obstacles, active, superpose, active_charge
):
    """theta_d and theta_d_dot (Eq. 4, 8) at p for the active obstacle's field, or all fields
    superposed.

    ``cos_t``, ``sin_t``: cosine and sine of the measured heading (for Eq. 8);
    ``active_charge``: the active obstacle's charge (:func:`goal_geometry`).
    """
    fx, fy, jxx, jxy, jyy = sink_terms(px, py, gx, gy)
    for j in range(n_obstacles):
        if j == active or superpose:
            cx = obstacles[j, OB_X]
            cy = obstacles[j, OB_Y]
            q = active_charge if j == active else goal_charge(obstacles[j, OB_RO], cx, cy, gx, gy)
            sx, sy, sxx, sxy, syy = source_terms(px, py, cx, cy, q)
            fx += sx
            fy += sy
            jxx += sxx
            jxy += sxy
            jyy += syy
    theta_d, dtheta_dx, dtheta_dy = heading_from_field(fx, fy, jxx, jxy, jyy)
    return theta_d, heading_rate_cs(dtheta_dx, dtheta_dy, v, cos_t, sin_t)


@jit
def singular_line_offset(px, py, cx, cy, ux, uy):
    """(beyond, e): whether p lies beyond the centre c as seen from the goal g, and its signed
    offset e from the singular line through g and c (positive to the left of g -> c); (ux, uy)
    is the unit vector from g to c (:func:`goal_geometry`).

    Beyond c, the line is the stable manifold of the field's saddle (which lies on the obstacle
    boundary): a robot that tracks theta_d on it drives into the saddle (Sec. 3.2).
    """
    rx = px - cx
    ry = py - cy
    return rx * ux + ry * uy > 0.0, rx * -uy + ry * ux


@jit
def escape_side(i: int, beyond: bool, offset: float, band: float, istate) -> int:
    """The side (+1 counter-clockwise, -1 clockwise, 0 none) to offset theta_d to.

    Inside the band (|e| < band, beyond c) the side is chosen once, on entering the band: the
    turn that moves the robot away from the line on the side it is on (e >= 0: clockwise), and
    it is kept until the robot leaves the band, so that crossing the line cannot flip it.
    """
    if not (beyond and abs(offset) < band):
        istate[i, I.ESCAPE_SIDE] = 0
        return 0
    side = istate[i, I.ESCAPE_SIDE]
    if side == 0:
        side = -1 if offset >= 0.0 else 1
        istate[i, I.ESCAPE_SIDE] = side
    return side


@jit
def step(i: int, u_h: float, a, distances) -> float:
    """The shared controller's decision for env i on its measured pose; returns omega.

    Zones and switching (Eq. 9-16, Sec. 3.4), a goal point on switching (Sec. 3.3), the field's
    heading (Eq. 3-8), omega = k_s u_a + (1 - k_s) u_h (Eq. 2, 12) and the singular-line turn
    (Sec. 3.2), then the step guard. Writes the filter's diagnostics into ``a.outputs[i]``.

    The singular-line treatment (a deliberate change from the paper, docs/deviations.md): near
    the line beyond the obstacle centre (the saddle's stable manifold), the reference is
    theta_d + s phi with the latched side s (:func:`escape_side`) and phi =
    ``controller.singular_offset``, so the saddle is never the reference's destination. An
    operator who holds the robot on the line against it has sgn(u_h) == sgn(theta_tilde), so
    the robust term of Eq. (12) opposes it with 2 k_a2 > U_h (Eq. 23).
    """
    out = a.outputs[i]
    params = a.params
    fstate = a.fstate
    istate = a.istate
    obstacles = a.obstacles[i]
    px = fstate[i, S.MEAS_X]
    py = fstate[i, S.MEAS_Y]
    theta = fstate[i, S.MEAS_THETA]
    v = fstate[i, S.V]
    n = istate[i, I.N_OBSTACLES]
    active, switched, k_s, zone = update_allocation(
        distances,
        obstacles,
        n,
        istate[i, I.ACTIVE],
        params[P.BETA],
        params[P.GAMMA],
        params[P.EPS],
        params[HYSTERESIS] > 0.0,
    )
    k_s = allocation_weight(k_s, zone, params)
    istate[i, I.ACTIVE] = active
    if switched:
        istate[i, I.ESCAPE_SIDE] = 0
        gx, gy = goal_point(
            px,
            py,
            theta,
            v,
            a.history[i],
            istate[i, I.HIST_COUNT],
            istate[i, I.HIST_HEAD],
            int(params[P.DEGREE]),
            params[P.HORIZON],
            obstacles,
            n,
            a.work[i],
            params[P.GOAL_CLEARANCE],
        )
        fstate[i, S.GOAL_X] = gx
        fstate[i, S.GOAL_Y] = gy
        fstate[i, S.ENTRY_X] = px
        fstate[i, S.ENTRY_Y] = py
        istate[i, I.GOAL_EVENTS] += 1
        out[O.GOAL_SWITCHED] = 1.0
    out[O.K_S] = k_s
    out[O.ZONE] = zone
    out[O.ACTIVE] = active
    if active < 0:
        return guarded(i, u_h, a, distances)
    gx = fstate[i, S.GOAL_X]
    gy = fstate[i, S.GOAL_Y]
    charge, line_x, line_y = goal_geometry(i, active, gx, gy, a)
    theta_d, theta_d_dot = field_heading(
        px,
        py,
        math.cos(theta),
        math.sin(theta),
        v,
        gx,
        gy,
        obstacles,
        n,
        active,
        params[SUPERPOSE] > 0.0,
        charge,
    )
    if k_s > 0.0 and params[P.SINGULAR_OFFSET] > 0.0:
        beyond, offset = singular_line_offset(
            px, py, obstacles[active, OB_X], obstacles[active, OB_Y], line_x, line_y
        )
        side = escape_side(i, beyond, offset, params[P.BAND], istate)
        if side != 0:
            shift = side * params[P.SINGULAR_OFFSET]
            theta_d = wrap_angle(theta_d + shift)
            out[O.SINGULAR_OFFSET] = shift
    k_a2 = params[P.K_A2] if params[ROBUST] > 0.0 else 0.0
    omega, u_a, theta_tilde = shared_command(
        theta, theta_d, theta_d_dot, u_h, k_s, params[P.K_A1], k_a2, params[P.ALPHA]
    )
    out[O.THETA_D] = theta_d
    out[O.THETA_TILDE] = theta_tilde
    out[O.ADVERSARIAL] = 1.0 if is_adversarial(u_h, theta_tilde) else 0.0
    out[O.U_A] = u_a
    return guarded(i, omega, a, distances)


@jit
def guarded(i: int, omega: float, a, distances) -> float:
    """omega, or the step guard's replacement when its arc is not admissible
    (:mod:`shared_env.model.guard`); the guard works on the measured pose."""
    params = a.params
    if params[P.STEP_GUARD] <= 0.0 or params[GUARD] <= 0.0:
        return omega
    n = a.istate[i, I.N_OBSTACLES]
    v = a.fstate[i, S.V]
    dt = params[P.DT]
    # Nothing within one step's travel plus a turning-circle diameter: always admissible.
    reach = v * dt + 2.0 * v / holding_rate(params[P.OMEGA_MAX], dt)
    near = False
    for j in range(n):
        if distances[j] - a.obstacles[i, j, OB_RO] <= reach:
            near = True
            break
    if not near:
        return omega
    rate, replaced = guard_rate(
        a.fstate[i, S.MEAS_X],
        a.fstate[i, S.MEAS_Y],
        a.fstate[i, S.MEAS_THETA],
        v,
        omega,
        dt,
        params[P.OMEGA_MAX],
        a.obstacles[i],
        n,
    )
    if replaced:
        a.outputs[i, O.GUARD] = 1.0
        return rate
    return omega


class HarmonicFilter(CompiledFilter):
    """The paper's shared controller (Eq. 2, 12-16) on the switching harmonic field (Sec. 3.4).

    Args:
        config: configuration for direct use (gains, dt, memory).
        hysteresis: keep the hysteresis set M_h (False: the field switches off on leaving M_d).
        allocation: "paper" (Eq. 13-16), "fixed" (constant ``allocation_constant`` wherever the
            field is on) or "traded" (k_s = 1 in M_d, 0 elsewhere). With "traded" the robust
            term of Eq. (12) still reacts to the sign of u_h inside M_d; ``robust=False`` (as in
            the named filter "traded") gives a rate that ignores u_h there.
        allocation_constant: the constant of the "fixed" allocation, in (0, 1].
        superpose: use all obstacles' charges at once instead of the active obstacle's only.
        robust: keep the robust term of Eq. (12) (False: k_a2 = 0).
        step_guard: run the discrete-time step guard (:mod:`shared_env.model.guard`) when the
            configuration's ``controller.step_guard`` is on too. The paper's ablations run
            without it, so that they show what the paper's own terms contribute.
        name: the name reported in results.
    """

    name = "harmonic"
    code = CODE
    paper_guarantees = True

    def __init__(
        self,
        config: EnvConfig | None = None,
        *,
        hysteresis: bool = True,
        allocation: str = "paper",
        allocation_constant: float = 0.5,
        superpose: bool = False,
        robust: bool = True,
        step_guard: bool = True,
        name: str = "harmonic",
    ) -> None:
        super().__init__(config)
        if allocation not in _ALLOCATIONS:
            raise ValueError(
                f"allocation={allocation!r} is invalid: choose from {sorted(_ALLOCATIONS)}"
            )
        if not 0.0 < allocation_constant <= 1.0:
            raise ValueError(
                f"allocation_constant={allocation_constant!r} is invalid: must be in (0, 1]"
            )
        self.hysteresis = bool(hysteresis)
        self.allocation = allocation
        self.allocation_constant = float(allocation_constant)
        self.superpose = bool(superpose)
        self.robust = bool(robust)
        self.step_guard = bool(step_guard)
        self.name = name
        self.paper_guarantees = (
            self.hysteresis and allocation == "paper" and not superpose and robust
        )

    def write_settings(self, params: np.ndarray) -> None:
        params[HYSTERESIS] = 1.0 if self.hysteresis else 0.0
        params[ALLOCATION] = _ALLOCATIONS[self.allocation]
        params[ALLOCATION_CONST] = self.allocation_constant
        params[SUPERPOSE] = 1.0 if self.superpose else 0.0
        params[ROBUST] = 1.0 if self.robust else 0.0
        params[GUARD] = 1.0 if self.step_guard else 0.0

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "hysteresis": self.hysteresis,
            "allocation": self.allocation,
            "allocation_constant": self.allocation_constant,
            "superpose": self.superpose,
            "robust": self.robust,
            "step_guard": self.step_guard,
        }
