"""The control-barrier-function baseline filter (closed-form QP, :mod:`shared_env.model.cbf`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from shared_env.config import EnvConfig
from shared_env.filters.compiled import CompiledFilter
from shared_env.model.cbf import FALLBACK_NAMES
from shared_env.sim import kernel as K

#: Defaults of the CBF filter (see :class:`CBFFilter`).
DEFAULT_LOOKAHEAD = 0.2
DEFAULT_GAIN = 1.0
DEFAULT_MARGIN = 0.02
DEFAULT_FALLBACK = "nearest"
DEFAULT_FALLBACK_RATE = 2.0
DEFAULT_RATE_LIMIT = 4.0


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

    def write_params(self, params: np.ndarray) -> None:
        params[K.P_FILTER] = K.FILTER_CBF
        params[K.P_HYSTERESIS] = 1.0
        params[K.P_ALLOCATION] = K.ALLOCATION_PAPER
        params[K.P_CBF_LOOKAHEAD] = self.lookahead
        params[K.P_CBF_GAIN] = self.gain
        params[K.P_CBF_MARGIN] = self.margin
        params[K.P_CBF_FALLBACK] = FALLBACK_NAMES.index(self.fallback)
        params[K.P_CBF_FALLBACK_RATE] = self.fallback_rate
        params[K.P_CBF_RATE_LIMIT] = self.rate_limit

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
