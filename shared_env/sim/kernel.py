"""The compiled per-environment step shared by :class:`SharedControlEnv` and the vector env.

One control period of environment ``i`` (Ton, Kan & Mehta 2017, Sec. 2-3)::

    measure     pose the filter sees = true pose + optional Gaussian noise; stored in the
                position memory of Sec. 3.3
    filter      zones and allocation k_s (Eq. 13-16), goal point on entering M_d (Sec. 3.3),
                harmonic field (Eq. 3-8), omega = k_s u_a + (1 - k_s) u_h (Eq. 2, 12),
                singular-line perturbation (Sec. 3.2)
    plant       saturation, actuator lag, exact arc over dt (Eq. 1), clearance along the arc
    outcome     collision / success / out of bounds / time limit, reward terms, observation

All state lives in preallocated arrays whose first axis is the environment index, so the single
env (N = 1) and the vector env (a ``prange`` loop over N) run the same function. The layouts are
the integer constants below; :mod:`shared_env.env` gives them names for Python.
"""

from __future__ import annotations

import math

import numpy as np

from shared_env.model.allocation import (
    OB_RD,
    OB_RH,
    OB_RO,
    OB_X,
    OB_Y,
    ZONE_DANGER,
    ZONE_HYSTERESIS,
    ZONE_SAFE,
    fill_distances,
    update_allocation,
)
from shared_env.model.cbf import safe_rate
from shared_env.model.control import is_adversarial, shared_command
from shared_env.model.dynamics import (
    actuator_lag,
    arc_min_distance,
    arc_step_rotated,
    next_normal,
    next_uniform,
    saturate,
)
from shared_env.model.field import (
    heading_from_field,
    heading_rate_cs,
    obstacle_charge,
    sink_terms,
    source_terms,
    wrap_angle,
)
from shared_env.model.goal import MAX_DEGREE, goal_point
from shared_env.sim.jit import jit, jit_entry, jit_parallel, prange

# --- parameters (shared by all envs of a batch) ------------------------------------------------
P_DT = 0
P_U_H = 1
P_V = 2
P_V_MAX = 3
P_SPEED_STD = 4
P_OMEGA_MAX = 5
P_TAU = 6
P_POS_STD = 7
P_HEAD_STD = 8
P_K_A1 = 9
P_K_A2 = 10
P_ALPHA = 11
P_BETA = 12
P_GAMMA = 13
P_EPS = 14
P_DEGREE = 15
P_HORIZON = 16
P_PERTURBATION = 17
P_BAND = 18
P_TARGET_RADIUS = 19
P_MAX_STEPS = 20
P_FILTER = 21
P_HYSTERESIS = 22
P_ALLOCATION = 23
P_ALLOCATION_CONST = 24
P_SUPERPOSE = 25
P_REWARD = 26
P_W_PROGRESS = 27
P_W_REACH = 28
P_W_COLLISION = 29
P_W_OOB = 30
P_W_TIME = 31
P_W_INTERVENTION = 32
P_W_CLOSING = 33
P_K_OBS = 34
P_GOAL_CLEARANCE = 35
P_CBF_LOOKAHEAD = 36
P_CBF_GAIN = 37
P_CBF_MARGIN = 38
P_CBF_FALLBACK = 39
P_CBF_FALLBACK_RATE = 40
P_CBF_RATE_LIMIT = 41
N_PARAMS = 42

#: Filter codes (``P_FILTER``). EXTERNAL means a Python filter supplied omega.
FILTER_NONE = 0
FILTER_HARMONIC = 1
FILTER_EXTERNAL = 2
FILTER_CBF = 3

#: Allocation modes (``P_ALLOCATION``): the paper's k_s, a constant inside M_d, or traded control.
ALLOCATION_PAPER = 0
ALLOCATION_FIXED = 1
ALLOCATION_TRADED = 2

#: Reward kinds (``P_REWARD``); CUSTOM leaves the reward to Python.
REWARD_OPERATOR = 0
REWARD_ADVERSARY = 1
REWARD_CUSTOM = 2

# --- float state --------------------------------------------------------------------------------
S_X = 0
S_Y = 1
S_THETA = 2
S_OMEGA = 3
S_V = 4
S_T = 5
S_GOAL_X = 6
S_GOAL_Y = 7
S_ENTRY_X = 8
S_ENTRY_Y = 9
S_TARGET_X = 10
S_TARGET_Y = 11
S_XMIN = 12
S_XMAX = 13
S_YMIN = 14
S_YMAX = 15
S_PREV_TARGET_DIST = 16
S_PREV_CLEARANCE = 17
S_MEAS_X = 18
S_MEAS_Y = 19
S_MEAS_THETA = 20
S_COS = 21
S_SIN = 22
N_FSTATE = 23

# --- integer state ------------------------------------------------------------------------------
I_ACTIVE = 0
I_STEP = 1
I_HIST_COUNT = 2
I_HIST_HEAD = 3
I_N_OBSTACLES = 4
I_GOAL_EVENTS = 5
N_ISTATE = 6

