"""The compiled per-environment step shared by :class:`SharedControlEnv` and the vector env.

One control period of environment ``i`` (Ton, Kan & Mehta 2017, Sec. 2-3)::

    measure     pose the filter sees = true pose + optional Gaussian noise; stored in the
                position memory of Sec. 3.3
    filter      the compiled filter's step (:mod:`shared_env.filters`), dispatched on its code:
                for the harmonic filter zones and allocation k_s (Eq. 9-16), goal point on
                entering M_d (Sec. 3.3), harmonic field (Eq. 3-8),
                omega = k_s u_a + (1 - k_s) u_h (Eq. 2, 12), singular-line perturbation
    plant       saturation, actuator lag, exact arc over dt (Eq. 1), clearance along the arc
    outcome     collision / success / out of bounds / time limit, reward terms, observation

All state lives in preallocated arrays whose first axis is the environment index, so the single
env (N = 1) and the vector env (:func:`batch_chunks` over N, on one thread or several) run the
same function. The arrays travel
together as one :data:`KernelArrays` tuple; their columns are the slots of
:mod:`shared_env.sim.layout`.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from shared_env.filters import cbf, harmonic, none
from shared_env.model.allocation import (
    OB_COLUMNS,
    OB_RD,
    OB_RH,
    OB_RO,
    OB_X,
    OB_Y,
    ZONE_DANGER,
    ZONE_HYSTERESIS,
    ZONE_SAFE,
    fill_distances,
)
from shared_env.model.dynamics import (
    actuator_lag,
    arc_extent,
    arc_min_distance,
    arc_step_rotated,
    next_normal,
    next_uniform,
    saturate,
)
from shared_env.model.field import wrap_angle
from shared_env.model.goal import MAX_DEGREE
from shared_env.sim.bearing import estimate_bearings
from shared_env.sim.jit import fetch_add, jit, jit_entry
from shared_env.sim.layout import (
    ABSENT_CLEARANCE,
    FILTER_OUTPUT_COLUMNS,
    FILTER_OUTPUT_DEFAULTS,
    MAX_ATTEMPTS,
    N_FSTATE,
    N_ISTATE,
    N_OUTPUTS,
    N_PARAMS,
    N_SPEC,
    OBS_HEAD,
    OBS_LIMIT,
    OBS_PER_OBSTACLE,
    REWARD_ADVERSARY,
    REWARD_OPERATOR,
    SP,
    STATE_INFO_COLUMNS,
    STATUS_NO_OBSTACLE,
    STATUS_NO_START,
    STATUS_NO_TARGET,
    STATUS_OK,
    STATUS_START_INSIDE,
    I,
    O,
    P,
    S,
    observation_size,
)

#: Every array of a batch of envs, passed to the kernel as one tuple (first axis: the env).
#:
#: * ``params`` (N_PARAMS,): shared parameters (:data:`shared_env.sim.layout.P`)
#: * ``fstate`` (N, N_FSTATE), ``istate`` (N, N_ISTATE): float and int state (``S``, ``I``)
#: * ``obstacles`` (N, n_max, 5): the episode's obstacles (``OB_*`` columns, radii inflated)
#: * ``history`` (N, m, 3): the goal-point memory ring (x, y, t; Sec. 3.3)
#: * ``scratch`` (N, 3, n_max): centre distances from the true and the measured pose, and from
#:   the arc of the last step (:func:`advance`)
#: * ``work`` (N, 2, ...): the goal-point fit's normal equations
#: * ``rng`` (N,) uint64: each env's random stream
#: * ``outputs`` (N, N_OUTPUTS): the step's outputs (``O``); ``obs`` (N, d) float32
#: * ``spec`` (N, N_SPEC), ``fixed`` (N, n_max, 5): the episode specification (``SP``)
#: * ``done``, ``status``, ``final_obs``, ``final_outputs``, ``final_fstate``: autoreset
#: * ``bearings`` (3, 1 + K, N): the observation's bearings (the target's, then the K observed
#:   obstacles'), as the (y, x) of their atan2 and its estimate, env last so that a pass over a
#:   chunk of envs reads them contiguously (:func:`write_bearings`)
KernelArrays = namedtuple(
    "KernelArrays",
    [
        "params",
        "fstate",
        "istate",
        "obstacles",
        "history",
        "scratch",
        "work",
        "rng",
        "outputs",
        "obs",
        "spec",
        "fixed",
        "done",
        "status",
        "final_obs",
        "final_outputs",
        "final_fstate",
        "bearings",
    ],
)

#: The arrays a vector step hands to its caller, fresh for each step so that the caller copies
#: nothing: ``obs`` (N, d) float32 (after any reset), ``rewards`` (N,) float64, ``terminated`` and
#: ``truncated`` (N,) bool (of the ended episode for an env that SAME_STEP reset), ``outputs``
#: (N, N_OUTPUTS) and ``state`` (N, len(STATE_INFO_COLUMNS)) float64: the step's outputs and a
#: snapshot of the state columns of the info dict (:data:`STATE_INFO_COLUMNS`, a constant of the
#: compiled code, so the copy is unrolled). ``obs`` and ``outputs`` are
#: the batch's own ``a.obs`` and ``a.outputs`` for the step (the caller puts them into the
#: :data:`KernelArrays`, :meth:`shared_env.sim.state.KernelState.step_all`): every env's step or
#: reset writes its whole row of both, so the kernel writes them in place, on the thread that
#: stepped the env, and :func:`gather_env` fills in the rest. Arrays of length 0 ask for nothing
#: (:func:`no_returns`).
StepReturns = namedtuple(
    "StepReturns",
    ["obs", "rewards", "terminated", "truncated", "outputs", "state"],
)

#: Autoreset modes of :func:`batch_chunks`; NO_AUTORESET steps every env, ended or not (the
#: single env, whose caller resets it).
AUTORESET_NEXT_STEP = 0
AUTORESET_SAME_STEP = 1
NO_AUTORESET = 2

#: ``done[i]`` of an env whose SAME_STEP reset failed: its next step tries the reset again
#: (any nonzero ``done`` means that in NEXT_STEP mode).
PENDING_RESET = 2

#: Rows of the distance scratch: to each centre from the true pose and from the measured pose,
#: and the least distance to it along the step's arc.
D_TRUE = 0
D_MEASURED = 1
D_ARC = 2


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
def bearing_slot(k: int) -> int:
    """The observation index of bearing k: the target's (k = 0), then obstacle k - 1's."""
    return OBS_HEAD - 1 if k == 0 else OBS_HEAD + OBS_PER_OBSTACLE * (k - 1) + 1


@jit
def write_bearings(start: int, stop: int, a) -> None:
    """The bearings of the observation rows of envs [start, stop) from their atan2 arguments in
    ``a.bearings`` (:func:`write_observation`), the same float32 values as
    :func:`~shared_env.sim.bearing.atan2_float32` gives: the checked estimates of all the envs
    first, in one loop the compiler vectorises (:func:`~shared_env.sim.bearing.estimate_bearings`),
    then ``math.atan2`` where the check failed. Rows whose bearings are already written get them
    again, unchanged."""
    bearings = a.bearings
    for k in range(bearings.shape[1]):
        ys = bearings[0, k]
        xs = bearings[1, k]
        estimates = bearings[2, k]
        estimate_bearings(ys[start:stop], xs[start:stop], estimates[start:stop])
        slot = bearing_slot(k)
        for env in range(start, stop):
            i = np.uint64(env)  # an unsigned index needs no negative-index wraparound
            angle = estimates[i]
            a.obs[i, slot] = angle if angle == angle else math.atan2(ys[i], xs[i])


#: The observation lists the episode's obstacles nearest first; when it lists them all (at most
#: K_OBS, and at most ORDER_SLOTS of them), their order is kept between steps in
#: ``istate[i, I.OBS_ORDER]``, ORDER_BITS bits an obstacle (:func:`kept_order`).
ORDER_BITS = 8
ORDER_SLOTS = 8
ORDER_MASK = (1 << ORDER_BITS) - 1


@jit
def obstacle_clearance(i: int, j: int, a) -> float:
    """Clearance d - r_o of obstacle j from env i's true pose (distances in ``a.scratch``)."""
    return a.scratch[i, D_TRUE, j] - a.obstacles[i, j, OB_RO]


