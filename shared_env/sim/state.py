"""Python side of the kernel state: loading episodes, running Python filters, reading results.

:class:`KernelState` owns the preallocated arrays of :mod:`shared_env.sim.kernel` for N
environments.
The single env uses N = 1, the vector env N = num_envs; both load episodes, step and read info
through the methods here, so the two cannot drift apart.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

from shared_env.config import EnvConfig
from shared_env.filters.base import FilterStep, RobotState, SafetyFilter
from shared_env.filters.compiled import CompiledFilter
from shared_env.model.allocation import ZONE_NAMES
from shared_env.scenarios import Episode, Scenario, episode_from_arrays, raise_for_status
from shared_env.sim import kernel as K
from shared_env.sim.actions import validate_action, validate_actions  # noqa: F401

_ZONE_ARRAY = np.array(ZONE_NAMES)

#: Scalar info keys and the kernel output column each is read from.
INFO_COLUMNS: dict[str, int] = {
    "t": K.O_T,
    "u_h": K.O_U_H,
    "u_a": K.O_U_A,
    "omega_command": K.O_OMEGA_CMD,
    "omega": K.O_OMEGA,
    "k_s": K.O_K_S,
    "theta_d": K.O_THETA_D,
    "theta_tilde": K.O_THETA_TILDE,
    "clearance": K.O_CLEARANCE,
    "step_clearance": K.O_ARC_CLEARANCE,
    "step_center_distance": K.O_ARC_CENTER_DISTANCE,
    "target_distance": K.O_TARGET_DISTANCE,
    "v": K.O_V,
    "perturbation": K.O_PERTURBATION,
}
FLAG_COLUMNS: dict[str, int] = {
    "adversarial": K.O_ADVERSARIAL,
    "collision": K.O_COLLISION,
    "success": K.O_SUCCESS,
    "out_of_bounds": K.O_OUT_OF_BOUNDS,
    "goal_switched": K.O_GOAL_SWITCHED,
    "feasible": K.O_FEASIBLE,
    "fallback": K.O_FALLBACK,
}
REWARD_COLUMNS: dict[str, int] = {
    "progress": K.O_R_PROGRESS,
    "reach": K.O_R_REACH,
    "collision": K.O_R_COLLISION,
    "out_of_bounds": K.O_R_OUT_OF_BOUNDS,
    "time": K.O_R_TIME,
    "intervention": K.O_R_INTERVENTION,
    "closing": K.O_R_CLOSING,
}
_ZONE_CODES = {name: code for code, name in enumerate(ZONE_NAMES)}


class KernelState:
    """Kernel arrays for ``n_envs`` environments plus the Python view of them.

    Each env draws its episodes with the compiled sampler from its own random stream
    (``rng[i]``), seeded by :meth:`seed`; the same stream then feeds the sensor noise. So env i of
    a batch seeded with s + i, and a single env seeded with s, produce the same episodes.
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
        self.params = K.make_params(config, safety_filter if self.compiled else None)
        self.max_obstacles = max(scenario.max_obstacles, 1)
        self._allocate()
        self.scenarios: list[Scenario] = [scenario] * n_envs
        for i in range(n_envs):
            self.write_spec(i, scenario)
        self.done = np.zeros(n_envs, dtype=np.uint8)
        self.status = np.zeros(n_envs, dtype=np.int64)
        self.final_obs = np.zeros_like(self.obs)
        self.final_outputs = np.zeros_like(self.outputs)
        self.final_fstate = np.zeros_like(self.fstate)

    def _allocate(self) -> None:
        old = getattr(self, "arrays", None)
        self.arrays = K.allocate(
            self.n_envs,
            self.max_obstacles,
            self.config.controller.history,
            self.config.obstacles_observed,
        )
        if old is not None:
            for key in ("fstate", "istate", "history", "rng", "outputs", "obs", "spec"):
                self.arrays[key][...] = old[key]
            n = old["obstacles"].shape[1]
            self.arrays["obstacles"][:, :n] = old["obstacles"]
            self.arrays["fixed"][:, :n] = old["fixed"]
            self.arrays["scratch"][:, :, :n] = old["scratch"]
        for key, value in self.arrays.items():
            setattr(self, key, value)
        # The per-env arrays of kernel.step_env, in its argument order.
        self._step_arrays = (
            self.fstate,
            self.istate,
            self.obstacles,
            self.history,
            self.scratch,
            self.work,
            self.rng,
            self.outputs,
            self.params,
            self.obs,
        )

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
        one_off = start is not None or target is not None
        if one_off:
            self.write_spec(i, self.scenarios[i], start, target)
        status = K.reset_episode(
            i,
            self.spec,
            self.fixed,
            self.fstate,
            self.istate,
            self.obstacles,
            self.scratch,
            self.rng,
            self.outputs,
            self.params,
            self.obs,
        )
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
            self.fstate[i], self.obstacles[i], int(self.istate[i, K.I_N_OBSTACLES])
        )

    # --- stepping ---------------------------------------------------------------------------
    def robot_state(self, i: int, measured: bool = True) -> RobotState:
        """The pose a filter sees (measured, or the true pose at reset)."""
        f = self.fstate[i]
        if measured:
            x, y, theta = f[K.S_MEAS_X], f[K.S_MEAS_Y], f[K.S_MEAS_THETA]
        else:
            x, y, theta = f[K.S_X], f[K.S_Y], f[K.S_THETA]
        return RobotState(
            float(x), float(y), float(theta), float(f[K.S_V]), float(f[K.S_OMEGA]), float(f[K.S_T])
        )

    def step_one(self, i: int, action: float) -> None:
        """One control period of env i (compiled filter in the kernel, else the Python filter)."""
        if self.compiled:
            K.step_env(i, action, *self._step_arrays)
            return
        u_h = self.config.U_h * min(1.0, max(-1.0, action))
        K.measure(i, self.fstate, self.istate, self.history, self.rng, self.params)
        omega, step = self.filters[i](self.robot_state(i), u_h, self.config.dt)
        omega = float(omega)
        if not math.isfinite(omega):
            raise ValueError(f"filter {self.filters[i]!r} returned omega={omega!r}: must be finite")
        self.write_filter_step(i, step)
        K.advance(
            i,
            u_h,
            omega,
            self.fstate,
            self.istate,
            self.obstacles,
            self.scratch,
            self.rng,
            self.outputs,
            self.params,
            self.obs,
        )

    def step_all(self, actions: np.ndarray, same_step: bool, parallel: bool = False) -> None:
        """One control period of every env with autoreset (see :func:`kernel.step_batch`).

        On return ``self.done[i]`` says whether env i ended this step; with ``same_step`` its
        last observation, outputs and state are in ``final_obs``, ``final_outputs`` and
        ``final_fstate`` and it has been reset. ``parallel`` spreads the envs over numba's threads.
        """
        mode = K.AUTORESET_SAME_STEP if same_step else K.AUTORESET_NEXT_STEP
        if self.compiled:
            step = K.step_batch if parallel else K.step_batch_serial
            step(
                actions,
                mode,
                self.done,
                self.status,
                self.final_obs,
                self.final_outputs,
                self.final_fstate,
                self.spec,
                self.fixed,
                *self._step_arrays,
            )
            if self.status.any():
                for i in np.flatnonzero(self.status):
                    raise_for_status(int(self.status[i]), self.scenarios[i], self.spec[i])
            return
        for i in range(self.n_envs):
            if not same_step and self.done[i]:
                self.reset(i)
                self.done[i] = 0
                continue
            self.step_one(i, float(actions[i]))
            ended = bool(self.outputs[i, K.O_TERMINATED] or self.outputs[i, K.O_TRUNCATED])
            self.done[i] = ended
            if ended and same_step:
                self.final_obs[i] = self.obs[i]
                self.final_outputs[i] = self.outputs[i]
                self.final_fstate[i] = self.fstate[i]
                self.reset(i)

    def write_filter_step(self, i: int, step: FilterStep) -> None:
        """Copy a Python filter's diagnostics into the kernel's output row i."""
        out = self.outputs[i]
        out[K.O_U_A] = step.u_a
        out[K.O_K_S] = step.k_s
        out[K.O_ZONE] = _ZONE_CODES[step.zone]
        out[K.O_ACTIVE] = step.active_obstacle
        active = step.active_obstacle >= 0
        out[K.O_THETA_D] = step.theta_d if active else 0.0
        out[K.O_THETA_TILDE] = step.theta_tilde if active else 0.0
        out[K.O_ADVERSARIAL] = float(step.adversarial)
        out[K.O_FEASIBLE] = float(step.feasible)
        out[K.O_FALLBACK] = float(step.fallback)
        out[K.O_GOAL_SWITCHED] = 0.0
        out[K.O_PERTURBATION] = 0.0
        self.fstate[i, K.S_GOAL_X], self.fstate[i, K.S_GOAL_Y] = step.goal_point

    # --- reading ------------------------------------------------------------------------------
    def info(self, i: int, final: bool = False) -> dict[str, Any]:
        """The info dict of env i (fresh objects on every call); ``final``: of its ended episode."""
        out = (self.final_outputs if final else self.outputs)[i].tolist()
        f = (self.final_fstate if final else self.fstate)[i]
        info: dict[str, Any] = {key: out[col] for key, col in INFO_COLUMNS.items()}
        for key, col in FLAG_COLUMNS.items():
            info[key] = out[col] != 0.0
        info["zone"] = ZONE_NAMES[int(out[K.O_ZONE])]
        info["active_obstacle"] = int(out[K.O_ACTIVE])
        goal_x = float(f[K.S_GOAL_X])
        info["goal_point"] = None if math.isnan(goal_x) else (goal_x, float(f[K.S_GOAL_Y]))
        info["pose"] = (float(f[K.S_X]), float(f[K.S_Y]), float(f[K.S_THETA]))
        info["reward_terms"] = {key: out[col] for key, col in REWARD_COLUMNS.items()}
        return info

    def infos(
        self,
        outputs: np.ndarray | None = None,
        fstate: np.ndarray | None = None,
        mask: np.ndarray | None = None,
    ) -> dict[str, Any]:
        """Batched info in gymnasium's vector format (arrays with ``_key`` masks).

        By default from the current outputs and state of all envs; ``final_info`` passes the
        ``final_*`` arrays and the mask of the envs that ended.
        """
        outputs = self.outputs if outputs is None else outputs
        fstate = self.fstate if fstate is None else fstate
        if mask is None:
            mask = np.ones(self.n_envs, dtype=bool)
        columns = outputs.T.copy()
        infos: dict[str, Any] = {}
        for key, col in INFO_COLUMNS.items():
            infos[key] = columns[col]
            infos["_" + key] = mask
        for key, col in FLAG_COLUMNS.items():
            infos[key] = columns[col] != 0.0
            infos["_" + key] = mask
        infos["zone"] = _ZONE_ARRAY[columns[K.O_ZONE].astype(np.int64)]
        infos["active_obstacle"] = columns[K.O_ACTIVE].astype(np.int64)
        infos["goal_point"] = fstate[:, K.S_GOAL_X : K.S_GOAL_Y + 1].copy()
        infos["pose"] = fstate[:, K.S_X : K.S_THETA + 1].copy()
        for key in ("zone", "active_obstacle", "goal_point", "pose", "reward_terms"):
            infos["_" + key] = mask
        terms: dict[str, Any] = {}
        for key, col in REWARD_COLUMNS.items():
            terms[key] = columns[col]
            terms["_" + key] = mask
        infos["reward_terms"] = terms
        return infos
