"""The kernel's data, declared once: parameters, state, step outputs, episode specs, observation.

The compiled kernel keeps every per-env quantity in preallocated float/int arrays whose columns
are the slots declared here. Each table below is the single place where a quantity is named;
everything else is derived from it:

* the slot enums (:data:`P`, :data:`S`, :data:`I`, :data:`O`, :data:`SP`) that the kernel
  indexes with (``params[P.DT]``, ``outputs[i, O.K_S]``); numba compiles enum members to
  constants;
* :func:`make_params`, which reads each parameter from its configuration path;
* the info dict of the env and the vector env (:data:`INFO_OUTPUTS`, :data:`REWARD_OUTPUTS`),
  the keys a rollout records (:data:`RECORDED_KEYS`), the diagnostics a filter reports
  (:data:`FILTER_OUTPUTS`, and :class:`shared_env.filters.base.FilterStep` built from them);
* the observation's named slices (:class:`ObservationSpec`) that agents and the renderer use.

Adding a configuration value the kernel reads is one :class:`Param` row; adding a step
diagnostic is one :class:`Output` row (plus the kernel line that writes it).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np

from shared_env.model.allocation import ZONE_NAMES


@dataclass(frozen=True)
class Param:
    """One kernel parameter (shared by all envs of a batch).

    Attributes:
        slot: the enum member's name.
        source: the dotted :class:`~shared_env.config.EnvConfig` path it is read from, or None
            for a value written by the filter (its code and its own parameter block).
        doc: what it holds.
    """

    slot: str
    source: str | None
    doc: str


#: Number of parameter slots each compiled filter may use for its own settings
#: (``P.FILTER_0`` onward; see :func:`filter_param`).
FILTER_PARAM_SLOTS = 8

#: Every parameter of the kernel.
PARAMETERS: tuple[Param, ...] = (
    Param("DT", "dt", "control period (s)"),
    Param("U_H", "U_h", "bound on the operator's rate (rad/s); u_h = U_h a"),
    Param("V", "robot.v", "forward speed (m/s)"),
    Param("V_MAX", "robot.speed_bound", "speed bound of the theory (m/s, Eq. 28)"),
    Param("SPEED_STD", "robot.speed_noise", "per-step speed perturbation (m/s)"),
    Param("OMEGA_MAX", "robot.omega_max", "rate limit (rad/s)"),
    Param("TAU", "robot.actuator_tau", "first-order actuator lag (s)"),
    Param("POS_STD", "robot.position_noise", "position measurement noise (m)"),
    Param("HEAD_STD", "robot.heading_noise", "heading measurement noise (rad)"),
    Param("K_A1", "controller.k_a1", "gain of Eq. (12)"),
    Param("K_A2", "controller.k_a2", "robust gain of Eq. (12)"),
    Param("ALPHA", "controller.alpha", "exponent of Eq. (12)"),
    Param("BETA", "controller.beta", "Eq. (15)"),
    Param("GAMMA", "controller.gamma", "Eq. (16)"),
    Param("EPS", "controller.eps", "Eq. (15), (16)"),
    Param("DEGREE", "controller.goal_degree", "goal-point polynomial degree (Sec. 3.3)"),
    Param("HORIZON", "controller.goal_horizon", "goal-point look-ahead (s, Sec. 3.3)"),
    Param("SINGULAR_OFFSET", "controller.singular_offset", "singular-line heading offset (rad)"),
    Param("BAND", "controller.singular_band", "half-width of the singular-line band (m)"),
    Param("STEP_GUARD", "controller.step_guard", "1: the discrete-time step guard is on"),
    Param("GOAL_CLEARANCE", "controller.goal_clearance", "goal point outside every M_h (m)"),
    Param("TARGET_RADIUS", "target_radius", "the operator's target counts as reached (m)"),
    Param("MAX_STEPS", "max_steps", "truncation"),
    Param("END_ON_COLLISION", "terminate_on_collision", "1: a collision ends the episode"),
    Param("COST_MARGIN", "cost_margin", "cost 1 below this clearance along the arc (m)"),
    Param("K_OBS", "obstacles_observed", "K nearest obstacles in the observation"),
    Param("REWARD", "reward.kind", "reward kind (REWARD_* code)"),
    Param("W_PROGRESS", "reward.progress", "reward weight"),
    Param("W_REACH", "reward.reach", "reward weight"),
    Param("W_COLLISION", "reward.collision", "reward weight"),
    Param("W_OOB", "reward.out_of_bounds", "reward weight"),
    Param("W_TIME", "reward.time", "reward weight"),
    Param("W_INTERVENTION", "reward.intervention", "reward weight"),
    Param("W_CLOSING", "reward.closing", "reward weight"),
    Param("FILTER", None, "code of the compiled filter (FILTER_EXTERNAL: a Python filter)"),
    *(
        Param(f"FILTER_{k}", None, "a setting of the compiled filter")
        for k in range(FILTER_PARAM_SLOTS)
    ),
)

#: Reward kinds (``P.REWARD``); CUSTOM leaves the reward to Python.
REWARD_KINDS = {"operator": 0, "adversary": 1, "custom": 2}
REWARD_OPERATOR = REWARD_KINDS["operator"]
REWARD_ADVERSARY = REWARD_KINDS["adversary"]
REWARD_CUSTOM = REWARD_KINDS["custom"]

#: ``P.FILTER`` of a Python filter: the kernel's filter step is skipped.
FILTER_EXTERNAL = -1


@dataclass(frozen=True)
class Slot:
    """One column of a per-env state array or of the episode specification."""

    slot: str
    doc: str


#: Float state of each env.
FLOAT_STATE: tuple[Slot, ...] = (
    Slot("X", "true position x (m)"),
    Slot("Y", "true position y (m)"),
    Slot("THETA", "true heading (rad)"),
    Slot("OMEGA", "rate applied over the last step (rad/s)"),
    Slot("V", "speed over the last step (m/s)"),
    Slot("T", "time (s)"),
    Slot("GOAL_X", "goal point x of the active field (NaN before the first)"),
    Slot("GOAL_Y", "goal point y"),
    Slot("ENTRY_X", "where the goal point was generated, x"),
    Slot("ENTRY_Y", "where the goal point was generated, y"),
    Slot("TARGET_X", "the operator's target x"),
    Slot("TARGET_Y", "the operator's target y"),
    Slot("XMIN", "workspace bound"),
    Slot("XMAX", "workspace bound"),
    Slot("YMIN", "workspace bound"),
    Slot("YMAX", "workspace bound"),
    Slot("PREV_TARGET_DIST", "target distance after the last step (reward)"),
    Slot("PREV_CLEARANCE", "clearance after the last step (reward)"),
    Slot("MEAS_X", "measured x (what the filter sees)"),
    Slot("MEAS_Y", "measured y"),
    Slot("MEAS_THETA", "measured heading"),
    Slot("COS", "cos(theta) of the true heading"),
    Slot("SIN", "sin(theta) of the true heading"),
    Slot("FIELD_GOAL_X", "goal point the FIELD_* values were computed for, x"),
    Slot("FIELD_GOAL_Y", "goal point the FIELD_* values were computed for, y"),
    Slot("FIELD_CHARGE", "charge q of the active obstacle for that goal (Eq. 4)"),
    Slot("FIELD_UX", "unit vector from that goal to the active obstacle's centre, x"),
    Slot("FIELD_UY", "unit vector from that goal to the active obstacle's centre, y"),
)

#: Integer state of each env.
INT_STATE: tuple[Slot, ...] = (
    Slot("ACTIVE", "obstacle whose field is on, -1 if none (Sec. 3.4)"),
    Slot("STEP", "steps taken in the episode"),
    Slot("HIST_COUNT", "positions in the goal-point memory"),
    Slot("HIST_HEAD", "next write position of the memory ring"),
    Slot("N_OBSTACLES", "obstacles of the episode"),
    Slot("GOAL_EVENTS", "goal points generated in the episode"),
    Slot("ESCAPE_SIDE", "side (+1 left, -1 right, 0 none) latched in the singular-line band"),
    Slot(
        "OBS_ORDER",
        "the observation's obstacle order last written, packed (kernel.write_kept_order)",
    ),
    Slot("FIELD_OBSTACLE", "obstacle the FIELD_* values were computed for, -1 if none"),
)

#: Episode specification of each env (written by :meth:`shared_env.scenarios.Scenario.write_spec`).
SPEC: tuple[Slot, ...] = (
    Slot("XMIN", "workspace bound"),
    Slot("XMAX", "workspace bound"),
    Slot("YMIN", "workspace bound"),
    Slot("YMAX", "workspace bound"),
    Slot("WALL", "margin kept from the walls when sampling"),
    Slot("MIN_TARGET", "least start-target distance when sampling"),
    Slot("HAS_START", "1 if the start is fixed"),
    Slot("START_X", "fixed start x"),
    Slot("START_Y", "fixed start y"),
    Slot("START_THETA", "fixed start heading"),
    Slot("HAS_TARGET", "1 if the target is fixed"),
    Slot("TARGET_X", "fixed target x"),
    Slot("TARGET_Y", "fixed target y"),
    Slot("N_FIXED", "fixed obstacles"),
    Slot("N_RANDOM", "random obstacles drawn per episode"),
    Slot("R_MIN", "least random radius"),
    Slot("R_MAX", "largest random radius"),
    Slot("DANGER_MARGIN", "r_d - r_o of random obstacles"),
    Slot("HYSTERESIS_MARGIN", "r_h - r_d of random obstacles"),
    Slot("INFLATE", "robot radius added to every radius"),
    Slot("GAP", "least gap between random obstacles"),
)


#: Outcome of sampling an episode (the kernel's ``sample_episode``).
STATUS_OK = 0
STATUS_NO_START = 1
STATUS_NO_TARGET = 2
STATUS_NO_OBSTACLE = 3
STATUS_START_INSIDE = 4
#: Rejection-sampling attempts per sampled quantity.
MAX_ATTEMPTS = 2000


@dataclass(frozen=True)
class Output:
    """One per-step output of the kernel (float64; flags are 0/1).

    Attributes:
        slot: the enum member's name.
        info: the info key it is reported under (None: not a plain info key).
        kind: "float", "flag" (bool), "zone" (a ZONE_NAMES code), "index" (int) or "reward"
            (a term of ``info["reward_terms"]``).
        filter: a diagnostic the filter writes; the kernel sets it to ``default`` before the
            filter's step, so a filter writes only what it sets.
        step_field: a field of :class:`~shared_env.filters.base.FilterStep` (what a Python
            filter reports); a filter diagnostic that is not one is left at its default.
        recorded: recorded at every step by :func:`shared_env.analysis.rollout.run_episode`.
        default: the value a filter leaves unset (and the value at reset).
        doc: what it holds.
    """

    slot: str
    info: str | None
    kind: str
    doc: str
    filter: bool = False
    step_field: bool = False
    recorded: bool = False
    default: float = 0.0


#: Every per-step output, in the order a rollout records them.
OUTPUTS: tuple[Output, ...] = (
    Output("T", "t", "float", "time after the step (s)", recorded=True),
    Output("U_H", "u_h", "float", "the operator's rate (rad/s)", recorded=True),
    Output(
        "U_A",
        "u_a",
        "float",
        "the autonomy's rate (Eq. 12; 0 where it has no authority)",
        filter=True,
        step_field=True,
        recorded=True,
    ),
    Output("OMEGA_CMD", "omega_command", "float", "rate before limits (rad/s)", recorded=True),
    Output("OMEGA", "omega", "float", "rate applied (rad/s)", recorded=True),
    Output(
        "K_S",
        "k_s",
        "float",
        "the autonomy's share of authority (Eq. 2)",
        filter=True,
        step_field=True,
        recorded=True,
    ),
    Output(
        "ZONE",
        "zone",
        "zone",
        "set of the pose the filter decided at: safe, hysteresis, danger",
        filter=True,
        step_field=True,
        recorded=True,
    ),
    Output(
        "ACTIVE",
        "active_obstacle",
        "index",
        "obstacle the filter acts on, -1 if none",
        filter=True,
        step_field=True,
        recorded=True,
        default=-1.0,
    ),
    Output(
        "THETA_D",
        "theta_d",
        "float",
        "desired heading of the field (Eq. 4; 0 when none is on)",
        filter=True,
        step_field=True,
        recorded=True,
    ),
    Output(
        "THETA_TILDE",
        "theta_tilde",
        "float",
        "heading error theta - theta_d (Eq. 6; 0 when no field is on)",
        filter=True,
        step_field=True,
        recorded=True,
    ),
    Output(
        "ADVERSARIAL",
        "adversarial",
        "flag",
        "sgn(u_h) == sgn(theta_tilde) != 0",
        filter=True,
        step_field=True,
        recorded=True,
    ),
    Output("CLEARANCE", "clearance", "float", "min over obstacles of d - r_o (m)", recorded=True),
    Output(
        "ARC_CLEARANCE",
        "step_clearance",
        "float",
        "least clearance along the step's arc (m)",
        recorded=True,
    ),
    Output(
        "ARC_CENTER_DISTANCE",
        "step_center_distance",
        "float",
        "least centre distance along the step's arc (m; R_m of Eq. 29)",
        recorded=True,
    ),
    Output("TARGET_DISTANCE", "target_distance", "float", "to the target (m)", recorded=True),
    Output(
        "SINGULAR_OFFSET",
        "singular_offset",
        "float",
        "heading offset added to theta_d in the singular-line band (rad)",
        filter=True,
        recorded=True,
    ),
    Output(
        "GUARD",
        "step_guard",
        "flag",
        "the step guard replaced the command (its arc was not admissible)",
        filter=True,
        recorded=True,
    ),
    Output(
        "GOAL_SWITCHED",
        "goal_switched",
        "flag",
        "a goal point was generated this step (Sec. 3.3)",
        filter=True,
        recorded=True,
    ),
    Output(
        "FEASIBLE",
        "feasible",
        "flag",
        "the filter met its own constraints",
        filter=True,
        step_field=True,
        recorded=True,
        default=1.0,
    ),
    Output(
        "FALLBACK",
        "fallback",
        "flag",
        "the rate came from the filter's fallback rule",
        filter=True,
        step_field=True,
        recorded=True,
    ),
    Output("V", "v", "float", "speed over the step (m/s)"),
    Output("COLLISION", "collision", "flag", "d < r_o somewhere along the arc"),
    Output("SUCCESS", "success", "flag", "the target was reached"),
    Output(
        "OUT_OF_BOUNDS",
        "out_of_bounds",
        "flag",
        "the robot left the workspace somewhere along the step's arc",
    ),
    Output(
        "INVALID",
        "invalid_state",
        "flag",
        "the state became non-finite (NaN or inf); the episode ends",
    ),
    Output("IS_SUCCESS", "is_success", "flag", "success, under the key SB3 and rl-zoo3 log"),
    Output(
        "COST",
        "cost",
        "float",
        "safety cost (Safety-Gymnasium): 1 when the arc's clearance < cost_margin or a collision",
    ),
    Output("TERMINATED", None, "flag", "the episode ended (collision, success, out of bounds)"),
    Output("TRUNCATED", None, "flag", "the step limit was reached"),
    Output("REWARD", None, "float", "the step's reward (sum of the terms)"),
    Output("R_PROGRESS", "progress", "reward", "progress toward the target"),
    Output("R_REACH", "reach", "reward", "reach bonus"),
    Output("R_COLLISION", "collision", "reward", "collision penalty (adversary: bonus)"),
    Output("R_OUT_OF_BOUNDS", "out_of_bounds", "reward", "out-of-bounds penalty"),
    Output("R_TIME", "time", "reward", "time cost"),
    Output("R_INTERVENTION", "intervention", "reward", "w (omega - u_h)^2 dt"),
    Output("R_CLOSING", "closing", "reward", "adversary: reduction of the clearance"),
)


def _enum(name: str, rows: tuple[Any, ...]) -> type[IntEnum]:
    return IntEnum(name, [(row.slot, k) for k, row in enumerate(rows)])


#: Slot enums: the column of each quantity in its array.
P = _enum("P", PARAMETERS)
S = _enum("S", FLOAT_STATE)
I = _enum("I", INT_STATE)  # noqa: E741 - the integer-state table
O = _enum("O", OUTPUTS)  # noqa: E741 - the outputs table
SP = _enum("SP", SPEC)
N_PARAMS = len(PARAMETERS)
N_FSTATE = len(FLOAT_STATE)
N_ISTATE = len(INT_STATE)
N_OUTPUTS = len(OUTPUTS)
N_SPEC = len(SPEC)

#: Info keys by kind, each with its output column.
INFO_OUTPUTS: dict[str, tuple[int, str]] = {
    o.info: (int(O[o.slot]), o.kind) for o in OUTPUTS if o.info is not None and o.kind != "reward"
}
REWARD_OUTPUTS: dict[str, int] = {o.info: int(O[o.slot]) for o in OUTPUTS if o.kind == "reward"}
#: Info keys recorded at every step of a rollout, in order.
RECORDED_KEYS: tuple[str, ...] = tuple(o.info for o in OUTPUTS if o.recorded)
#: The filter's diagnostics: output column, info key, kind, default.
FILTER_OUTPUTS: tuple[Output, ...] = tuple(o for o in OUTPUTS if o.filter)
#: Columns and defaults of the filter's diagnostics, as arrays the kernel resets from.
FILTER_OUTPUT_COLUMNS = np.array([int(O[o.slot]) for o in FILTER_OUTPUTS], dtype=np.int64)
FILTER_OUTPUT_DEFAULTS = np.array([o.default for o in FILTER_OUTPUTS], dtype=np.float64)
#: Info entries read from the float state: key -> columns.
STATE_INFO: dict[str, tuple[int, ...]] = {
    "pose": (int(S.X), int(S.Y), int(S.THETA)),
    "goal_point": (int(S.GOAL_X), int(S.GOAL_Y)),
}
#: Every state column of STATE_INFO in order (pose, then goal point): the info's snapshot.
STATE_INFO_COLUMNS = np.array([col for cols in STATE_INFO.values() for col in cols], dtype=np.int64)


def filter_param(k: int) -> int:
    """Column of the k-th setting of a compiled filter's own parameter block."""
    if not 0 <= k < FILTER_PARAM_SLOTS:
        raise ValueError(f"filter parameter {k} is invalid: 0 <= k < {FILTER_PARAM_SLOTS}")
    return int(P.FILTER_0) + k