@jit
def write_kept_order(i: int, n: int, x: float, y: float, cos_t: float, sin_t: float, a) -> bool:
    """Write slots 0..n-1 of env i's observation in the order kept in
    ``istate[i, I.OBS_ORDER]`` and return whether it is the order the selection of
    :func:`write_observation` gives all n obstacles now: each index below n, each clearance
    below inf (NaN and +inf are never listed), and the (clearance, index) pairs strictly
    increasing, which also makes the n indices distinct. When it is not, the selection runs and
    writes every slot again. Obstacles move in and out of each other's order rarely, so this
    check usually replaces the selection, a loop of branches that depend on each env's geometry
    and the observation's costliest part (about 30 ns of an env-step at N = 1024 against about
    15 ns for the check and the slots); any value of the column, stale or never written, is
    either verified this way or rejected. Each slot is written as its obstacle is checked, so
    its clearance is read once."""
    packed = a.istate[i, I.OBS_ORDER]
    holds = True
    previous = -math.inf
    previous_j = -1
    for s in range(n):
        j = (packed >> (ORDER_BITS * s)) & ORDER_MASK
        inside = j < n
        j = j if inside else 0
        c = obstacle_clearance(i, j, a)
        write_obstacle_slot(i, s, j, c, x, y, cos_t, sin_t, a)
        after = (c > previous) | ((c == previous) & (j > previous_j))
        holds = holds & inside & (c < math.inf) & after
        previous = c
        previous_j = j
    return holds


@jit
def write_obstacle_slot(
    i: int, k: int, j: int, c: float, x: float, y: float, cos_t: float, sin_t: float, a
) -> None:
    """Observation slot k of env i for obstacle j (clearance c), or an absent obstacle
    (j = -1); its bearing's atan2 arguments go to ``a.bearings`` (:func:`write_bearings`)."""
    row = a.obs[i]
    base = OBS_HEAD + OBS_PER_OBSTACLE * k
    if j < 0:
        # atan2(0, 0) = 0: the bearing an absent obstacle reports
        row[base] = ABSENT_CLEARANCE
        a.bearings[0, k + 1, i] = 0.0
        a.bearings[1, k + 1, i] = 0.0
        row[base + 2] = 0.0
    else:
        ox = a.obstacles[i, j, OB_X] - x
        oy = a.obstacles[i, j, OB_Y] - y
        row[base] = min(OBS_LIMIT, c)
        a.bearings[0, k + 1, i] = cos_t * oy - sin_t * ox
        a.bearings[1, k + 1, i] = cos_t * ox + sin_t * oy
        row[base + 2] = a.obstacles[i, j, OB_RO]


@jit
def write_observation(i: int, a, defer_bearings: bool) -> None:
    """Observation row i from the true pose (:func:`write_observation_at`, with the distance to
    the target computed here)."""
    dx = a.fstate[i, S.TARGET_X] - a.fstate[i, S.X]
    dy = a.fstate[i, S.TARGET_Y] - a.fstate[i, S.Y]
    write_observation_at(i, a, defer_bearings, math.sqrt(dx * dx + dy * dy))