# --- per-step outputs (float64; flags are 0/1) ----------------------------------------------------
O_U_H = 0
O_U_A = 1
O_OMEGA_CMD = 2
O_OMEGA = 3
O_K_S = 4
O_ZONE = 5
O_ACTIVE = 6
O_THETA_D = 7
O_THETA_TILDE = 8
O_ADVERSARIAL = 9
O_CLEARANCE = 10
O_ARC_CLEARANCE = 11
O_ARC_CENTER_DISTANCE = 12
O_COLLISION = 13
O_SUCCESS = 14
O_OUT_OF_BOUNDS = 15
O_TERMINATED = 16
O_TRUNCATED = 17
O_REWARD = 18
O_R_PROGRESS = 19
O_R_REACH = 20
O_R_COLLISION = 21
O_R_OUT_OF_BOUNDS = 22
O_R_TIME = 23
O_R_INTERVENTION = 24
O_R_CLOSING = 25
O_GOAL_SWITCHED = 26
O_PERTURBATION = 27
O_T = 28
O_V = 29
O_TARGET_DISTANCE = 30
O_FEASIBLE = 31
O_FALLBACK = 32
N_OUTPUTS = 33

#: Observation: fixed features before the K obstacle triples, and two after them.
OBS_HEAD = 7
OBS_PER_OBSTACLE = 3
OBS_TAIL = 2
#: Clearance reported for an absent obstacle slot (no obstacle within this many metres).
ABSENT_CLEARANCE = 100.0
#: Bound of the observation's otherwise unbounded entries (positions, distances, omega).
OBS_LIMIT = 1.0e4


def observation_size(k_obstacles: int) -> int:
    """Length of the observation vector for K reported obstacles."""
    return OBS_HEAD + OBS_PER_OBSTACLE * k_obstacles + OBS_TAIL


# --- episode specification (one row per env; see shared_env.scenarios.write_spec) ---------------
SP_XMIN = 0
SP_XMAX = 1
SP_YMIN = 2
SP_YMAX = 3
SP_WALL = 4
SP_MIN_TARGET = 5
SP_HAS_START = 6
SP_START_X = 7
SP_START_Y = 8
SP_START_THETA = 9
SP_HAS_TARGET = 10
SP_TARGET_X = 11
SP_TARGET_Y = 12
SP_N_FIXED = 13
SP_N_RANDOM = 14
SP_R_MIN = 15
SP_R_MAX = 16
SP_DANGER_MARGIN = 17
SP_HYSTERESIS_MARGIN = 18
SP_INFLATE = 19
SP_GAP = 20
N_SPEC = 21

#: Outcome of sampling an episode.
STATUS_OK = 0
STATUS_NO_START = 1
STATUS_NO_TARGET = 2
STATUS_NO_OBSTACLE = 3
STATUS_START_INSIDE = 4
#: Rejection-sampling attempts per sampled quantity.
MAX_ATTEMPTS = 2000

#: Autoreset modes of :func:`step_batch`.
AUTORESET_NEXT_STEP = 0
AUTORESET_SAME_STEP = 1

#: Rows of the distance scratch: to each centre from the true pose and from the measured pose.
D_TRUE = 0
D_MEASURED = 1


@jit
def nearest_clearances(i: int, obstacles, n_obstacles: int, scratch):
    """(min clearance d - r_o, min centre distance) from the true-pose distances in scratch."""
    best_clearance = math.inf
    best_distance = math.inf
    for j in range(n_obstacles):
        d = scratch[i, D_TRUE, j]
        best_distance = min(best_distance, d)
        best_clearance = min(best_clearance, d - obstacles[i, j, OB_RO])
    return best_clearance, best_distance


@jit
def write_observation(i: int, fstate, istate, obstacles, scratch, outputs, params, obs) -> None:
    """Observation row i from the true pose (see the index table of SharedControlEnv)."""
    x = fstate[i, S_X]
    y = fstate[i, S_Y]
    cos_t = fstate[i, S_COS]
    sin_t = fstate[i, S_SIN]
    row = obs[i]
    row[0] = min(OBS_LIMIT, max(-OBS_LIMIT, x))
    row[1] = min(OBS_LIMIT, max(-OBS_LIMIT, y))
    row[2] = cos_t
    row[3] = sin_t
    row[4] = fstate[i, S_V]
    dx = fstate[i, S_TARGET_X] - x
    dy = fstate[i, S_TARGET_Y] - y
    row[5] = min(OBS_LIMIT, math.sqrt(dx * dx + dy * dy))
    row[6] = math.atan2(cos_t * dy - sin_t * dx, cos_t * dx + sin_t * dy)
    n = istate[i, I_N_OBSTACLES]
    k_obs = int(params[P_K_OBS])
    previous = -math.inf
    previous_j = -1
    for k in range(k_obs):
        chosen = -1
        chosen_c = math.inf
        for j in range(n):
            c = scratch[i, D_TRUE, j] - obstacles[i, j, OB_RO]
            after = c > previous or (c == previous and j > previous_j)
            if after and (c < chosen_c or (c == chosen_c and j < chosen)):
                chosen = j
                chosen_c = c
        base = OBS_HEAD + OBS_PER_OBSTACLE * k
        if chosen < 0:
            row[base] = ABSENT_CLEARANCE
            row[base + 1] = 0.0
            row[base + 2] = 0.0
        else:
            ox = obstacles[i, chosen, OB_X] - x
            oy = obstacles[i, chosen, OB_Y] - y
            row[base] = min(OBS_LIMIT, chosen_c)
            row[base + 1] = math.atan2(cos_t * oy - sin_t * ox, cos_t * ox + sin_t * oy)
            row[base + 2] = obstacles[i, chosen, OB_RO]
            previous = chosen_c
            previous_j = chosen
    tail = OBS_HEAD + OBS_PER_OBSTACLE * k_obs
    row[tail] = min(OBS_LIMIT, max(-OBS_LIMIT, fstate[i, S_OMEGA]))
    row[tail + 1] = outputs[i, O_K_S]