def _config_value(config: Any, path: str) -> Any:
    value = config
    for part in path.split("."):
        value = getattr(value, part)
    return value


def make_params(config: Any, compiled_filter: Any = None) -> np.ndarray:
    """The kernel parameter vector for an :class:`~shared_env.config.EnvConfig` and a filter.

    Every :class:`Param` with a ``source`` is read from the configuration;
    ``compiled_filter.write_params(p)`` then writes the filter's code and settings.
    ``compiled_filter=None`` marks a Python filter (``FILTER_EXTERNAL``).
    """
    p = np.zeros(N_PARAMS)
    for k, param in enumerate(PARAMETERS):
        if param.source is None:
            continue
        value = _config_value(config, param.source)
        p[k] = REWARD_KINDS[value] if param.slot == "REWARD" else value
    p[P.FILTER] = FILTER_EXTERNAL
    if compiled_filter is not None:
        compiled_filter.write_params(p)
    return p


_ZONE_ARRAY = np.array(ZONE_NAMES)


#: Output kinds read as scalars by :func:`read_outputs`, in the order it reads them.
SCALAR_KINDS = ("float", "flag", "zone", "index")


def outputs_by_kind(entries: Any) -> dict[str, tuple[tuple[str, int], ...]]:
    """``(name, column, kind)`` entries grouped for :func:`read_outputs`: kind -> (name, column)."""
    entries = tuple(entries)
    return {
        kind: tuple((name, int(col)) for name, col, entry_kind in entries if entry_kind == kind)
        for kind in SCALAR_KINDS
    }