@jit
def write_observation_at(i: int, a, defer_bearings: bool, target_distance: float) -> None:
    """Observation row i from the true pose (see the index table of SharedControlEnv), given
    the distance to the target, ``sqrt(dx * dx + dy * dy)`` of the offset (dx, dy) from the
    true position to the target (:func:`advance` has it already).

    The K = ``P.K_OBS`` slots list the obstacles by clearance, nearest first, ties to the lower
    index, then absent obstacles; an obstacle whose clearance is NaN or +inf is not listed.
    When all n obstacles are listed (n <= K, n <= ORDER_SLOTS), the previous step's order is
    reused where :func:`write_kept_order` verifies it, else the selection runs and keeps its order.

    The bearings are float32 values, so they come from :func:`write_bearings`, which gives the
    same float32 as ``math.atan2`` in a fraction of its time. Their atan2 arguments are kept in
    ``a.bearings``; with ``defer_bearings`` the bearings are left to a later
    :func:`write_bearings` over a chunk of envs, else they are written at once."""
    fstate = a.fstate
    bearings = a.bearings
    x = fstate[i, S.X]
    y = fstate[i, S.Y]
    cos_t = fstate[i, S.COS]
    sin_t = fstate[i, S.SIN]
    row = a.obs[i]
    row[0] = min(OBS_LIMIT, max(-OBS_LIMIT, x))
    row[1] = min(OBS_LIMIT, max(-OBS_LIMIT, y))
    row[2] = cos_t
    row[3] = sin_t
    row[4] = fstate[i, S.V]
    dx = fstate[i, S.TARGET_X] - x
    dy = fstate[i, S.TARGET_Y] - y
    row[5] = min(OBS_LIMIT, target_distance)
    bearings[0, 0, i] = cos_t * dy - sin_t * dx
    bearings[1, 0, i] = cos_t * dx + sin_t * dy
    n = a.istate[i, I.N_OBSTACLES]
    k_obs = int(a.params[P.K_OBS])
    keeps = n <= k_obs and n <= ORDER_SLOTS
    if keeps and write_kept_order(i, n, x, y, cos_t, sin_t, a):
        for k in range(n, k_obs):
            write_obstacle_slot(i, k, -1, 0.0, x, y, cos_t, sin_t, a)
    else:
        # The selection: slot k takes the least (clearance, index) after slot k - 1's.
        packed = 0
        previous = -math.inf
        previous_j = -1
        for k in range(k_obs):
            chosen = -1
            chosen_c = math.inf
            for j in range(n):
                c = obstacle_clearance(i, j, a)
                after = c > previous or (c == previous and j > previous_j)
                if after and (c < chosen_c or (c == chosen_c and j < chosen)):
                    chosen = j
                    chosen_c = c
            write_obstacle_slot(i, k, chosen, chosen_c, x, y, cos_t, sin_t, a)
            if chosen >= 0:
                previous = chosen_c
                previous_j = chosen
                if keeps:  # then k < n <= ORDER_SLOTS
                    packed |= chosen << (ORDER_BITS * k)
        if keeps:
            a.istate[i, I.OBS_ORDER] = packed
    tail = OBS_HEAD + OBS_PER_OBSTACLE * k_obs
    row[tail] = min(OBS_LIMIT, max(-OBS_LIMIT, fstate[i, S.OMEGA]))
    row[tail + 1] = a.outputs[i, O.K_S]
    if not defer_bearings:
        write_bearings(i, i + 1, a)


@jit_entry
def rewrite_observations(a) -> None:
    """Every env's observation row again from its state (:func:`write_observation`).

    An observation is a function of the env's state (its pose, speed, rate and allocation, the
    distances in ``a.scratch`` and the order in ``istate[i, I.OBS_ORDER]``, which the rewrite
    leaves as it is), so this gives the rows the last step or reset wrote, bit for bit; the
    batch calls it when it takes its observation array back from a caller who may have written
    into it (:meth:`shared_env.sim.state.KernelState.reclaim`)."""
    n = a.obs.shape[0]
    for i in range(n):
        write_observation(i, a, True)
    write_bearings(0, n, a)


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
def sample_episode(i: int, a) -> int:
    """Draw episode i from its specification row with env i's generator; returns a STATUS_*.

    Order of draws: start (if not fixed: uniform in the workspace less the wall margin, inside
    M_s of the fixed obstacles, uniform heading), target (if not fixed: clear of the fixed
    obstacles' danger sets, at least SP.MIN_TARGET from the start), then the random obstacles
    (radius uniform, centre uniform; clear of the start's hysteresis and the target's danger
    distance and SP.GAP apart from the others). Radii are inflated by the robot radius.
    """
    s = a.spec[i]
    fixed = a.fixed
    obstacles = a.obstacles
    fstate = a.fstate
    rng = a.rng
    inflate = s[SP.INFLATE]
    wall = s[SP.WALL]
    x_lo = s[SP.XMIN] + wall
    x_hi = s[SP.XMAX] - wall
    y_lo = s[SP.YMIN] + wall
    y_hi = s[SP.YMAX] - wall
    n = int(s[SP.N_FIXED])
    for j in range(n):
        obstacles[i, j, OB_X] = fixed[i, j, OB_X]
        obstacles[i, j, OB_Y] = fixed[i, j, OB_Y]
        obstacles[i, j, OB_RO] = fixed[i, j, OB_RO] + inflate
        obstacles[i, j, OB_RD] = fixed[i, j, OB_RD] + inflate
        obstacles[i, j, OB_RH] = fixed[i, j, OB_RH] + inflate

    if s[SP.HAS_START] > 0.0:
        sx = s[SP.START_X]
        sy = s[SP.START_Y]
        sth = s[SP.START_THETA]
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

    if s[SP.HAS_TARGET] > 0.0:
        tx = s[SP.TARGET_X]
        ty = s[SP.TARGET_Y]
    else:
        found = False
        tx = ty = 0.0
        min_far = s[SP.MIN_TARGET]
        for _ in range(MAX_ATTEMPTS):
            tx = _uniform(rng, i, x_lo, x_hi)
            ty = _uniform(rng, i, y_lo, y_hi)
            far = (tx - sx) ** 2 + (ty - sy) ** 2 >= min_far * min_far
            if far and _clear_of(tx, ty, obstacles[i], n, OB_RD, 0.0):
                found = True
                break
        if not found:
            return STATUS_NO_TARGET

    for _k in range(int(s[SP.N_RANDOM])):
        placed = False
        for _ in range(MAX_ATTEMPTS):
            r_o = _uniform(rng, i, s[SP.R_MIN], s[SP.R_MAX])
            r_d = r_o + s[SP.DANGER_MARGIN]
            r_h = r_d + s[SP.HYSTERESIS_MARGIN]
            cx = _uniform(rng, i, x_lo + r_o, x_hi - r_o)
            cy = _uniform(rng, i, y_lo + r_o, y_hi - r_o)
            ok = (cx - sx) ** 2 + (cy - sy) ** 2 >= (r_h + inflate) ** 2
            ok = ok and (cx - tx) ** 2 + (cy - ty) ** 2 >= (r_d + inflate) ** 2
            if ok:
                for m in range(n):
                    gap = r_o + inflate + obstacles[i, m, OB_RO] + s[SP.GAP]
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
    a.istate[i, I.N_OBSTACLES] = n
    fstate[i, S.X] = sx
    fstate[i, S.Y] = sy
    fstate[i, S.THETA] = sth
    fstate[i, S.TARGET_X] = tx
    fstate[i, S.TARGET_Y] = ty
    fstate[i, S.XMIN] = s[SP.XMIN]
    fstate[i, S.XMAX] = s[SP.XMAX]
    fstate[i, S.YMIN] = s[SP.YMIN]
    fstate[i, S.YMAX] = s[SP.YMAX]
    return STATUS_OK