@jit
def _clear_of(
    px: float, py: float, obstacles, n_obstacles: int, radius_column: int, extra: float
) -> bool:
    """p lies outside the given radius (plus ``extra``) of every listed obstacle."""
    for j in range(n_obstacles):
        dx = px - obstacles[j, OB_X]
        dy = py - obstacles[j, OB_Y]
        limit = obstacles[j, radius_column] + extra
        if dx * dx + dy * dy < limit * limit:
            return False
    return True


@jit
def _uniform(rng, i: int, low: float, high: float) -> float:
    return low + (high - low) * next_uniform(rng, i)


@jit
def sample_episode(i: int, spec, fixed, obstacles, fstate, istate, rng) -> int:
    """Draw episode i from its specification row with env i's generator; returns a STATUS_*.

    Order of draws: start (if not fixed: uniform in the workspace less the wall margin, inside
    M_s of the fixed obstacles, uniform heading), target (if not fixed: clear of the fixed
    obstacles' danger sets, at least SP_MIN_TARGET from the start), then the random obstacles
    (radius uniform, centre uniform; clear of the start's hysteresis and the target's danger
    distance and SP_GAP apart from the others). Radii are inflated by the robot radius.
    """
    s = spec[i]
    inflate = s[SP_INFLATE]
    wall = s[SP_WALL]
    x_lo = s[SP_XMIN] + wall
    x_hi = s[SP_XMAX] - wall
    y_lo = s[SP_YMIN] + wall
    y_hi = s[SP_YMAX] - wall
    n = int(s[SP_N_FIXED])
    for j in range(n):
        obstacles[i, j, OB_X] = fixed[i, j, OB_X]
        obstacles[i, j, OB_Y] = fixed[i, j, OB_Y]
        obstacles[i, j, OB_RO] = fixed[i, j, OB_RO] + inflate
        obstacles[i, j, OB_RD] = fixed[i, j, OB_RD] + inflate
        obstacles[i, j, OB_RH] = fixed[i, j, OB_RH] + inflate

    if s[SP_HAS_START] > 0.0:
        sx = s[SP_START_X]
        sy = s[SP_START_Y]
        sth = s[SP_START_THETA]
    else:
        found = False
        sx = sy = 0.0
        for _ in range(MAX_ATTEMPTS):
            sx = _uniform(rng, i, x_lo, x_hi)
            sy = _uniform(rng, i, y_lo, y_hi)
            if _clear_of(sx, sy, obstacles[i], n, OB_RH, 0.0):
                found = True
                break
        if not found:
            return STATUS_NO_START
        sth = _uniform(rng, i, -math.pi, math.pi)

    if s[SP_HAS_TARGET] > 0.0:
        tx = s[SP_TARGET_X]
        ty = s[SP_TARGET_Y]
    else:
        found = False
        tx = ty = 0.0
        min_far = s[SP_MIN_TARGET]
        for _ in range(MAX_ATTEMPTS):
            tx = _uniform(rng, i, x_lo, x_hi)
            ty = _uniform(rng, i, y_lo, y_hi)
            far = (tx - sx) ** 2 + (ty - sy) ** 2 >= min_far * min_far
            if far and _clear_of(tx, ty, obstacles[i], n, OB_RD, 0.0):
                found = True
                break
        if not found:
            return STATUS_NO_TARGET

    for _k in range(int(s[SP_N_RANDOM])):
        placed = False
        for _ in range(MAX_ATTEMPTS):
            r_o = _uniform(rng, i, s[SP_R_MIN], s[SP_R_MAX])
            r_d = r_o + s[SP_DANGER_MARGIN]
            r_h = r_d + s[SP_HYSTERESIS_MARGIN]
            cx = _uniform(rng, i, x_lo + r_o, x_hi - r_o)
            cy = _uniform(rng, i, y_lo + r_o, y_hi - r_o)
            ok = (cx - sx) ** 2 + (cy - sy) ** 2 >= (r_h + inflate) ** 2
            ok = ok and (cx - tx) ** 2 + (cy - ty) ** 2 >= (r_d + inflate) ** 2
            if ok:
                for m in range(n):
                    gap = r_o + inflate + obstacles[i, m, OB_RO] + s[SP_GAP]
                    if (cx - obstacles[i, m, OB_X]) ** 2 + (
                        cy - obstacles[i, m, OB_Y]
                    ) ** 2 < gap * gap:
                        ok = False
                        break
            if ok:
                obstacles[i, n, OB_X] = cx
                obstacles[i, n, OB_Y] = cy
                obstacles[i, n, OB_RO] = r_o + inflate
                obstacles[i, n, OB_RD] = r_d + inflate
                obstacles[i, n, OB_RH] = r_h + inflate
                n += 1
                placed = True
                break
        if not placed:
            return STATUS_NO_OBSTACLE

    if not _clear_of(sx, sy, obstacles[i], n, OB_RO, 0.0):
        return STATUS_START_INSIDE
    istate[i, I_N_OBSTACLES] = n
    fstate[i, S_X] = sx
    fstate[i, S_Y] = sy
    fstate[i, S_THETA] = sth
    fstate[i, S_TARGET_X] = tx
    fstate[i, S_TARGET_Y] = ty
    fstate[i, S_XMIN] = s[SP_XMIN]
    fstate[i, S_XMAX] = s[SP_XMAX]
    fstate[i, S_YMIN] = s[SP_YMIN]
    fstate[i, S_YMAX] = s[SP_YMAX]
    return STATUS_OK


