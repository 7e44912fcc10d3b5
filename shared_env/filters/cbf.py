"""The control-barrier-function baseline filter (closed-form QP, :mod:`shared_env.model.cbf`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from shared_env.config import EnvConfig
from shared_env.filters.compiled import CompiledFilter
from shared_env.model.allocation import update_allocation
from shared_env.model.cbf import FALLBACK_NAMES, safe_rate
from shared_env.sim.jit import jit
from shared_env.sim.layout import I, O, P, S, filter_param

#: Kernel code of this filter (``P.FILTER``).
CODE = 3

#: The filter's settings in its parameter block.
LOOKAHEAD = filter_param(0)
GAIN = filter_param(1)
MARGIN = filter_param(2)
FALLBACK = filter_param(3)
FALLBACK_RATE = filter_param(4)
RATE_LIMIT = filter_param(5)

#: Defaults of the CBF filter (see :class:`CBFFilter`).
DEFAULT_LOOKAHEAD = 0.2
DEFAULT_GAIN = 1.0
DEFAULT_MARGIN = 0.02
DEFAULT_FALLBACK = "nearest"
DEFAULT_FALLBACK_RATE = 2.0
DEFAULT_RATE_LIMIT = 4.0


@jit
def step(i: int, u_h: float, a, distances) -> float:
    """The CBF decision for env i on its measured pose; returns omega.

    k_s is 1 on steps where the filter changed u_h (the rate is then the autonomy's, u_a) and 0
    where u_h passed unchanged, so omega = k_s u_a + (1 - k_s) u_h (Eq. 2) holds exactly.
    """
    params = a.params
    n = a.istate[i, I.N_OBSTACLES]
    _, _, _, zone = update_allocation(
        distances,
        a.obstacles[i],
        n,
        a.istate[i, I.ACTIVE],
        params[P.BETA],
        params[P.GAMMA],
        params[P.EPS],
        True,
    )
    a.istate[i, I.ACTIVE] = -1
    omega, feasible, fallback, binding = safe_rate(
        a.fstate[i, S.MEAS_X],
        a.fstate[i, S.MEAS_Y],
        a.fstate[i, S.MEAS_THETA],
        a.fstate[i, S.V],
        u_h,
        a.obstacles[i],
        n,
        params[LOOKAHEAD],
        params[GAIN],
        params[MARGIN],
        min(params[P.OMEGA_MAX], params[RATE_LIMIT]),
        int(params[FALLBACK]),
        params[FALLBACK_RATE],
    )
    out = a.outputs[i]
    changed = omega != u_h
    out[O.K_S] = 1.0 if changed else 0.0
    out[O.U_A] = omega if changed else 0.0
    out[O.ZONE] = zone
    out[O.ACTIVE] = binding
    out[O.FEASIBLE] = 1.0 if feasible else 0.0
    out[O.FALLBACK] = 1.0 if fallback else 0.0
    return omega


class CBFFilter(CompiledFilter):
    """A CBF safety filter on a look-ahead point, compiled into the step kernel.

    The QP includes |omega| <= min(rate_limit, omega_max): without a bound the closed form
    asks for arbitrarily large rates when the robot heads almost straight at an obstacle
    (b_j -> 0), which a zero-order hold turns into an arbitrary heading.

    The barrier for obstacle j is h_j = |p + l e - c_j|^2 - (r_o,j + l + margin)^2 on the point
    a distance l ahead of the robot (heading e); h_j' = a_j + b_j omega has relative degree 1 in
    omega, and the condition h_j' >= -kappa h_j is a half-line of omega for each obstacle. The
    QP min (omega - u_h)^2 over all conditions and |omega| <= omega_max is solved in closed form
    by intersecting the intervals and clipping u_h into the result (:func:`shared_env.model.cbf.
    safe_rate`). The filter has no potential field: theta_d, theta_tilde and the goal point are
    not set, k_s is 1 on steps where it changed u_h and 0 otherwise, and ``active_obstacle`` is the
    obstacle whose condition moved u_h.

    When no rate meets every condition the step is reported ``feasible=False`` and
    ``fallback=True`` and the rate comes from the ``fallback`` rule: "nearest" (meet only the most
    critical obstacle's condition and the rate limit), "operator" (apply u_h unchanged, no safety
    action) or "turn" (turn at ``fallback_rate`` away from the most critical obstacle).

    Args:
        config: configuration for direct use (dt, omega_max).
        lookahead: l in metres (default 0.2 m, about two-thirds of a 0.3 m/s robot's travel in
            one second); larger values react earlier and turn more gently.
        gain: kappa of the linear class-K function kappa h in 1/s (default 1.0): how fast h_j
            may decay towards 0; larger values intervene later and harder.
        margin: extra clearance in metres added to every obstacle (default 0.02 m); it absorbs
            the O(dt^2) overshoot of the continuous-time condition under a zero-order hold.
        fallback: "nearest" (default), "operator" or "turn".
        fallback_rate: turn rate of the "turn" rule and of "nearest" when even one condition
            cannot be met, in rad/s (default 2.0), capped by the rate bound.
        rate_limit: the filter's own bound on |omega| in rad/s (default 4.0, twice the paper's
            U_h); the plant's omega_max applies too when it is smaller.
        name: the name reported in results.
    """

    name = "cbf"
    code = CODE

    def __init__(
        self,
        config: EnvConfig | None = None,
        *,
        lookahead: float = DEFAULT_LOOKAHEAD,
        gain: float = DEFAULT_GAIN,
        margin: float = DEFAULT_MARGIN,
        fallback: str = DEFAULT_FALLBACK,
        fallback_rate: float = DEFAULT_FALLBACK_RATE,
        rate_limit: float = DEFAULT_RATE_LIMIT,
        name: str = "cbf",
    ) -> None:
        super().__init__(config)
        for field, value in (
            ("lookahead", lookahead),
            ("gain", gain),
            ("fallback_rate", fallback_rate),
            ("rate_limit", rate_limit),
        ):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{field}={value!r} is invalid: must be a finite number > 0")
        if not (isinstance(margin, (int, float)) and math.isfinite(margin) and margin >= 0):
            raise ValueError(f"margin={margin!r} is invalid: must be a finite number >= 0")
        if fallback not in FALLBACK_NAMES:
            raise ValueError(
                f"fallback={fallback!r} is invalid: choose from {list(FALLBACK_NAMES)}"
            )
        self.lookahead = float(lookahead)
        self.gain = float(gain)
        self.margin = float(margin)
        self.fallback = fallback
        self.fallback_rate = float(fallback_rate)
        self.rate_limit = float(rate_limit)
        self.name = name

    def write_settings(self, params: np.ndarray) -> None:
        params[LOOKAHEAD] = self.lookahead
        params[GAIN] = self.gain
        params[MARGIN] = self.margin
        params[FALLBACK] = FALLBACK_NAMES.index(self.fallback)
        params[FALLBACK_RATE] = self.fallback_rate
        params[RATE_LIMIT] = self.rate_limit

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "lookahead": self.lookahead,
            "gain": self.gain,
            "margin": self.margin,
            "fallback": self.fallback,
            "fallback_rate": self.fallback_rate,
            "rate_limit": self.rate_limit,
        }