@jit
def reset_env(i: int, a) -> None:
    """Start episode i from the pose, target and obstacles already written to its rows."""
    fstate = a.fstate
    istate = a.istate
    obstacles = a.obstacles
    scratch = a.scratch
    params = a.params
    fstate[i, S.OMEGA] = 0.0
    fstate[i, S.V] = params[P.V]
    fstate[i, S.T] = 0.0
    fstate[i, S.GOAL_X] = math.nan
    fstate[i, S.GOAL_Y] = math.nan
    fstate[i, S.ENTRY_X] = math.nan
    fstate[i, S.ENTRY_Y] = math.nan
    fstate[i, S.MEAS_X] = fstate[i, S.X]
    fstate[i, S.MEAS_Y] = fstate[i, S.Y]
    fstate[i, S.MEAS_THETA] = fstate[i, S.THETA]
    fstate[i, S.COS] = math.cos(fstate[i, S.THETA])
    fstate[i, S.SIN] = math.sin(fstate[i, S.THETA])
    istate[i, I.ACTIVE] = -1
    istate[i, I.STEP] = 0
    istate[i, I.HIST_COUNT] = 0
    istate[i, I.HIST_HEAD] = 0
    istate[i, I.GOAL_EVENTS] = 0
    istate[i, I.FIELD_OBSTACLE] = -1
    x = fstate[i, S.X]
    y = fstate[i, S.Y]
    n = istate[i, I.N_OBSTACLES]
    fill_distances(x, y, obstacles[i], n, scratch[i, D_TRUE])
    clearance, center_distance = nearest_clearances(i, obstacles, n, scratch)
    target_distance = math.hypot(fstate[i, S.TARGET_X] - x, fstate[i, S.TARGET_Y] - y)
    fstate[i, S.PREV_TARGET_DIST] = target_distance
    fstate[i, S.PREV_CLEARANCE] = clearance
    out = a.outputs[i]
    for k in range(out.shape[0]):
        out[k] = 0.0
    out[O.ACTIVE] = -1.0
    out[O.CLEARANCE] = clearance
    out[O.ARC_CLEARANCE] = clearance
    out[O.ARC_CENTER_DISTANCE] = center_distance
    zone = ZONE_SAFE
    for j in range(n):
        d = scratch[i, D_TRUE, j]
        if d <= obstacles[i, j, OB_RD]:
            zone = ZONE_DANGER
        elif d < obstacles[i, j, OB_RH] and zone == ZONE_SAFE:
            zone = ZONE_HYSTERESIS
    out[O.ZONE] = zone
    out[O.V] = params[P.V]
    out[O.TARGET_DISTANCE] = target_distance
    out[O.FEASIBLE] = 1.0
    write_observation(i, a, False)


@jit_entry
def reset_episode(i: int, a) -> int:
    """Sample episode i and start it; returns a STATUS_* (the env is unchanged unless OK)."""
    status = sample_episode(i, a)
    if status == STATUS_OK:
        reset_env(i, a)
    return status


@jit
def measure(i: int, a) -> None:
    """Measured pose (true pose + Gaussian noise) and the position memory of Sec. 3.3."""
    fstate = a.fstate
    params = a.params
    rng = a.rng
    mx = fstate[i, S.X]
    my = fstate[i, S.Y]
    mth = fstate[i, S.THETA]
    if params[P.POS_STD] > 0.0:
        mx += params[P.POS_STD] * next_normal(rng, i)
        my += params[P.POS_STD] * next_normal(rng, i)
    if params[P.HEAD_STD] > 0.0:
        mth += params[P.HEAD_STD] * next_normal(rng, i)
    remember(i, mx, my, mth, a)


