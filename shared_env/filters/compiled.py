"""Base class of the filters that run inside the compiled step kernel.

Inside the environment these run in the compiled step kernel (:mod:`shared_env.sim.kernel`),
selected by the parameters they write. Called directly they run the same kernel code on a private
one-environment state, so a built-in filter can also be used outside the environment.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from shared_env.config import EnvConfig
from shared_env.filters.base import FilterStep, RobotState
from shared_env.model.allocation import ZONE_NAMES, fill_distances
from shared_env.scenarios import Episode
from shared_env.sim import kernel as K


class CompiledFilter:
    """Base of the filters that run inside the compiled kernel.

    Subclasses set ``name`` and implement :meth:`write_params`. ``config`` (an
    :class:`EnvConfig`) supplies dt, gains and goal-point settings when the filter is called
    directly; inside an environment the environment's configuration is used.
    """

    name = "compiled"
    #: Whether the paper's guarantees apply to this filter (checked by the env).
    paper_guarantees = False

    def __init__(self, config: EnvConfig | None = None) -> None:
        self.config = config or EnvConfig()
        self._state: dict[str, np.ndarray] | None = None

    def write_params(self, params: np.ndarray) -> None:
        """Write this filter's selection and flags into a kernel parameter vector."""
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
        n = max(len(scenario.obstacles), 1)
        arrays = K.allocate(1, n, self.config.controller.history, self.config.obstacles_observed)
        arrays["params"] = K.make_params(self.config, self)
        arrays["obstacles"][0, : len(scenario.obstacles)] = scenario.obstacles
        arrays["istate"][0, K.I_N_OBSTACLES] = len(scenario.obstacles)
        fstate = arrays["fstate"]
        fstate[0, K.S_X], fstate[0, K.S_Y], fstate[0, K.S_THETA] = state.x, state.y, state.theta
        fstate[0, K.S_TARGET_X] = fstate[0, K.S_TARGET_Y] = 0.0
        K.reset_env(
            0,
            fstate,
            arrays["istate"],
            arrays["obstacles"],
            arrays["scratch"],
            arrays["outputs"],
            arrays["params"],
            arrays["obs"],
        )
        self._state = arrays

    def __call__(self, state: RobotState, u_h: float, dt: float) -> tuple[float, FilterStep]:
        """One decision on the measured ``state``; ``dt`` must equal the configured period."""
        if self._state is None:
            raise RuntimeError(f"{type(self).__name__}: call reset() before the first step")
        if not math.isclose(dt, self.config.dt):
            raise ValueError(
                f"dt={dt!r} is invalid: this filter was configured for dt={self.config.dt!r}"
            )
        a = self._state
        a["fstate"][0, K.S_V] = state.v
        a["fstate"][0, K.S_T] = state.t
        K.remember(0, state.x, state.y, state.theta, a["fstate"], a["istate"], a["history"])
        n = int(a["istate"][0, K.I_N_OBSTACLES])
        fill_distances(state.x, state.y, a["obstacles"][0], n, a["scratch"][0, K.D_TRUE])
        omega = K.builtin_filter(
            0,
            float(u_h),
            a["fstate"],
            a["istate"],
            a["obstacles"],
            a["history"],
            a["scratch"],
            a["work"],
            a["outputs"],
            a["params"],
        )
        return omega, filter_step_from_outputs(a["outputs"][0], a["fstate"][0], omega, float(u_h))


def filter_step_from_outputs(
    out: np.ndarray, fstate: np.ndarray, omega: float, u_h: float
) -> FilterStep:
    """Build a FilterStep from a kernel output row."""
    return FilterStep(
        omega=float(omega),
        u_h=u_h,
        u_a=float(out[K.O_U_A]),
        k_s=float(out[K.O_K_S]),
        zone=ZONE_NAMES[int(out[K.O_ZONE])],
        active_obstacle=int(out[K.O_ACTIVE]),
        goal_point=(float(fstate[K.S_GOAL_X]), float(fstate[K.S_GOAL_Y])),
        theta_d=float(out[K.O_THETA_D]),
        theta_tilde=float(out[K.O_THETA_TILDE]),
        adversarial=bool(out[K.O_ADVERSARIAL]),
        feasible=bool(out[K.O_FEASIBLE]),
        fallback=bool(out[K.O_FALLBACK]),
    )