@jit
def reset_env(i: int, fstate, istate, obstacles, scratch, outputs, params, obs) -> None:
    """Start episode i from the pose, target and obstacles already written to its rows."""
    fstate[i, S_OMEGA] = 0.0
    fstate[i, S_V] = params[P_V]
    fstate[i, S_T] = 0.0
    fstate[i, S_GOAL_X] = math.nan
    fstate[i, S_GOAL_Y] = math.nan
    fstate[i, S_ENTRY_X] = math.nan
    fstate[i, S_ENTRY_Y] = math.nan
    fstate[i, S_MEAS_X] = fstate[i, S_X]
    fstate[i, S_MEAS_Y] = fstate[i, S_Y]
    fstate[i, S_MEAS_THETA] = fstate[i, S_THETA]
    fstate[i, S_COS] = math.cos(fstate[i, S_THETA])
    fstate[i, S_SIN] = math.sin(fstate[i, S_THETA])
    istate[i, I_ACTIVE] = -1
    istate[i, I_STEP] = 0
    istate[i, I_HIST_COUNT] = 0
    istate[i, I_HIST_HEAD] = 0
    istate[i, I_GOAL_EVENTS] = 0
    x = fstate[i, S_X]
    y = fstate[i, S_Y]
    n = istate[i, I_N_OBSTACLES]
    fill_distances(x, y, obstacles[i], n, scratch[i, D_TRUE])
    clearance, center_distance = nearest_clearances(i, obstacles, n, scratch)
    target_distance = math.hypot(fstate[i, S_TARGET_X] - x, fstate[i, S_TARGET_Y] - y)
    fstate[i, S_PREV_TARGET_DIST] = target_distance
    fstate[i, S_PREV_CLEARANCE] = clearance
    out = outputs[i]
    for k in range(out.shape[0]):
        out[k] = 0.0
    out[O_ACTIVE] = -1.0
    out[O_CLEARANCE] = clearance
    out[O_ARC_CLEARANCE] = clearance
    out[O_ARC_CENTER_DISTANCE] = center_distance
    zone = ZONE_SAFE
    for j in range(n):
        d = scratch[i, D_TRUE, j]
        if d <= obstacles[i, j, OB_RD]:
            zone = ZONE_DANGER
        elif d < obstacles[i, j, OB_RH] and zone == ZONE_SAFE:
            zone = ZONE_HYSTERESIS
    out[O_ZONE] = zone
    out[O_V] = params[P_V]
    out[O_TARGET_DISTANCE] = target_distance
    out[O_FEASIBLE] = 1.0
    write_observation(i, fstate, istate, obstacles, scratch, outputs, params, obs)


@jit_entry
def reset_episode(
    i, spec, fixed, fstate, istate, obstacles, scratch, rng, outputs, params, obs
) -> int:
    """Sample episode i and start it; returns a STATUS_* (the env is unchanged unless OK)."""
    status = sample_episode(i, spec, fixed, obstacles, fstate, istate, rng)
    if status == STATUS_OK:
        reset_env(i, fstate, istate, obstacles, scratch, outputs, params, obs)
    return status


@jit
def measure(i: int, fstate, istate, history, rng, params) -> None:
    """Measured pose (true pose + Gaussian noise) and the position memory of Sec. 3.3."""
    mx = fstate[i, S_X]
    my = fstate[i, S_Y]
    mth = fstate[i, S_THETA]
    if params[P_POS_STD] > 0.0:
        mx += params[P_POS_STD] * next_normal(rng, i)
        my += params[P_POS_STD] * next_normal(rng, i)
    if params[P_HEAD_STD] > 0.0:
        mth += params[P_HEAD_STD] * next_normal(rng, i)
    remember(i, mx, my, mth, fstate, istate, history)


@jit
def remember(i: int, mx: float, my: float, mth: float, fstate, istate, history) -> None:
    """Store the measured pose for the filter and push its position into the memory (Sec. 3.3)."""
    fstate[i, S_MEAS_X] = mx
    fstate[i, S_MEAS_Y] = my
    fstate[i, S_MEAS_THETA] = mth
    size_m = history.shape[1]
    head = istate[i, I_HIST_HEAD]
    history[i, head, 0] = mx
    history[i, head, 1] = my
    history[i, head, 2] = fstate[i, S_T]
    istate[i, I_HIST_HEAD] = (head + 1) % size_m
    istate[i, I_HIST_COUNT] = min(istate[i, I_HIST_COUNT] + 1, size_m)