@jit
def remember(i: int, mx: float, my: float, mth: float, a) -> None:
    """Store the measured pose for the filter and push its position into the memory (Sec. 3.3)."""
    fstate = a.fstate
    istate = a.istate
    history = a.history
    fstate[i, S.MEAS_X] = mx
    fstate[i, S.MEAS_Y] = my
    fstate[i, S.MEAS_THETA] = mth
    size_m = history.shape[1]
    head = istate[i, I.HIST_HEAD]
    history[i, head, 0] = mx
    history[i, head, 1] = my
    history[i, head, 2] = fstate[i, S.T]
    istate[i, I.HIST_HEAD] = head + 1 if head + 1 < size_m else 0  # (head + 1) % m
    istate[i, I.HIST_COUNT] = min(istate[i, I.HIST_COUNT] + 1, size_m)


@jit
def filter_step(i: int, u_h: float, a) -> float:
    """The compiled filter's decision on the measured pose; returns omega (before limits).

    The filter's diagnostics are first reset to their defaults (:data:`FILTER_OUTPUT_COLUMNS`),
    so a filter's step writes only what it sets. Dispatch is one line per compiled filter.
    """
    out = a.outputs[i]
    for k in range(FILTER_OUTPUT_COLUMNS.shape[0]):
        out[FILTER_OUTPUT_COLUMNS[k]] = FILTER_OUTPUT_DEFAULTS[k]
    if a.params[P.POS_STD] > 0.0:
        distances = a.scratch[i, D_MEASURED]
        fill_distances(
            a.fstate[i, S.MEAS_X],
            a.fstate[i, S.MEAS_Y],
            a.obstacles[i],
            a.istate[i, I.N_OBSTACLES],
            distances,
        )
    else:
        distances = a.scratch[i, D_TRUE]
    code = int(a.params[P.FILTER])
    if code == harmonic.CODE:
        return harmonic.step(i, u_h, a, distances)
    if code == cbf.CODE:
        return cbf.step(i, u_h, a, distances)
    return none.step(i, u_h, a, distances)


@jit_entry
def filter_call(
    i: int, x: float, y: float, theta: float, v: float, t: float, u_h: float, a
) -> float:
    """A direct call of the compiled filter on a measured pose given by the caller
    (:meth:`shared_env.filters.compiled.CompiledFilter.__call__`): the speed and clock, the pose
    into the memory (Sec. 3.3), the true distances, then :func:`filter_step`. One compiled call,
    so a direct call pays numba's argument dispatch once instead of once per helper."""
    a.fstate[i, S.V] = v
    a.fstate[i, S.T] = t
    remember(i, x, y, theta, a)
    fill_distances(x, y, a.obstacles[i], a.istate[i, I.N_OBSTACLES], a.scratch[i, D_TRUE])
    return filter_step(i, u_h, a)


