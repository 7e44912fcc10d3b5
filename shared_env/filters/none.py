"""The pass-through filter: the operator alone (k_s = 0 everywhere)."""

from __future__ import annotations

import numpy as np

from shared_env.config import EnvConfig
from shared_env.filters.compiled import CompiledFilter
from shared_env.sim import kernel as K


class NoFilter(CompiledFilter):
    """Pass-through: omega = u_h everywhere (k_s = 0); zones are still reported."""

    name = "none"

    def __init__(self, config: EnvConfig | None = None, *, name: str = "none") -> None:
        super().__init__(config)
        self.name = name

    def write_params(self, params: np.ndarray) -> None:
        params[K.P_FILTER] = K.FILTER_NONE
        params[K.P_HYSTERESIS] = 1.0
        params[K.P_ALLOCATION] = K.ALLOCATION_PAPER
