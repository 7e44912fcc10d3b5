"""Python side of the kernel state: loading episodes, running Python filters, reading results.

:class:`KernelState` owns the preallocated arrays of :mod:`shared_env.sim.kernel` for N
environments. The single env uses N = 1, the vector env N = num_envs; both load episodes, step
and read info through the methods here, so the two cannot drift apart. The info keys and their
columns come from the output table of :mod:`shared_env.sim.layout`.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

from shared_env.config import EnvConfig, is_real_number
from shared_env.filters.base import FilterStep, RobotState, SafetyFilter
from shared_env.filters.compiled import CompiledFilter
from shared_env.model.allocation import ZONE_NAMES
from shared_env.scenarios import Episode, Scenario, episode_from_arrays, raise_for_status
from shared_env.sim import kernel as K
from shared_env.sim.actions import validate_action, validate_actions  # noqa: F401
from shared_env.sim.batch_info import BatchInfo
from shared_env.sim.jit import direct
from shared_env.sim.layout import (
    FILTER_OUTPUTS,
    INFO_OUTPUTS,
    REWARD_OUTPUTS,
    SCALAR_KINDS,
    STATE_INFO,
    STATE_INFO_COLUMNS,
    I,
    O,
    S,
    make_params,
    output_column,
    outputs_by_kind,
    read_outputs,
    scalar_output,
)
from shared_env.sim.threads import CHUNK, NO_SIGNAL, new_counters, step_pool, step_threads

_ZONE_CODES = {name: code for code, name in enumerate(ZONE_NAMES)}
#: Info keys by how they are read from their output column, and the state columns of the info,
#: for :meth:`KernelState.info`.
_INFO_BY_KIND = outputs_by_kind((key, col, kind) for key, (col, kind) in INFO_OUTPUTS.items())
_REWARD_ITEMS = tuple(REWARD_OUTPUTS.items())
_GOAL_X, _GOAL_Y = STATE_INFO["goal_point"]
_POSE_COLUMNS = tuple(STATE_INFO["pose"])
#: What :meth:`KernelState.column` reads: key -> (output column, read as a flag).
_COLUMNS: dict[str, tuple[int, bool]] = {
    **{name.lower(): (int(O[name]), False) for name in O.__members__},
    "terminated": (int(O.TERMINATED), True),
    "truncated": (int(O.TRUNCATED), True),
    **{key: (col, kind == "flag") for key, (col, kind) in INFO_OUTPUTS.items()},
}


#: Positions of the step's observation and output arrays in :data:`kernel.KernelArrays`.
_OBS_FIELD = K.KernelArrays._fields.index("obs")
_OUTPUTS_FIELD = K.KernelArrays._fields.index("outputs")


class KernelState:
    """Kernel arrays for ``n_envs`` environments plus the Python view of them.

    Each env draws its episodes with the compiled sampler from its own random stream
    (``rng[i]``), seeded by :meth:`seed`; the same stream then feeds the sensor noise. So env i of
    a batch seeded with s + i, and a single env seeded with s, produce the same episodes.

    The arrays are :attr:`arrays` (:data:`shared_env.sim.kernel.KernelArrays`), each also an
    attribute of its own (``state.fstate``, ``state.outputs``, ...).
    """

    def __init__(
        self,
        n_envs: int,
        config: EnvConfig,
        safety_filter: SafetyFilter,
        scenario: Scenario,
    ) -> None:
        self.n_envs = n_envs
        self.config = config
        self.filter = safety_filter
        self.compiled = isinstance(safety_filter, CompiledFilter)
        # A Python filter keeps its own memory, so each env gets its own copy.
        self.filters = [safety_filter] + [
            copy.deepcopy(safety_filter) for _ in range(n_envs - 1 if not self.compiled else 0)
        ]
        self._params = make_params(config, safety_filter if self.compiled else None)
        self.max_obstacles = max(scenario.max_obstacles, 1)
        self._allocate()
        #: The action and counters of :meth:`step_one`'s batch call over one env (the counters
        #: also stand for their type when a batch step looks up its compiled entry).
        self._single_action = np.zeros(1)
        self._single_counters = new_counters()
        self._single_step: Any = None
        #: The returns of a batch step that hands nothing back (:func:`kernel.no_returns`).
        self.no_returns = K.no_returns(self.obs.shape[1])
        #: The ``_key`` mask of an info of every env, shared by the infos of all steps and
        #: read-only (np.ones took 1.3 us a step at N = 1024).
        self.every_env = np.ones(n_envs, dtype=bool)
        self.every_env.flags.writeable = False
        self.scenarios: list[Scenario] = [scenario] * n_envs
        for i in range(n_envs):
            self.write_spec(i, scenario)

    def _allocate(self) -> None:
        """(Re)allocate the kernel arrays for ``max_obstacles``, keeping what the old ones held."""
        old = getattr(self, "arrays", None)
        arrays = K.allocate(
            self.n_envs,
            self.max_obstacles,
            self.config.controller.history,
            self.config.obstacles_observed,
        )
        arrays.params[:] = self._params
        if old is not None:
            for key in arrays._fields:
                new, previous = getattr(arrays, key), getattr(old, key)
                if new.shape == previous.shape:
                    new[...] = previous
            n = old.obstacles.shape[1]
            arrays.obstacles[:, :n] = old.obstacles
            arrays.fixed[:, :n] = old.fixed
            arrays.scratch[:, :, :n] = old.scratch
        self.arrays = arrays
        self._entries: dict[Any, Any] = {}
        for key in arrays._fields:
            setattr(self, key, getattr(arrays, key))
        #: Whether ``obs`` and ``outputs`` are the arrays the last step returned (_write_into).
        self._lent = False
        #: The rows of ``obs`` and ``outputs`` the step under way has not written yet.
        self._unwritten: Any = slice(0, 0)

    # --- episodes -------------------------------------------------------------------------
    def write_spec(self, i: int, scenario: Scenario, start: Any = None, target: Any = None) -> None:
        """Make env i draw its next episodes from ``scenario`` (start/target: one-off overrides)."""
        if scenario.max_obstacles > self.max_obstacles:
            self.max_obstacles = scenario.max_obstacles
            self._allocate()
        self.scenarios[i] = scenario
        self.fixed[i] = 0.0
        scenario.write_spec(self.spec[i], self.fixed[i], self.config.robot.radius, start, target)

    def seed(self, i: int, generator: np.random.Generator) -> None:
        """Seed env i's kernel stream from a generator (gymnasium's ``np_random``)."""
        self.rng[i] = np.uint64(generator.integers(0, 2**63))

    def reset(self, i: int, start: Any = None, target: Any = None) -> None:
        """Draw and start a new episode for env i; ValueError if the scenario cannot be drawn."""
        self.reclaim()
        self._reset_env(i, start, target)

    def _reset_env(self, i: int, start: Any = None, target: Any = None) -> None:
        one_off = start is not None or target is not None
        if one_off:
            self.write_spec(i, self.scenarios[i], start, target)
        status = self.call(K.reset_episode, int(i), self.arrays)
        spec_row = self.spec[i].copy()
        if one_off:
            self.write_spec(i, self.scenarios[i])
        raise_for_status(int(status), self.scenarios[i], spec_row)
        self.after_reset(i)

    def after_reset(self, i: int) -> None:
        """Hand a freshly started episode to env i's Python filter, if it has one."""
        if not self.compiled:
            self.filters[i].reset(self.episode(i), self.robot_state(i, measured=False), None)

    def episode(self, i: int) -> Episode:
        """The episode env i is running."""
        return episode_from_arrays(
            self.fstate[i], self.obstacles[i], int(self.istate[i, I.N_OBSTACLES])
        )

    # --- stepping ---------------------------------------------------------------------------
    def entry(self, function: Any, *args: Any) -> Any:
        """The compiled entry point of ``function`` for the types of ``args``, made once per
        function for these arrays (:func:`shared_env.sim.jit.direct`)."""
        entry = self._entries.get(function)
        if entry is None:
            entry = self._entries[function] = direct(function, *args)
        return entry

    def call(self, function: Any, *args: Any) -> Any:
        """A kernel entry point called on these arrays without numba's per-call type dispatch
        (:meth:`entry`); ``args`` must keep the types of the first call (Python int and float
        scalars, C-contiguous float64 actions, :attr:`arrays`)."""
        return self.entry(function, *args)(*args)

    def robot_state(self, i: int, measured: bool = True) -> RobotState:
        """The pose a filter sees (measured, or the true pose at reset)."""
        f = self.fstate[i]
        if measured:
            x, y, theta = f[S.MEAS_X], f[S.MEAS_Y], f[S.MEAS_THETA]
        else:
            x, y, theta = f[S.X], f[S.Y], f[S.THETA]
        return RobotState(
            float(x), float(y), float(theta), float(f[S.V]), float(f[S.OMEGA]), float(f[S.T])
        )

    def step_one(self, i: int, action: float) -> None:
        """One control period of env i (compiled filter in the kernel, else the Python filter).

        With a compiled filter this is the batch kernel over a state of one env (i = 0), without
        autoreset: the kernel's only compiled copy of the control period.
        """
        if self._lent:
            self.reclaim()
        self._step_env(i, action)

    def _step_env(self, i: int, action: float) -> None:
        if self.compiled:
            if self.n_envs != 1 or i != 0:
                raise ValueError(
                    f"step_one(i={i!r}) is invalid on a state of {self.n_envs} envs: with a "
                    "compiled filter it steps env 0 of a state of one env; use step_all"
                )
            single = self._single_action
            single[0] = action
            counters = self._single_counters
            counters.fill(0)
            args = (NO_SIGNAL, counters, 1, 0, single, K.NO_AUTORESET, self.arrays, self.no_returns)
            step = self._single_step
            if step is None:
                step = self._single_step = self.entry(K.batch_chunks, *args)
            step(*args)
            return
        u_h = self.config.U_h * min(1.0, max(-1.0, action))
        K.measure(i, self.arrays)
        result = self.filters[i](self.robot_state(i), u_h, self.config.dt)
        omega, step = _filter_result(self.filters[i], result, int(self.istate[i, I.N_OBSTACLES]))
        self.write_filter_step(i, step)
        K.advance(i, u_h, omega, self.arrays, False)

    def new_returns(self) -> K.StepReturns:
        """Fresh arrays for the returns of one :meth:`step_all` (:data:`kernel.StepReturns`)."""
        return K.new_returns(self.n_envs, self.obs.shape[1])

    def step_all(
        self,
        actions: np.ndarray,
        same_step: bool,
        parallel: bool = False,
        returns: K.StepReturns | None = None,
    ) -> None:
        """One control period of every env with autoreset (see :func:`kernel.batch_chunks`).

        On return ``self.done[i]`` says whether env i ended this step; with ``same_step`` its
        last observation, outputs and state are in ``final_obs``, ``final_outputs`` and
        ``final_fstate`` and it has been reset. ``parallel`` spreads the envs over
        :func:`~shared_env.sim.threads.step_threads` threads (:mod:`shared_env.sim.threads`).
        ``returns`` (from :meth:`new_returns`) receives the step's observations, rewards, flags
        and info snapshots, written by the kernel as it steps each env; its ``obs`` and
        ``outputs`` become the state's own from then on (:meth:`_write_into`).
        """
        mode = K.AUTORESET_SAME_STEP if same_step else K.AUTORESET_NEXT_STEP
        if returns is None:
            self.reclaim()
            self._step_batch(actions, mode, parallel, self.no_returns)
            return
        previous = (self.obs, self.outputs)
        self._write_into(returns)
        self._unwritten = slice(0, None)
        try:
            self._step_batch(actions, mode, parallel, returns)
        except BaseException:
            # The step's arrays stay the state's own: the rows it did not reach keep the
            # previous step's outputs, and every observation row is written from the state
            # again (the previous array is the caller's, who may have written into it), so the
            # state is as the error left it and not uninitialised.
            rows = self._unwritten
            self.outputs[rows] = previous[1][rows]
            self.call(K.rewrite_observations, self.arrays)
            raise

    def _step_batch(
        self, actions: np.ndarray, mode: int, parallel: bool, wanted: K.StepReturns
    ) -> None:
        if self.compiled:
            actions = np.ascontiguousarray(actions, dtype=np.float64)
            arrays = self.arrays
            entry = self._entries.get(K.batch_chunks)
            if entry is None:
                entry = self.entry(
                    K.batch_chunks,
                    NO_SIGNAL,
                    self._single_counters,
                    self.n_envs,
                    0,
                    actions,
                    mode,
                    arrays,
                    wanted,
                )
            threads = step_threads() if parallel and self.n_envs > CHUNK else 1

            def run_chunks(counters: np.ndarray, signal: np.ndarray, home: int) -> bool:
                return entry(signal, counters, CHUNK, home, actions, mode, arrays, wanted)

            # A pool busy with another thread's step declines; then this thread steps alone.
            if threads < 2 or not step_pool(threads).run(run_chunks, self.n_envs):
                entry(NO_SIGNAL, new_counters(), self.n_envs, 0, actions, mode, arrays, wanted)
            if np.count_nonzero(self.status):
                # An env whose NEXT_STEP reset failed was neither reset nor stepped.
                next_step = mode == K.AUTORESET_NEXT_STEP
                self._unwritten = np.flatnonzero(self.status) if next_step else slice(0, 0)
                for i in np.flatnonzero(self.status):
                    raise_for_status(int(self.status[i]), self.scenarios[i], self.spec[i])
            return
        same_step = mode == K.AUTORESET_SAME_STEP
        for i in range(self.n_envs):
            self._unwritten = slice(i, None)
            done = int(self.done[i])
            if done and (not same_step or done == K.PENDING_RESET):
                self._reset_env(i)  # raises if it fails: the flag stays, the reset is retried
                self.done[i] = 0
                self._unwritten = slice(i + 1, None)
                continue
            self._step_env(i, float(actions[i]))
            self._unwritten = slice(i + 1, None)
            ended = bool(self.outputs[i, O.TERMINATED] or self.outputs[i, O.TRUNCATED])
            self.done[i] = ended
            if ended and same_step:
                self.final_obs[i] = self.obs[i]
                self.final_outputs[i] = self.outputs[i]
                self.final_fstate[i] = self.fstate[i]
                self.done[i] = K.PENDING_RESET  # until the reset below succeeds
                self._reset_env(i)
                self.done[i] = 1
        self._unwritten = slice(0, 0)
        if wanted.rewards.shape[0]:
            self.call(K.gather_returns, mode, self.arrays, wanted)

    def _write_into(self, returns: K.StepReturns) -> None:
        """Make ``returns.obs`` and ``returns.outputs`` the batch's observation and output arrays
        from this step on, so that the step writes them in place (:data:`kernel.StepReturns`).

        The previous arrays are left as they were: they belong to whoever received them from
        the previous step. Every env's step or reset writes its whole row of both
        (tests/test_paths.py checks it), so nothing of the previous step is lost."""
        self._use(returns.obs, returns.outputs)
        self._lent = True

    def reclaim(self) -> None:
        """Before anything but a step with returns writes ``obs`` or ``outputs`` (a reset, a step
        without returns): arrays of the batch's own replace the ones the last step returned,
        so that what the caller holds is never written again. The outputs are copied (the
        caller only sees copies of them, through the info); the observations, which the caller
        holds and may have written into, are written again from the state
        (:func:`kernel.rewrite_observations`)."""
        if self._lent:
            self._use(np.empty_like(self.obs), self.outputs.copy())
            self.call(K.rewrite_observations, self.arrays)
            self._lent = False

    def _use(self, obs: np.ndarray, outputs: np.ndarray) -> None:
        """Make ``obs`` and ``outputs`` the batch's arrays, in :attr:`arrays` and as attributes."""
        fields = list(self.arrays)  # namedtuple._replace takes 1 us, a tenth of a step at N = 1
        fields[_OBS_FIELD] = self.obs = obs
        fields[_OUTPUTS_FIELD] = self.outputs = outputs
        self.arrays = K.KernelArrays._make(fields)

    def write_filter_step(self, i: int, step: FilterStep) -> None:
        """Copy a Python filter's diagnostics into the kernel's output row i.

        The fields of :class:`FilterStep` go to their columns and the table's other filter
        outputs to their defaults; theta_d and theta_tilde are reported as 0 when no field is
        active, as the compiled filters do.
        """
        out = self.outputs[i]
        active = step.active_obstacle >= 0
        for output in FILTER_OUTPUTS:
            column = O[output.slot]
            if not output.step_field:
                out[column] = output.default
                continue
            value = getattr(step, output.info)
            if output.kind == "zone":
                value = _ZONE_CODES[value]
            elif output.info in ("theta_d", "theta_tilde") and not active:
                value = 0.0
            out[column] = float(value)
        self.fstate[i, S.GOAL_X], self.fstate[i, S.GOAL_Y] = step.goal_point

    # --- reading ------------------------------------------------------------------------------
    def column(self, key: str, rows: np.ndarray | None = None) -> np.ndarray:
        """One output of every env as an array: an info key (``"success"``), or ``"reward"``,
        ``"terminated"``, ``"truncated"``; from ``rows`` (N, N_OUTPUTS) if given."""
        rows = self.outputs if rows is None else rows
        if key in _COLUMNS:
            col, flag = _COLUMNS[key]
        elif key.upper() in O.__members__:
            col, flag = O[key.upper()], False
        else:
            raise KeyError(f"output {key!r} is unknown")
        values = rows[:, col]
        return values != 0.0 if flag else values.copy()

    def pose(self, i: int) -> tuple[float, float, float]:
        """Env i's true pose (x, y, theta)."""
        f = self.fstate[i]
        return float(f[S.X]), float(f[S.Y]), float(f[S.THETA])

    def time(self, i: int) -> float:
        """Env i's time in its episode (s)."""
        return float(self.fstate[i, S.T])

    def entry_point(self, i: int) -> tuple[float, float]:
        """Where env i's current goal point was generated (NaN before the first)."""
        return float(self.fstate[i, S.ENTRY_X]), float(self.fstate[i, S.ENTRY_Y])

    def info(self, i: int, final: bool = False) -> dict[str, Any]:
        """The info dict of env i (fresh objects on every call); ``final``: of its ended episode."""
        out = (self.final_outputs if final else self.outputs)[i].tolist()
        f = (self.final_fstate if final else self.fstate)[i].tolist()
        info = read_outputs(out, _INFO_BY_KIND)
        for key, build in _ROW_ENTRIES.items():
            info[key] = build(out, f)
        return info

    def step_info(self, i: int) -> BatchInfo:
        """:meth:`info` of env i, built entry by entry when first read (:class:`BatchInfo`): the
        single env's step returns it, and building all of :meth:`info` took about half of that
        step (4.9 us of 10 us). Its values are a snapshot of this step, taken here."""
        source = _EnvInfoSource(self.outputs[i].tolist(), self.fstate[i].tolist())
        return BatchInfo(_ENV_INFO_RECIPES, source.make)

    def infos(
        self,
        outputs: np.ndarray | None = None,
        fstate: np.ndarray | None = None,
        mask: np.ndarray | None = None,
    ) -> BatchInfo:
        """Batched info in gymnasium's vector format (arrays with ``_key`` masks).

        By default from the current outputs and state of all envs; ``final_info`` passes the
        ``final_*`` arrays and the mask of the envs that ended. The outputs are copied once
        here; each entry is built from that copy when first read (:class:`BatchInfo`), so the
        values are those of this step however the env is stepped afterwards.
        """
        outputs = self.outputs if outputs is None else outputs
        fstate = self.fstate if fstate is None else fstate
        if mask is None:
            mask = self.every_env
        source = _InfoSource(outputs.copy(), fstate[:, STATE_INFO_COLUMNS], mask)
        return BatchInfo(_INFO_RECIPES, source.make)

    def step_infos(self, returns: K.StepReturns) -> BatchInfo:
        """:meth:`infos` of a step from the arrays the kernel wrote into ``returns``, read without
        a copy: its outputs are the state's own until the next step or reset (:meth:`reclaim`)
        replaces them, and its state snapshot is the info's alone."""
        source = _InfoSource(returns.outputs, returns.state, self.every_env)
        return BatchInfo(_INFO_RECIPES, source.make)