@jit
def allocation_weight(k_s_paper: float, zone: int, params) -> float:
    """The allocation actually used: the paper's k_s, a constant in M_d, or traded 0/1."""
    mode = int(params[P_ALLOCATION])
    if mode == ALLOCATION_PAPER or k_s_paper <= 0.0:
        return k_s_paper
    if mode == ALLOCATION_FIXED:
        return params[P_ALLOCATION_CONST]
    return 1.0 if zone == ZONE_DANGER else 0.0


@jit
def field_heading(px, py, cos_t, sin_t, v, gx, gy, obstacles, n_obstacles, active, superpose):
    """theta_d and theta_d_dot at p for the active obstacle's field, or all fields superposed.

    ``cos_t``, ``sin_t``: cosine and sine of the measured heading (for Eq. 8).
    """
    fx, fy, jxx, jxy, jyy = sink_terms(px, py, gx, gy)
    for j in range(n_obstacles):
        if j == active or superpose:
            cx = obstacles[j, OB_X]
            cy = obstacles[j, OB_Y]
            q = obstacle_charge(obstacles[j, OB_RO], math.hypot(cx - gx, cy - gy))
            sx, sy, sxx, sxy, syy = source_terms(px, py, cx, cy, q)
            fx += sx
            fy += sy
            jxx += sxx
            jxy += sxy
            jyy += syy
    theta_d, dtheta_dx, dtheta_dy = heading_from_field(fx, fy, jxx, jxy, jyy)
    return theta_d, heading_rate_cs(dtheta_dx, dtheta_dy, v, cos_t, sin_t)


@jit
def singular_perturbation(px, py, gx, gy, cx, cy, band, magnitude) -> float:
    """A small turn off the singular line through g and c on the saddle's side (Sec. 3.2).

    Within ``band`` metres of the line, beyond the obstacle centre as seen from the goal, the
    rate ``-magnitude * sgn(e)`` (e the signed offset, sgn(0) taken as +1) turns the robot away
    from the line so that theta_d stays trackable with finite effort.
    """
    ux = cx - gx
    uy = cy - gy
    norm = math.sqrt(ux * ux + uy * uy)
    ux /= norm
    uy /= norm
    rx = px - cx
    ry = py - cy
    if rx * ux + ry * uy <= 0.0:
        return 0.0
    offset = rx * -uy + ry * ux
    if abs(offset) >= band:
        return 0.0
    return -magnitude if offset >= 0.0 else magnitude


@jit
def cbf_filter(u_h, px, py, theta, v, obstacles, n_obstacles, zone, out, params) -> float:
    """The CBF filter of :mod:`shared_env.model.cbf`; writes its diagnostics into ``out``.

    k_s is 1 on steps where the filter changed u_h (the rate is then the autonomy's, u_a) and 0
    where u_h passed unchanged, so omega = k_s u_a + (1 - k_s) u_h (Eq. 2) holds exactly.
    """
    omega, feasible, fallback, binding = safe_rate(
        px,
        py,
        theta,
        v,
        u_h,
        obstacles,
        n_obstacles,
        params[P_CBF_LOOKAHEAD],
        params[P_CBF_GAIN],
        params[P_CBF_MARGIN],
        min(params[P_OMEGA_MAX], params[P_CBF_RATE_LIMIT]),
        int(params[P_CBF_FALLBACK]),
        params[P_CBF_FALLBACK_RATE],
    )
    changed = omega != u_h
    out[O_K_S] = 1.0 if changed else 0.0
    out[O_U_A] = omega if changed else 0.0
    out[O_ZONE] = zone
    out[O_ACTIVE] = binding
    out[O_THETA_D] = 0.0
    out[O_THETA_TILDE] = 0.0
    out[O_ADVERSARIAL] = 0.0
    out[O_GOAL_SWITCHED] = 0.0
    out[O_PERTURBATION] = 0.0
    out[O_FEASIBLE] = 1.0 if feasible else 0.0
    out[O_FALLBACK] = 1.0 if fallback else 0.0
    return omega


