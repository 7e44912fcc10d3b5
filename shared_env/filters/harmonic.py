"""The paper's shared controller as a filter, with its ablations (Eq. 2, 12-16, Sec. 3.4)."""

from __future__ import annotations

from typing import Any

import numpy as np

from shared_env.config import EnvConfig
from shared_env.filters.compiled import CompiledFilter
from shared_env.sim import kernel as K

_ALLOCATIONS = {
    "paper": K.ALLOCATION_PAPER,
    "fixed": K.ALLOCATION_FIXED,
    "traded": K.ALLOCATION_TRADED,
}


class HarmonicFilter(CompiledFilter):
    """The paper's shared controller (Eq. 2, 12-16) on the switching harmonic field (Sec. 3.4).

    Args:
        config: configuration for direct use (gains, dt, memory).
        hysteresis: keep the hysteresis set M_h (False: the field switches off on leaving M_d).
        allocation: "paper" (Eq. 13-16), "fixed" (constant ``allocation_constant`` wherever the
            field is on) or "traded" (k_s = 1 in M_d, 0 elsewhere). With "traded" the robust
            term of Eq. (12) still reacts to the sign of u_h inside M_d; ``robust=False`` (as in
            the named filter "traded") gives a rate that ignores u_h there.
        allocation_constant: the constant of the "fixed" allocation, in (0, 1].
        superpose: use all obstacles' charges at once instead of the active obstacle's only.
        robust: keep the robust term of Eq. (12) (False sets k_a2 = 0).
        name: the name reported in results.
    """

    name = "harmonic"
    paper_guarantees = True

    def __init__(
        self,
        config: EnvConfig | None = None,
        *,
        hysteresis: bool = True,
        allocation: str = "paper",
        allocation_constant: float = 0.5,
        superpose: bool = False,
        robust: bool = True,
        name: str = "harmonic",
    ) -> None:
        super().__init__(config)
        if allocation not in _ALLOCATIONS:
            raise ValueError(
                f"allocation={allocation!r} is invalid: choose from {sorted(_ALLOCATIONS)}"
            )
        if not 0.0 < allocation_constant <= 1.0:
            raise ValueError(
                f"allocation_constant={allocation_constant!r} is invalid: must be in (0, 1]"
            )
        self.hysteresis = bool(hysteresis)
        self.allocation = allocation
        self.allocation_constant = float(allocation_constant)
        self.superpose = bool(superpose)
        self.robust = bool(robust)
        self.name = name
        self.paper_guarantees = (
            self.hysteresis and allocation == "paper" and not superpose and robust
        )

    def write_params(self, params: np.ndarray) -> None:
        params[K.P_FILTER] = K.FILTER_HARMONIC
        params[K.P_HYSTERESIS] = 1.0 if self.hysteresis else 0.0
        params[K.P_ALLOCATION] = _ALLOCATIONS[self.allocation]
        params[K.P_ALLOCATION_CONST] = self.allocation_constant
        params[K.P_SUPERPOSE] = 1.0 if self.superpose else 0.0
        if not self.robust:
            params[K.P_K_A2] = 0.0

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "hysteresis": self.hysteresis,
            "allocation": self.allocation,
            "allocation_constant": self.allocation_constant,
            "superpose": self.superpose,
            "robust": self.robust,
        }