def _info_recipes() -> tuple[dict[str, tuple[str, Any]], dict[str, tuple[str, Any]]]:
    """Recipes of the vector info and of its ``reward_terms``, keys in gymnasium's order."""
    recipes: dict[str, tuple[str, Any]] = {}
    for key, (col, kind) in INFO_OUTPUTS.items():
        if kind == "float":
            recipes[key] = ("float", col)
    for kind in ("flag", "zone", "index"):
        for key, (col, key_kind) in INFO_OUTPUTS.items():
            if key_kind == kind:
                recipes[key] = (kind, col)
    start = 0
    for key, cols in STATE_INFO.items():
        recipes[key] = ("state", slice(start, start + len(cols)))
        start += len(cols)
    recipes["reward_terms"] = ("terms", None)
    for key in list(recipes):
        recipes["_" + key] = ("mask", None)
    terms: dict[str, tuple[str, Any]] = {}
    for key, col in REWARD_OUTPUTS.items():
        terms[key] = ("float", col)
        terms["_" + key] = ("mask", None)
    return recipes, terms


_INFO_RECIPES, _TERM_RECIPES = _info_recipes()


def _goal_point(out: list[float], f: list[float]) -> tuple[float, float] | None:
    goal_x = f[_GOAL_X]
    return None if math.isnan(goal_x) else (goal_x, f[_GOAL_Y])