@jit
def builtin_filter(
    i: int, u_h: float, fstate, istate, obstacles, history, scratch, work, outputs, params
) -> float:
    """The compiled filters on the measured pose; writes diagnostics, returns omega (pre-limits)."""
    out = outputs[i]
    px = fstate[i, S_MEAS_X]
    py = fstate[i, S_MEAS_Y]
    theta = fstate[i, S_MEAS_THETA]
    v = fstate[i, S_V]
    n = istate[i, I_N_OBSTACLES]
    if params[P_POS_STD] > 0.0:
        distances = scratch[i, D_MEASURED]
        fill_distances(px, py, obstacles[i], n, distances)
    else:
        distances = scratch[i, D_TRUE]
    active, switched, k_s, zone = update_allocation(
        distances,
        obstacles[i],
        n,
        istate[i, I_ACTIVE],
        params[P_BETA],
        params[P_GAMMA],
        params[P_EPS],
        params[P_HYSTERESIS] > 0.0,
    )
    if int(params[P_FILTER]) == FILTER_CBF:
        istate[i, I_ACTIVE] = -1
        return cbf_filter(u_h, px, py, theta, v, obstacles[i], n, zone, out, params)
    if int(params[P_FILTER]) == FILTER_NONE:
        active = -1
        switched = False
        k_s = 0.0
    else:
        k_s = allocation_weight(k_s, zone, params)
    istate[i, I_ACTIVE] = active
    out[O_GOAL_SWITCHED] = 0.0
    if switched:
        gx, gy = goal_point(
            px,
            py,
            theta,
            v,
            history[i],
            istate[i, I_HIST_COUNT],
            istate[i, I_HIST_HEAD],
            int(params[P_DEGREE]),
            params[P_HORIZON],
            obstacles[i],
            n,
            work[i],
            params[P_GOAL_CLEARANCE],
        )
        fstate[i, S_GOAL_X] = gx
        fstate[i, S_GOAL_Y] = gy
        fstate[i, S_ENTRY_X] = px
        fstate[i, S_ENTRY_Y] = py
        istate[i, I_GOAL_EVENTS] += 1
        out[O_GOAL_SWITCHED] = 1.0
    out[O_K_S] = k_s
    out[O_ZONE] = zone
    out[O_ACTIVE] = active
    out[O_PERTURBATION] = 0.0
    out[O_FEASIBLE] = 1.0
    out[O_FALLBACK] = 0.0
    if active < 0:
        out[O_U_A] = 0.0
        out[O_THETA_D] = 0.0
        out[O_THETA_TILDE] = 0.0
        out[O_ADVERSARIAL] = 0.0
        return u_h
    gx = fstate[i, S_GOAL_X]
    gy = fstate[i, S_GOAL_Y]
    cos_t = math.cos(theta)
    sin_t = math.sin(theta)
    theta_d, theta_d_dot = field_heading(
        px, py, cos_t, sin_t, v, gx, gy, obstacles[i], n, active, params[P_SUPERPOSE] > 0.0
    )
    omega, u_a, theta_tilde = shared_command(
        theta, theta_d, theta_d_dot, u_h, k_s, params[P_K_A1], params[P_K_A2], params[P_ALPHA]
    )
    out[O_THETA_D] = theta_d
    out[O_THETA_TILDE] = theta_tilde
    out[O_ADVERSARIAL] = 1.0 if is_adversarial(u_h, theta_tilde) else 0.0
    out[O_U_A] = u_a
    if k_s > 0.0 and params[P_PERTURBATION] > 0.0:
        bump = singular_perturbation(
            px,
            py,
            gx,
            gy,
            obstacles[i, active, OB_X],
            obstacles[i, active, OB_Y],
            params[P_BAND],
            params[P_PERTURBATION],
        )
        out[O_PERTURBATION] = bump
        omega += bump
    return omega