def read_outputs(row: list[float], by_kind: dict[str, tuple[tuple[str, int], ...]]) -> dict:
    """One output row (as a list) read into a dict of Python scalars, each entry as the info
    reports its kind (a float, a flag as bool, a zone code as its name, an index as int): the
    scalar counterpart of :func:`output_column`, for the per-step paths."""
    values: dict[str, Any] = {name: row[col] for name, col in by_kind["float"]}
    for name, col in by_kind["flag"]:
        values[name] = row[col] != 0.0
    for name, col in by_kind["zone"]:
        values[name] = ZONE_NAMES[int(row[col])]
    for name, col in by_kind["index"]:
        values[name] = int(row[col])
    return values


def scalar_output(kind: str, value: float) -> Any:
    """One output value (a float of an output row) as the info reports its kind: the entry by
    entry counterpart of :func:`read_outputs` (a float as is, a flag as bool, a zone code as its
    name, an index as int)."""
    if kind == "flag":
        return value != 0.0
    if kind == "zone":
        return ZONE_NAMES[int(value)]
    if kind == "index":
        return int(value)
    return value


def output_column(kind: str, values: np.ndarray) -> np.ndarray:
    """Values of an output column (an array, any shape) as the info reports them: a float
    column as a new float64 array, a flag as bool, a zone code as its name, an index as int64."""
    if kind == "flag":
        return values != 0.0
    if kind == "zone":
        return _ZONE_ARRAY[values.astype(np.int64)]
    if kind == "index":
        return values.astype(np.int64)
    return np.array(values, dtype=np.float64)