def _pose(out: list[float], f: list[float]) -> tuple[float, ...]:
    return tuple([f[col] for col in _POSE_COLUMNS])


def _reward_terms(out: list[float], f: list[float]) -> dict[str, float]:
    return {key: out[col] for key, col in _REWARD_ITEMS}


#: The entries of one env's info that are not single outputs, after those, each built from the
#: env's output row and state row (as lists): :meth:`KernelState.info` and ``step_info``.
_ROW_ENTRIES = {"goal_point": _goal_point, "pose": _pose, "reward_terms": _reward_terms}


def _env_info_recipes() -> dict[str, tuple[str, Any]]:
    """Recipes of one env's info (:meth:`KernelState.step_info`), keys in :meth:`KernelState.info`'s
    order: the outputs by kind, then the entries of :data:`_ROW_ENTRIES`."""
    recipes: dict[str, tuple[str, Any]] = {}
    for kind in SCALAR_KINDS:
        for key, col in _INFO_BY_KIND[kind]:
            recipes[key] = (kind, col)
    for key, build in _ROW_ENTRIES.items():
        recipes[key] = ("row", build)
    return recipes


_ENV_INFO_RECIPES = _env_info_recipes()


class _EnvInfoSource:
    """One env's output row and state row of one step, as lists (:meth:`KernelState.step_info`)."""

    __slots__ = ("fstate", "out")

    def __init__(self, out: list[float], fstate: list[float]) -> None:
        self.out = out
        self.fstate = fstate

    def make(self, recipe: tuple[str, Any]) -> Any:
        """The value of an info entry, as :meth:`KernelState.info` gives it."""
        kind, where = recipe
        if kind == "row":
            return where(self.out, self.fstate)
        return scalar_output(kind, self.out[where])