@jit
def advance(i, u_h, omega_command, fstate, istate, obstacles, scratch, rng, outputs, params, obs):
    """Limits, the exact arc (Eq. 1), outcome flags, reward terms and the next observation.

    The clearance along the arc is computed exactly (:func:`arc_min_distance`) for every obstacle
    whose boundary lies within two step lengths of the arc's end points, which includes every
    possible collision; farther away the smaller end-point value is used.
    """
    out = outputs[i]
    dt = params[P_DT]
    out[O_U_H] = u_h
    out[O_OMEGA_CMD] = omega_command
    omega = actuator_lag(
        fstate[i, S_OMEGA], saturate(omega_command, params[P_OMEGA_MAX]), params[P_TAU], dt
    )
    v = params[P_V]
    if params[P_SPEED_STD] > 0.0:
        v = min(params[P_V_MAX], max(0.0, v + params[P_SPEED_STD] * next_normal(rng, i)))
    x0 = fstate[i, S_X]
    y0 = fstate[i, S_Y]
    theta0 = fstate[i, S_THETA]
    x, y, theta, cos_t, sin_t = arc_step_rotated(
        x0, y0, theta0, fstate[i, S_COS], fstate[i, S_SIN], v, omega, dt
    )
    theta = wrap_angle(theta)
    n = istate[i, I_N_OBSTACLES]
    reach = 2.0 * v * dt
    arc_clearance = math.inf
    arc_center = math.inf
    clearance = math.inf
    for j in range(n):
        cx = obstacles[i, j, OB_X]
        cy = obstacles[i, j, OB_Y]
        r_o = obstacles[i, j, OB_RO]
        dx = x - cx
        dy = y - cy
        d_end = math.sqrt(dx * dx + dy * dy)
        d_min = min(scratch[i, D_TRUE, j], d_end)
        if d_min - r_o < reach:
            d_min = arc_min_distance(x0, y0, theta0, v, omega, dt, cx, cy)
        scratch[i, D_TRUE, j] = d_end
        arc_center = min(arc_center, d_min)
        arc_clearance = min(arc_clearance, d_min - r_o)
        clearance = min(clearance, d_end - r_o)
    fstate[i, S_X] = x
    fstate[i, S_Y] = y
    fstate[i, S_THETA] = theta
    fstate[i, S_COS] = cos_t
    fstate[i, S_SIN] = sin_t
    fstate[i, S_OMEGA] = omega
    fstate[i, S_V] = v
    t = fstate[i, S_T] + dt
    fstate[i, S_T] = t
    step = istate[i, I_STEP] + 1
    istate[i, I_STEP] = step

    tdx = fstate[i, S_TARGET_X] - x
    tdy = fstate[i, S_TARGET_Y] - y
    target_distance = math.sqrt(tdx * tdx + tdy * tdy)
    collision = arc_clearance < 0.0
    success = (not collision) and target_distance < params[P_TARGET_RADIUS]
    out_of_bounds = (
        x < fstate[i, S_XMIN]
        or x > fstate[i, S_XMAX]
        or y < fstate[i, S_YMIN]
        or y > fstate[i, S_YMAX]
    )
    terminated = collision or success or out_of_bounds
    truncated = (not terminated) and step >= params[P_MAX_STEPS]

    out[O_OMEGA] = omega
    out[O_V] = v
    out[O_T] = t
    out[O_CLEARANCE] = clearance
    out[O_ARC_CLEARANCE] = arc_clearance
    out[O_ARC_CENTER_DISTANCE] = arc_center
    out[O_TARGET_DISTANCE] = target_distance
    out[O_COLLISION] = 1.0 if collision else 0.0
    out[O_SUCCESS] = 1.0 if success else 0.0
    out[O_OUT_OF_BOUNDS] = 1.0 if out_of_bounds else 0.0
    out[O_TERMINATED] = 1.0 if terminated else 0.0
    out[O_TRUNCATED] = 1.0 if truncated else 0.0

    r_progress = 0.0
    r_reach = 0.0
    r_collision = 0.0
    r_oob = 0.0
    r_closing = 0.0
    r_intervention = 0.0
    r_time = -params[P_W_TIME] * dt
    kind = int(params[P_REWARD])
    if kind == REWARD_OPERATOR:
        r_progress = params[P_W_PROGRESS] * (fstate[i, S_PREV_TARGET_DIST] - target_distance)
        r_reach = params[P_W_REACH] if success else 0.0
        r_collision = -params[P_W_COLLISION] if collision else 0.0
        r_oob = -params[P_W_OOB] if out_of_bounds else 0.0
        r_intervention = -params[P_W_INTERVENTION] * (omega - u_h) ** 2 * dt
    elif kind == REWARD_ADVERSARY:
        previous = fstate[i, S_PREV_CLEARANCE]
        if n > 0:
            r_closing = params[P_W_CLOSING] * (previous - clearance)
        r_collision = params[P_W_COLLISION] if collision else 0.0
        r_oob = -params[P_W_OOB] if out_of_bounds else 0.0
    else:
        r_time = 0.0
    out[O_R_PROGRESS] = r_progress
    out[O_R_REACH] = r_reach
    out[O_R_COLLISION] = r_collision
    out[O_R_OUT_OF_BOUNDS] = r_oob
    out[O_R_TIME] = r_time
    out[O_R_INTERVENTION] = r_intervention
    out[O_R_CLOSING] = r_closing
    out[O_REWARD] = r_progress + r_reach + r_collision + r_oob + r_time + r_intervention + r_closing
    fstate[i, S_PREV_TARGET_DIST] = target_distance
    fstate[i, S_PREV_CLEARANCE] = clearance
    write_observation(i, fstate, istate, obstacles, scratch, outputs, params, obs)


@jit_entry
def step_env(
    i, action, fstate, istate, obstacles, history, scratch, work, rng, outputs, params, obs
):
    """One full control period of env i with a built-in filter; action in [-1, 1] (clipped)."""
    u_h = params[P_U_H] * min(1.0, max(-1.0, action))
    measure(i, fstate, istate, history, rng, params)
    omega = builtin_filter(
        i, u_h, fstate, istate, obstacles, history, scratch, work, outputs, params
    )
    advance(i, u_h, omega, fstate, istate, obstacles, scratch, rng, outputs, params, obs)


@jit
def copy_row(destination, source) -> None:
    """destination[:] = source for 1-d rows, without a temporary."""
    for k in range(source.shape[0]):
        destination[k] = source[k]


@jit
def batch_env(
    i,
    actions,
    mode,
    done,
    status,
    final_obs,
    final_outputs,
    final_fstate,
    spec,
    fixed,
    fstate,
    istate,
    obstacles,
    history,
    scratch,
    work,
    rng,
    outputs,
    params,
    obs,
) -> None:
    """Env i's part of a batch step, with gymnasium's autoreset semantics (see step_batch)."""
    status[i] = STATUS_OK
    if mode == AUTORESET_NEXT_STEP and done[i] != 0:
        status[i] = reset_episode(
            i, spec, fixed, fstate, istate, obstacles, scratch, rng, outputs, params, obs
        )
        done[i] = 0
        return
    step_env(
        i, actions[i], fstate, istate, obstacles, history, scratch, work, rng, outputs, params, obs
    )
    ended = outputs[i, O_TERMINATED] != 0.0 or outputs[i, O_TRUNCATED] != 0.0
    done[i] = 1 if ended else 0
    if ended and mode == AUTORESET_SAME_STEP:
        copy_row(final_obs[i], obs[i])
        copy_row(final_outputs[i], outputs[i])
        copy_row(final_fstate[i], fstate[i])
        status[i] = reset_episode(
            i, spec, fixed, fstate, istate, obstacles, scratch, rng, outputs, params, obs
        )


