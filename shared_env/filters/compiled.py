"""Base class of the filters that run inside the compiled step kernel.

A compiled filter is a module with a compiled ``step(i, u_h, arrays, distances) -> omega`` that
writes its diagnostics into the env's output row, beside a class derived from
:class:`CompiledFilter` that writes the filter's code and settings into the kernel parameters.
Inside the environment the kernel runs the step (:func:`shared_env.sim.kernel.filter_step`);
called directly the class runs the same kernel code on a private one-environment state, so a
built-in filter can also be used outside the environment.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from shared_env.config import EnvConfig
from shared_env.filters.base import FilterStep, RobotState, filter_step_of
from shared_env.scenarios import Episode
from shared_env.sim.jit import direct
from shared_env.sim.layout import (
    FILTER_OUTPUTS,
    I,
    O,
    P,
    S,
    make_params,
    outputs_by_kind,
    read_outputs,
)


class CompiledFilter:
    """Base of the filters that run inside the compiled kernel.

    Subclasses set ``name`` and ``code`` (their module's ``CODE``, dispatched by the kernel)
    and implement :meth:`write_settings`. ``config`` (an :class:`EnvConfig`) supplies dt, gains
    and goal-point settings when the filter is called directly; inside an environment the
    environment's configuration is used (the env works on a copy of the filter object).
    """

    name = "compiled"
    #: The kernel's code of the filter's step.
    code = -1
    #: Whether the paper's guarantees apply to this filter (checked by the env).
    paper_guarantees = False

    def __init__(self, config: EnvConfig | None = None) -> None:
        self.config = config or EnvConfig()
        self._state: Any = None

    def write_params(self, params: np.ndarray) -> None:
        """Write this filter's code and settings into a kernel parameter vector."""
        params[P.FILTER] = self.code
        self.write_settings(params)

    def write_settings(self, params: np.ndarray) -> None:
        """Write this filter's own settings into its parameter block (``P.FILTER_0`` on)."""
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """The filter's name and settings, for files next to results."""
        return {"name": self.name}

    def __repr__(self) -> str:
        settings = ", ".join(f"{k}={v!r}" for k, v in self.describe().items() if k != "name")
        return f"{type(self).__name__}({settings})"

    # --- direct use ----------------------------------------------------------------------
    def reset(
        self, scenario: Episode, state: RobotState, rng: np.random.Generator | None = None
    ) -> None:
        """Load the map and clear the memory; ``rng`` is unused (the filter is deterministic)."""
        from shared_env.sim import kernel as K

        n = max(len(scenario.obstacles), 1)
        a = K.allocate(1, n, self.config.controller.history, self.config.obstacles_observed)
        a.params[:] = make_params(self.config, self)
        a.obstacles[0, : len(scenario.obstacles)] = scenario.obstacles
        a.istate[0, I.N_OBSTACLES] = len(scenario.obstacles)
        a.fstate[0, S.X], a.fstate[0, S.Y], a.fstate[0, S.THETA] = state.x, state.y, state.theta
        a.fstate[0, S.TARGET_X] = a.fstate[0, S.TARGET_Y] = 0.0
        K.reset_env(0, a)
        self._state = a

    def __call__(self, state: RobotState, u_h: float, dt: float) -> tuple[float, FilterStep]:
        """One decision on the measured ``state``; ``dt`` must equal the configured period."""
        if self._state is None:
            raise RuntimeError(f"{type(self).__name__}: call reset() before the first step")
        if not math.isclose(dt, self.config.dt):
            raise ValueError(
                f"dt={dt!r} is invalid: this filter was configured for dt={self.config.dt!r}"
            )
        a = self._state
        u_h = float(u_h)
        pose = (float(state.x), float(state.y), float(state.theta))
        motion = (float(state.v), float(state.t))
        omega = _filter_call(a)(0, *pose, *motion, u_h, a)
        return omega, filter_step_from_outputs(a.outputs[0], a.fstate[0], omega, u_h)


_FILTER_CALL: list[Any] = []


def _filter_call(a: Any) -> Any:
    """The compiled entry of :func:`shared_env.sim.kernel.filter_call` (one signature: every
    state comes from ``kernel.allocate``), made on the first direct call in the process."""
    if not _FILTER_CALL:
        from shared_env.sim import kernel as K

        _FILTER_CALL.append(direct(K.filter_call, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, a))
    return _FILTER_CALL[0]


#: The FilterStep fields read from the output row, by kind (:func:`layout.read_outputs`).
_STEP_FIELDS = outputs_by_kind((o.info, O[o.slot], o.kind) for o in FILTER_OUTPUTS if o.step_field)
_GOAL_X, _GOAL_Y = int(S.GOAL_X), int(S.GOAL_Y)


def filter_step_from_outputs(
    out: np.ndarray, fstate: np.ndarray, omega: float, u_h: float
) -> FilterStep:
    """Build a FilterStep from a kernel output row (its fields are the table's filter outputs,
    each read as the info reads its kind)."""
    values = {"omega": float(omega), "u_h": u_h}
    values.update(read_outputs(out.tolist(), _STEP_FIELDS))
    values["goal_point"] = (float(fstate[_GOAL_X]), float(fstate[_GOAL_Y]))
    return filter_step_of(values)
