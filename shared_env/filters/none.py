"""The pass-through filter: the operator alone (k_s = 0 everywhere)."""

from __future__ import annotations

import numpy as np

from shared_env.config import EnvConfig
from shared_env.filters.compiled import CompiledFilter
from shared_env.model.allocation import update_allocation
from shared_env.sim.jit import jit
from shared_env.sim.layout import I, O, P

#: Kernel code of this filter (``P.FILTER``).
CODE = 0


@jit
def step(i: int, u_h: float, a, distances) -> float:
    """omega = u_h; the zone of the measured pose is still reported (Eq. 9-11)."""
    n = a.istate[i, I.N_OBSTACLES]
    _, _, _, zone = update_allocation(
        distances,
        a.obstacles[i],
        n,
        a.istate[i, I.ACTIVE],
        a.params[P.BETA],
        a.params[P.GAMMA],
        a.params[P.EPS],
        True,
    )
    a.istate[i, I.ACTIVE] = -1
    a.outputs[i, O.ZONE] = zone
    return u_h


class NoFilter(CompiledFilter):
    """Pass-through: omega = u_h everywhere (k_s = 0); zones are still reported."""

    name = "none"
    code = CODE

    def __init__(self, config: EnvConfig | None = None, *, name: str = "none") -> None:
        super().__init__(config)
        self.name = name

    def write_settings(self, params: np.ndarray) -> None:
        """The pass-through has no settings."""