@jit_parallel
def step_batch(
    actions,
    mode,
    done,
    status,
    final_obs,
    final_outputs,
    final_fstate,
    spec,
    fixed,
    fstate,
    istate,
    obstacles,
    history,
    scratch,
    work,
    rng,
    outputs,
    params,
    obs,
):
    """One control period of every env, in parallel over numba's threads.

    ``mode`` AUTORESET_NEXT_STEP: envs whose ``done`` flag is set are reset instead of stepped
    (their action is ignored, reward 0, not terminated). AUTORESET_SAME_STEP: envs that end
    within this step have their last observation, outputs and state copied to the ``final_*``
    arrays and are reset at once. On return ``done[i]`` says whether env i ended this step, and
    ``status[i]`` is the STATUS_* of any reset made.
    """
    for i in prange(actions.shape[0]):
        batch_env(
            i,
            actions,
            mode,
            done,
            status,
            final_obs,
            final_outputs,
            final_fstate,
            spec,
            fixed,
            fstate,
            istate,
            obstacles,
            history,
            scratch,
            work,
            rng,
            outputs,
            params,
            obs,
        )


@jit_entry
def step_batch_serial(
    actions,
    mode,
    done,
    status,
    final_obs,
    final_outputs,
    final_fstate,
    spec,
    fixed,
    fstate,
    istate,
    obstacles,
    history,
    scratch,
    work,
    rng,
    outputs,
    params,
    obs,
):
    """:func:`step_batch` on one thread: for small batches, and when other processes hold the
    cores (waiting for a descheduled worker thread then costs more than the work).

    It is a function of its own, not the same Python function compiled twice: numba's on-disk
    cache is keyed by the Python function, so the two would load each other's machine code.
    """
    for i in range(actions.shape[0]):
        batch_env(
            i,
            actions,
            mode,
            done,
            status,
            final_obs,
            final_outputs,
            final_fstate,
            spec,
            fixed,
            fstate,
            istate,
            obstacles,
            history,
            scratch,
            work,
            rng,
            outputs,
            params,
            obs,
        )


def allocate(
    n_envs: int, n_obstacles: int, history_length: int, k_obs: int
) -> dict[str, np.ndarray]:
    """Preallocated state arrays for ``n_envs`` environments with up to ``n_obstacles`` each."""
    n_obstacles = max(n_obstacles, 1)
    return {
        "fstate": np.zeros((n_envs, N_FSTATE)),
        "istate": np.zeros((n_envs, N_ISTATE), dtype=np.int64),
        "obstacles": np.zeros((n_envs, n_obstacles, 5)),
        "history": np.zeros((n_envs, history_length, 3)),
        "scratch": np.zeros((n_envs, 2, n_obstacles)),
        "work": np.zeros((n_envs, 2, MAX_DEGREE + 1, MAX_DEGREE + 2)),
        "rng": np.zeros(n_envs, dtype=np.uint64),
        "outputs": np.zeros((n_envs, N_OUTPUTS)),
        "obs": np.zeros((n_envs, observation_size(k_obs)), dtype=np.float32),
        "spec": np.zeros((n_envs, N_SPEC)),
        "fixed": np.zeros((n_envs, n_obstacles, 5)),
    }


def make_params(config, compiled_filter=None) -> np.ndarray:
    """The kernel parameter vector for an :class:`~shared_env.config.EnvConfig` and a filter.

    Args:
        config: the environment configuration.
        compiled_filter: a built-in filter that writes its selection and flags; ``None`` marks a
            Python filter (``FILTER_EXTERNAL``).
    """
    robot = config.robot
    ctrl = config.controller
    weights = config.reward
    p = np.zeros(N_PARAMS)
    p[P_DT] = config.dt
    p[P_U_H] = config.U_h
    p[P_V] = robot.v
    p[P_V_MAX] = robot.speed_bound
    p[P_SPEED_STD] = robot.speed_noise
    p[P_OMEGA_MAX] = robot.omega_max
    p[P_TAU] = robot.actuator_tau
    p[P_POS_STD] = robot.position_noise
    p[P_HEAD_STD] = robot.heading_noise
    p[P_K_A1] = ctrl.k_a1
    p[P_K_A2] = ctrl.k_a2
    p[P_ALPHA] = ctrl.alpha
    p[P_BETA] = ctrl.beta
    p[P_GAMMA] = ctrl.gamma
    p[P_EPS] = ctrl.eps
    p[P_DEGREE] = ctrl.goal_degree
    p[P_HORIZON] = ctrl.goal_horizon
    p[P_PERTURBATION] = ctrl.singular_perturbation
    p[P_BAND] = ctrl.singular_band
    p[P_GOAL_CLEARANCE] = ctrl.goal_clearance
    p[P_TARGET_RADIUS] = config.target_radius
    p[P_MAX_STEPS] = config.max_steps
    p[P_HYSTERESIS] = 1.0
    p[P_ALLOCATION] = ALLOCATION_PAPER
    p[P_REWARD] = REWARD_OPERATOR if weights.kind == "operator" else REWARD_ADVERSARY
    p[P_W_PROGRESS] = weights.progress
    p[P_W_REACH] = weights.reach
    p[P_W_COLLISION] = weights.collision
    p[P_W_OOB] = weights.out_of_bounds
    p[P_W_TIME] = weights.time
    p[P_W_INTERVENTION] = weights.intervention
    p[P_W_CLOSING] = weights.closing
    p[P_K_OBS] = config.obstacles_observed
    if compiled_filter is None:
        p[P_FILTER] = FILTER_EXTERNAL
    else:
        compiled_filter.write_params(p)
    return p