@jit
def advance(i: int, u_h: float, omega_command: float, a, defer_bearings: bool) -> None:
    """Limits, the exact arc (Eq. 1), outcome flags, reward terms and the next observation
    (its bearings left to :func:`write_bearings` with ``defer_bearings``).

    The clearance along the arc is computed exactly (:func:`arc_min_distance`) for every obstacle
    whose boundary lies within two step lengths of the arc's end points, which includes every
    possible collision; farther away the smaller end-point value is used. The exact distances
    are computed in a loop of their own (which takes the minima over the obstacles again), run
    only when some obstacle is that near: inlined into
    the loop over the obstacles, their code (four libm calls) made that loop three times slower
    even though it almost never ran. The env's rows are taken once, at the top: indexing the
    3-d arrays by (i, j) inside the loops over the obstacles cost 31 more instructions per
    env-step (``benchmarks/instruction_count.py``: 1,302 against 1,271 in the kernel).
    """
    fs = a.fstate[i]
    ist = a.istate[i]
    obstacles = a.obstacles[i]
    d_true = a.scratch[i, D_TRUE]
    d_arc = a.scratch[i, D_ARC]
    rng = a.rng
    params = a.params
    out = a.outputs[i]
    dt = params[P.DT]
    out[O.U_H] = u_h
    out[O.OMEGA_CMD] = omega_command
    omega = actuator_lag(
        fs[S.OMEGA], saturate(omega_command, params[P.OMEGA_MAX]), params[P.TAU], dt
    )
    v = params[P.V]
    if params[P.SPEED_STD] > 0.0:
        v = min(params[P.V_MAX], max(0.0, v + params[P.SPEED_STD] * next_normal(rng, i)))
    x0 = fs[S.X]
    y0 = fs[S.Y]
    theta0 = fs[S.THETA]
    x, y, theta, cos_t, sin_t = arc_step_rotated(x0, y0, theta0, fs[S.COS], fs[S.SIN], v, omega, dt)
    theta = wrap_angle(theta)
    n = ist[I.N_OBSTACLES]
    reach = 2.0 * v * dt
    arc_clearance = math.inf
    arc_center = math.inf
    clearance = math.inf
    near = False
    for j in range(n):
        r_o = obstacles[j, OB_RO]
        dx = x - obstacles[j, OB_X]
        dy = y - obstacles[j, OB_Y]
        d_end = math.sqrt(dx * dx + dy * dy)
        d_min = min(d_true[j], d_end)
        near = near | (d_min - r_o < reach)
        d_arc[j] = d_min
        d_true[j] = d_end
        clearance = min(clearance, d_end - r_o)
        arc_center = min(arc_center, d_min)
        arc_clearance = min(arc_clearance, d_min - r_o)
    if near:
        arc_center = math.inf
        arc_clearance = math.inf
        for j in range(n):
            if d_arc[j] - obstacles[j, OB_RO] < reach:
                d_arc[j] = arc_min_distance(
                    x0, y0, theta0, v, omega, dt, obstacles[j, OB_X], obstacles[j, OB_Y]
                )
            d_min = d_arc[j]
            arc_center = min(arc_center, d_min)
            arc_clearance = min(arc_clearance, d_min - obstacles[j, OB_RO])
    fs[S.X] = x
    fs[S.Y] = y
    fs[S.THETA] = theta
    fs[S.COS] = cos_t
    fs[S.SIN] = sin_t
    fs[S.OMEGA] = omega
    fs[S.V] = v
    t = fs[S.T] + dt
    fs[S.T] = t
    step = ist[I.STEP] + 1
    ist[I.STEP] = step

    tdx = fs[S.TARGET_X] - x
    tdy = fs[S.TARGET_Y] - y
    target_distance = math.sqrt(tdx * tdx + tdy * tdy)
    collision = arc_clearance < 0.0
    success = (not collision) and target_distance < params[P.TARGET_RADIUS]
    x_lo = min(x0, x)
    x_hi = max(x0, x)
    y_lo = min(y0, y)
    y_hi = max(y0, y)
    step_length = v * dt
    near_wall = (
        x_lo - fs[S.XMIN] < step_length
        or fs[S.XMAX] - x_hi < step_length
        or y_lo - fs[S.YMIN] < step_length
        or fs[S.YMAX] - y_hi < step_length
    )
    if near_wall:
        # The arc may bulge past a wall and come back within the step: check its extent.
        x_lo, x_hi, y_lo, y_hi = arc_extent(x0, y0, theta0, v, omega, dt)
    out_of_bounds = x_lo < fs[S.XMIN] or x_hi > fs[S.XMAX] or y_lo < fs[S.YMIN] or y_hi > fs[S.YMAX]
    invalid = not (
        math.isfinite(x) and math.isfinite(y) and math.isfinite(theta) and math.isfinite(omega)
    )
    terminated = (
        (collision and params[P.END_ON_COLLISION] != 0.0) or success or out_of_bounds or invalid
    )
    truncated = (not terminated) and step >= params[P.MAX_STEPS]

    out[O.OMEGA] = omega
    out[O.V] = v
    out[O.T] = t
    out[O.CLEARANCE] = clearance
    out[O.ARC_CLEARANCE] = arc_clearance
    out[O.ARC_CENTER_DISTANCE] = arc_center
    out[O.TARGET_DISTANCE] = target_distance
    out[O.COLLISION] = 1.0 if collision else 0.0
    out[O.SUCCESS] = 1.0 if success else 0.0
    out[O.IS_SUCCESS] = out[O.SUCCESS]
    out[O.COST] = 1.0 if collision or arc_clearance < params[P.COST_MARGIN] else 0.0
    out[O.OUT_OF_BOUNDS] = 1.0 if out_of_bounds else 0.0
    out[O.INVALID] = 1.0 if invalid else 0.0
    out[O.TERMINATED] = 1.0 if terminated else 0.0
    out[O.TRUNCATED] = 1.0 if truncated else 0.0

    r_progress = 0.0
    r_reach = 0.0
    r_collision = 0.0
    r_oob = 0.0
    r_closing = 0.0
    r_intervention = 0.0
    r_time = -params[P.W_TIME] * dt
    kind = int(params[P.REWARD])
    if kind == REWARD_OPERATOR:
        r_progress = params[P.W_PROGRESS] * (fs[S.PREV_TARGET_DIST] - target_distance)
        r_reach = params[P.W_REACH] if success else 0.0
        r_collision = -params[P.W_COLLISION] if collision else 0.0
        r_oob = -params[P.W_OOB] if out_of_bounds else 0.0
        r_intervention = -params[P.W_INTERVENTION] * (omega - u_h) ** 2 * dt
    elif kind == REWARD_ADVERSARY:
        previous = fs[S.PREV_CLEARANCE]
        if n > 0:
            r_closing = params[P.W_CLOSING] * (previous - clearance)
        r_collision = params[P.W_COLLISION] if collision else 0.0
        r_oob = -params[P.W_OOB] if out_of_bounds else 0.0
    else:
        r_time = 0.0
    out[O.R_PROGRESS] = r_progress
    out[O.R_REACH] = r_reach
    out[O.R_COLLISION] = r_collision
    out[O.R_OUT_OF_BOUNDS] = r_oob
    out[O.R_TIME] = r_time
    out[O.R_INTERVENTION] = r_intervention
    out[O.R_CLOSING] = r_closing
    out[O.REWARD] = r_progress + r_reach + r_collision + r_oob + r_time + r_intervention + r_closing
    fs[S.PREV_TARGET_DIST] = target_distance
    fs[S.PREV_CLEARANCE] = clearance
    write_observation_at(i, a, defer_bearings, target_distance)


@jit
def copy_row(destination, source) -> None:
    """destination[:] = source for 1-d rows, without a temporary."""
    for k in range(source.shape[0]):
        destination[k] = source[k]


@jit
def gather_env(i: int, mode: int, a, r) -> None:
    """Env i's rewards, flags and state snapshot in the :data:`StepReturns` ``r`` after its part
    of a batch step (nothing when ``r`` is empty): the reward and flags from the ended episode's
    rows for an env that SAME_STEP reset. Its observation and outputs are already in ``r``,
    written in place (``r.obs`` is ``a.obs`` and ``r.outputs`` is ``a.outputs``)."""
    if r.rewards.shape[0] == 0:
        return
    ended = mode == AUTORESET_SAME_STEP and a.done[i] != 0
    rows = a.final_outputs if ended else a.outputs
    r.rewards[i] = rows[i, O.REWARD]
    r.terminated[i] = rows[i, O.TERMINATED] != 0.0
    r.truncated[i] = rows[i, O.TRUNCATED] != 0.0
    for k in range(STATE_INFO_COLUMNS.shape[0]):
        r.state[i, k] = a.fstate[i, STATE_INFO_COLUMNS[k]]


@jit_entry
def gather_returns(mode: int, a, r) -> None:
    """Every env's rows of the step's returns ``r`` (:func:`gather_env`), after a batch step made
    env by env (a Python filter)."""
    for i in range(a.done.shape[0]):
        gather_env(i, mode, a, r)