def _filter_result(safety_filter: Any, result: Any, n_obstacles: int) -> tuple[float, FilterStep]:
    """A Python filter's ``(omega, FilterStep)``, every field checked before anything is
    written (so a bad one leaves the env's rows as they were); ValueError naming the filter,
    the field and the value otherwise."""
    expected = "expected (omega, FilterStep) with a finite omega"
    try:
        omega, step = result
    except (TypeError, ValueError):
        raise ValueError(f"filter {safety_filter!r} returned {result!r}: {expected}") from None
    if not is_real_number(omega):
        raise ValueError(f"filter {safety_filter!r} returned omega={omega!r}: {expected}")
    omega = float(omega)
    if not math.isfinite(omega):
        raise ValueError(f"filter {safety_filter!r} returned omega={omega!r}: must be finite")
    if not isinstance(step, FilterStep):
        raise ValueError(f"filter {safety_filter!r} returned {step!r} as its step: {expected}")

    def bad(field: str, rule: str) -> ValueError:
        return ValueError(
            f"filter {safety_filter!r} returned {field}={getattr(step, field)!r}: {rule}"
        )

    for output in FILTER_OUTPUTS:
        if not output.step_field:
            continue
        value = getattr(step, output.info)
        if output.kind == "zone":
            if value not in _ZONE_CODES:
                raise bad(output.info, f"choose from {sorted(_ZONE_CODES)}")
        elif output.kind == "flag":
            if not isinstance(value, (bool, np.bool_)) and value not in (0, 1):
                raise bad(output.info, "must be a bool")
        elif output.kind == "index":
            if not isinstance(value, (int, np.integer)) or not -1 <= value < n_obstacles:
                raise bad(output.info, f"must be an obstacle index in [-1, {n_obstacles})")
        elif not is_real_number(value):
            raise bad(output.info, "must be a real number")
    if not 0.0 <= step.k_s <= 1.0:
        raise bad("k_s", "must lie in [0, 1] (Eq. 2)")
    try:
        goal_x, goal_y = step.goal_point
    except (TypeError, ValueError):
        goal_x = goal_y = None
    if not (is_real_number(goal_x) and is_real_number(goal_y)):
        raise bad("goal_point", "must be a pair of real numbers (NaN, NaN for none)")
    return omega, step


class _InfoSource:
    """One step's snapshot of the outputs (N, N_OUTPUTS) and the info's state columns."""

    __slots__ = ("mask", "rows", "state")

    def __init__(self, rows: np.ndarray, state: np.ndarray, mask: np.ndarray) -> None:
        self.rows = rows
        self.state = state
        self.mask = mask

    def make(self, recipe: tuple[str, Any]) -> Any:
        """The value of an info entry from its recipe (see :func:`_info_recipes`)."""
        kind, where = recipe
        if kind == "mask":
            return self.mask
        if kind in ("float", "flag", "zone", "index"):
            return output_column(kind, self.rows[:, where])
        if kind == "state":
            return self.state[:, where].copy()
        return BatchInfo(_TERM_RECIPES, self.make)