# --- observation ------------------------------------------------------------------------------
#: Clearance reported for an absent obstacle slot (no obstacle within this many metres).
ABSENT_CLEARANCE = 100.0
#: Bound of the observation's otherwise unbounded entries (positions, distances, omega).
OBS_LIMIT = 1.0e4


@dataclass(frozen=True)
class ObsField:
    """One named entry of the observation (per obstacle: one entry of each triple)."""

    name: str
    low: float
    high: float
    unit: str
    doc: str


#: The fixed entries before the obstacle triples.
OBS_HEAD_FIELDS: tuple[ObsField, ...] = (
    ObsField("x", -OBS_LIMIT, OBS_LIMIT, "m", "x (world frame)"),
    ObsField("y", -OBS_LIMIT, OBS_LIMIT, "m", "y (world frame)"),
    ObsField("cos_theta", -1.0, 1.0, "", "cos(theta)"),
    ObsField("sin_theta", -1.0, 1.0, "", "sin(theta)"),
    ObsField("v", 0.0, OBS_LIMIT, "m/s", "forward speed v"),
    ObsField("target_distance", 0.0, OBS_LIMIT, "m", "distance to the operator's target"),
    ObsField(
        "target_bearing", -math.pi, math.pi, "rad", "bearing of the target in the robot frame"
    ),
)
#: The triple of each of the K nearest obstacles, ordered by clearance.
OBS_OBSTACLE_FIELDS: tuple[ObsField, ...] = (
    ObsField("obstacle_clearance", -OBS_LIMIT, OBS_LIMIT, "m", "clearance d - r_o"),
    ObsField("obstacle_bearing", -math.pi, math.pi, "rad", "bearing of its centre"),
    ObsField("obstacle_radius", 0.0, OBS_LIMIT, "m", "its radius r_o (robot radius included)"),
)
#: The entries after the obstacle triples.
OBS_TAIL_FIELDS: tuple[ObsField, ...] = (
    ObsField("omega", -OBS_LIMIT, OBS_LIMIT, "rad/s", "omega applied over the last step"),
    ObsField("k_s", 0.0, 1.0, "", "k_s of the last step"),
)
OBS_HEAD = len(OBS_HEAD_FIELDS)
OBS_PER_OBSTACLE = len(OBS_OBSTACLE_FIELDS)
OBS_TAIL = len(OBS_TAIL_FIELDS)