#: Polls the stepping thread makes for the chunks still being stepped by the workers (about
#: 1.5 ms here), and then for each worker to leave Python (about 40 us); see await_workers.
STEPPED_POLLS = 200_000
PYTHON_POLLS = 5_000


@jit
def await_workers(signal, counters, n: int) -> None:
    """Poll, without the GIL, until all ``n`` envs of the step are stepped (``counters[-1]``) and
    every worker's flag ``signal[1:]`` says it is out of Python, each for a bounded number of
    polls.

    The stepping thread needs the GIL when it returns. A worker that came late to the step (it
    was still on its way from Python into the kernel when the last chunk was taken) holds the
    GIL for a few microseconds; a thread that asks for the GIL then sleeps on it, and waking it
    took 50-100 us on these virtual machines, against a step of 100-150 us at N = 1024 on two
    threads. Waiting here, compiled and polling, costs the few microseconds instead. The bounds
    keep a worker that the OS has descheduled from holding the step up for long: the caller
    then returns (and waits on the step's event if envs are still being stepped).
    """
    stepped = counters.shape[0] - 1
    for _ in range(STEPPED_POLLS):  # noqa: SIM110 - a loop numba compiles
        if fetch_add(counters, stepped, 0) >= n:
            break
    for worker in range(1, signal.shape[0]):
        for _ in range(PYTHON_POLLS):  # noqa: SIM110 - a loop numba compiles
            if fetch_add(signal, worker, 0) <= 0:
                break


#: Polls of the pool's generation counter a worker makes for the next step before it goes to
#: sleep on its semaphore (0.2-0.3 ms here): at the end of its batch_chunks call, once its
#: chunks are done, and, if that call had no chunk to do, in
#: :func:`shared_env.sim.threads.await_step`. Waking a sleeping thread took 50-100 us on these
#: virtual machines, a third of a step at N = 1024; the polls run compiled, without the GIL.
NEXT_STEP_POLLS = 40_000


@jit
def await_generation(signal, generation: int, polls: int) -> bool:
    """Poll, without the GIL, until the generation ``signal[0]`` exceeds ``generation`` (True)
    or ``polls`` reads have been made (False)."""
    for _ in range(polls):  # noqa: SIM110 - a loop numba compiles
        if fetch_add(signal, 0, 0) > generation:
            return True
    return False


@jit_entry
def batch_chunks(signal, counters, chunk: int, home: int, actions, mode: int, a, r) -> bool:
    """One control period of envs taken ``chunk`` at a time from shared counters, with autoreset.

    The N envs are split into R = ``counters.shape[0] - 1`` equal ranges; ``counters[r]`` is how
    many envs of range r have been taken and ``counters[R]`` how many envs have been stepped; all
    start at 0. The caller works through the ranges starting at its ``home`` range: in each it
    takes the next ``chunk`` envs with an atomic :func:`~shared_env.sim.jit.fetch_add` and steps
    them, until that range is exhausted, then moves to the next range. Called on one thread
    (R = 1) it steps the whole batch; called at once on several threads with different homes
    (they share ``counters``, :mod:`shared_env.sim.threads`) each thread steps its own range,
    so an env is stepped by the same thread step after step and its rows stay in that core's
    cache, and a thread that finishes early takes the chunks another has not yet reached. Each
    env is stepped exactly once, by whichever thread took it; every env's step reads and writes
    only its own rows, so the results do not depend on the threads.

    ``signal`` (int64, shape (T,) for a step on T threads, or (0,) for a call on its own): the
    thread pool's generation counter ``signal[0]`` and, for each worker thread (``home`` >= 1),
    ``signal[home]``, which is 1 while that thread runs Python code and 0 while it runs compiled
    code (:class:`shared_env.sim.threads.StepPool`). The caller (``home`` 0) adds 1 to the
    generation before anything else, so that the polling workers learn that the step has begun,
    and before it returns waits, without the GIL, until every env has been stepped and every
    worker is back in compiled code (:func:`await_workers`). A worker clears its flag for the
    call, and once no chunk is left polls the generation for up to NEXT_STEP_POLLS reads
    (:func:`await_generation`), so that it returns to Python when the next step has begun and
    the stepping thread has let go of the GIL, not while the stepping thread returns; it sets
    its flag again on return. Returns whether that next step began (False from home 0 and from
    a call on its own).

    ``mode`` AUTORESET_NEXT_STEP: envs whose ``done`` flag is set are reset instead of stepped
    (their action is ignored, reward 0, not terminated); one whose reset fails keeps its flag,
    so that the next step tries the reset again instead of stepping the ended episode.
    AUTORESET_SAME_STEP: envs that end within this step have their last observation, outputs and
    state copied to the ``final_*`` arrays and are reset at once; one whose reset fails gets
    ``done`` = PENDING_RESET, and the next step resets it as NEXT_STEP would, instead of
    stepping the ended episode. NO_AUTORESET: every env is
    stepped (the single env, N = 1). On return ``done[i]`` says whether env i ended this step,
    and ``status[i]`` is the STATUS_* of any reset made. ``r``: the :data:`StepReturns` to fill
    (empty for none).

    This is the one compiled copy of a control period (measure, filter, advance): the single env
    steps through it too (N = 1, NO_AUTORESET). The period is inlined into the loop over envs,
    so the :data:`KernelArrays` tuple (about 170 machine words, passed by value) is not pushed
    once per env-step to a call, which cost 16% of the step; and it is written out in the loop
    rather than in helper functions, because numba inlines a helper's whole call tree again at
    each level, and two more levels doubled the first compile (133-140 s of CPU against 71-73 s).
    """
    pooled = signal.shape[0] > 0
    generation = 0
    if pooled:
        if home == 0:
            fetch_add(signal, 0, 1)  # the step begins
        else:
            generation = fetch_add(signal, 0, 0)
            fetch_add(signal, home, -1)  # out of Python
    n = actions.shape[0]
    ranges = counters.shape[0] - 1
    for k in range(ranges):
        part = (home + k) % ranges
        low = part * n // ranges
        high = (part + 1) * n // ranges
        while True:
            start = low + fetch_add(counters, part, chunk)
            if start >= high:
                break
            stop = min(high, start + chunk)
            for env in range(start, stop):
                # Env i's control period with gymnasium's autoreset, then its returns. The
                # unsigned index spares every array access the negative-index wraparound;
                # reset_episode, a compiled call of its own, takes the signed env so that it
                # keeps its one signature, and write_bearings the signed range [env, env + 1).
                i = np.uint64(env)
                a.status[i] = STATUS_OK
                done = a.done[i]
                if done != 0 and (mode == AUTORESET_NEXT_STEP or done == PENDING_RESET):
                    a.status[i] = reset_episode(env, a)
                    a.done[i] = 0 if a.status[i] == STATUS_OK else done  # a failed one is retried
                else:
                    u_h = a.params[P.U_H] * min(1.0, max(-1.0, actions[i]))  # clipped action
                    measure(i, a)
                    omega = filter_step(i, u_h, a)
                    advance(i, u_h, omega, a, True)
                    ended = a.outputs[i, O.TERMINATED] != 0.0 or a.outputs[i, O.TRUNCATED] != 0.0
                    a.done[i] = 1 if ended else 0
                    if ended and mode == AUTORESET_SAME_STEP:
                        write_bearings(env, env + 1, a)
                        copy_row(a.final_obs[i], a.obs[i])
                        copy_row(a.final_outputs[i], a.outputs[i])
                        copy_row(a.final_fstate[i], a.fstate[i])
                        a.status[i] = reset_episode(env, a)
                        if a.status[i] != STATUS_OK:
                            a.done[i] = PENDING_RESET
                gather_env(i, mode, a, r)
            write_bearings(start, stop, a)
            fetch_add(counters, ranges, stop - start)
    begun = False
    if pooled:
        if home == 0:
            await_workers(signal, counters, n)
        else:
            begun = await_generation(signal, generation, NEXT_STEP_POLLS)
            fetch_add(signal, home, 1)  # back to Python
    return begun


@jit_entry
def gather_same_step(a, obs, rewards, terminated, truncated, dones) -> int:
    """After a SAME_STEP batch: each env's observation (after any reset), and the reward and
    flags of the step it made (its ended episode's for the envs that ended), into the given
    arrays (N, d) float32, (N,) float32 and three (N,) bool (``dones``: terminated or
    truncated); returns the number of envs that ended. One compiled pass instead of a NumPy
    call per array, for callers that step small batches often (the SB3 adapter)."""
    ended = 0
    for i in range(a.done.shape[0]):
        done = a.done[i] != 0
        rows = a.final_outputs if done else a.outputs
        rewards[i] = rows[i, O.REWARD]
        terminated[i] = rows[i, O.TERMINATED] != 0.0
        truncated[i] = rows[i, O.TRUNCATED] != 0.0
        dones[i] = done
        ended += 1 if done else 0
        copy_row(obs[i], a.obs[i])
    return ended


def allocate(n_envs: int, n_obstacles: int, history_length: int, k_obs: int) -> KernelArrays:
    """Preallocated arrays for ``n_envs`` environments with up to ``n_obstacles`` each."""
    n_obstacles = max(n_obstacles, 1)
    obs = np.zeros((n_envs, observation_size(k_obs)), dtype=np.float32)
    outputs = np.zeros((n_envs, N_OUTPUTS))
    fstate = np.zeros((n_envs, N_FSTATE))
    istate = np.zeros((n_envs, N_ISTATE), dtype=np.int64)
    istate[:, I.FIELD_OBSTACLE] = -1
    return KernelArrays(
        params=np.zeros(N_PARAMS),
        fstate=fstate,
        istate=istate,
        obstacles=np.zeros((n_envs, n_obstacles, OB_COLUMNS)),
        history=np.zeros((n_envs, history_length, 3)),
        scratch=np.zeros((n_envs, 3, n_obstacles)),
        work=np.zeros((n_envs, 2, MAX_DEGREE + 1, MAX_DEGREE + 2)),
        rng=np.zeros(n_envs, dtype=np.uint64),
        outputs=outputs,
        obs=obs,
        spec=np.zeros((n_envs, N_SPEC)),
        fixed=np.zeros((n_envs, n_obstacles, OB_COLUMNS)),
        done=np.zeros(n_envs, dtype=np.uint8),
        status=np.zeros(n_envs, dtype=np.int64),
        final_obs=np.zeros_like(obs),
        final_outputs=np.zeros_like(outputs),
        final_fstate=np.zeros_like(fstate),
        bearings=np.zeros((3, k_obs + 1, n_envs)),
    )


def new_returns(n_envs: int, obs_size: int) -> StepReturns:
    """Fresh (uninitialised) :data:`StepReturns` for one step of ``n_envs`` envs."""
    # Positional: the keywords took 1-3 us more, once per step.
    return StepReturns(
        np.empty((n_envs, obs_size), dtype=np.float32),  # obs
        np.empty(n_envs),  # rewards
        np.empty(n_envs, dtype=bool),  # terminated
        np.empty(n_envs, dtype=bool),  # truncated
        np.empty((n_envs, N_OUTPUTS)),  # outputs
        np.empty((n_envs, STATE_INFO_COLUMNS.shape[0])),  # state
    )


def no_returns(obs_size: int) -> StepReturns:
    """:data:`StepReturns` of length 0: a batch step that hands nothing back."""
    return new_returns(0, obs_size)