def observation_size(k_obstacles: int) -> int:
    """Length of the observation vector for K reported obstacles."""
    return OBS_HEAD + OBS_PER_OBSTACLE * k_obstacles + OBS_TAIL


class ObservationSpec:
    """Named slices of the observation for K reported obstacles.

    Each head and tail field is an int index (``spec.target_bearing``); each obstacle field is a
    slice over the K triples (``obs[..., spec.obstacle_clearance]`` has shape (..., K)).

    >>> spec = ObservationSpec(3)
    >>> spec.size, spec.target_bearing, spec.obstacle_clearance, spec.k_s
    (18, 6, slice(7, 16, 3), 17)
    """

    def __init__(self, k_obstacles: int) -> None:
        self.k_obstacles = int(k_obstacles)
        self.size = observation_size(self.k_obstacles)
        for index, field in enumerate(OBS_HEAD_FIELDS):
            setattr(self, field.name, index)
        end = OBS_HEAD + OBS_PER_OBSTACLE * self.k_obstacles
        for offset, field in enumerate(OBS_OBSTACLE_FIELDS):
            setattr(self, field.name, slice(OBS_HEAD + offset, end, OBS_PER_OBSTACLE))
        for offset, field in enumerate(OBS_TAIL_FIELDS):
            setattr(self, field.name, end + offset)

    @classmethod
    def of(cls, obs: np.ndarray) -> ObservationSpec:
        """The spec of an observation (d,) or a batch (N, d), from its length (one shared
        instance per class and length: operators ask for it several times per step)."""
        return cls._of_size(np.shape(obs)[-1])

    @classmethod
    @functools.cache
    def _of_size(cls, size: int) -> ObservationSpec:
        k, rest = divmod(size - OBS_HEAD - OBS_TAIL, OBS_PER_OBSTACLE)
        if k < 0 or rest:
            raise ValueError(f"observation length {size} is invalid for SharedControl-v1")
        return cls(k)

    def obstacle(self, k: int) -> int:
        """Index of the k-th obstacle triple's first entry (its clearance), k from 0 (the
        nearest); ValueError, naming ``obstacles_observed``, when the observation has no k-th
        triple."""
        if not 0 <= k < self.k_obstacles:
            raise ValueError(
                f"obstacles_observed={self.k_obstacles} is too few: obstacle {k + 1} (counting "
                f"from the nearest) is read, so the env needs obstacles_observed >= {k + 1}"
            )
        return OBS_HEAD + OBS_PER_OBSTACLE * k

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Low and high of the observation Box."""
        fields = (
            list(OBS_HEAD_FIELDS)
            + list(OBS_OBSTACLE_FIELDS) * self.k_obstacles
            + list(OBS_TAIL_FIELDS)
        )
        low = np.array([f.low for f in fields], dtype=np.float32)
        high = np.array([f.high for f in fields], dtype=np.float32)
        return low, high

    def names(self) -> list[str]:
        """One name per entry (``obstacle_clearance[1]`` for the second triple's clearance)."""
        names = [f.name for f in OBS_HEAD_FIELDS]
        for k in range(self.k_obstacles):
            names += [f"{f.name}[{k}]" for f in OBS_OBSTACLE_FIELDS]
        return names + [f.name for f in OBS_TAIL_FIELDS]

    def __repr__(self) -> str:
        return f"ObservationSpec(k_obstacles={self.k_obstacles})"
