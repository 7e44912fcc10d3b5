"""Input families of the falsifier: parametrised operators, evaluated for a batch at once."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from shared_env.sim.layout import ObservationSpec

#: Segments of the piecewise families.
SEGMENTS = 8
#: Input families and the number of parameters of each.
FAMILIES: dict[str, int] = {
    "piecewise": SEGMENTS,
    "piecewise-after-entry": SEGMENTS,
    "constant-after-entry": 1,
    "worst-case-bias": 2,
    "bearing-feedback": 2,
    "feedback-then-constant": 4,
    "feedback-then-bang-bang": 5,
}
#: Families that read only the observation (no filter-internal signal such as theta_tilde or the
#: filter's zones), so that they are as strong against any filter as against the harmonic one.
OBSERVATION_FAMILIES = ("bearing-feedback", "feedback-then-constant", "feedback-then-bang-bang")
#: Duration (s) of one segment of the piecewise families.
SEGMENT_SECONDS = 1.0
#: Deflection per radian of bearing of the nearest obstacle (worst-case-bias, field off).
AIM_GAIN = 5.0
#: Largest |gain| (deflection per radian of the nearest obstacle's bearing) of the feedback
#: families.
FEEDBACK_GAIN = 8.0
#: Largest clearance (m) at which the feedback families switch to their second phase.
SWITCH_CLEARANCE = 1.0
#: Shortest and longest half period (s) of the bang-bang phase.
HALF_PERIOD = (0.05, 2.0)


def family_parameters(family: str, z: np.ndarray) -> tuple[float, ...]:
    """The physical parameters of an input family from its unit-cube coordinates."""
    z = np.asarray(z, dtype=np.float64)
    if family in ("piecewise", "piecewise-after-entry", "constant-after-entry"):
        values = 2.0 * z - 1.0
    elif family == "worst-case-bias":
        values = np.array([z[0], 2.0 * z[1] - 1.0])
    elif family == "bearing-feedback":
        values = np.array([FEEDBACK_GAIN * (2.0 * z[0] - 1.0), 2.0 * z[1] - 1.0])
    elif family == "feedback-then-constant":
        values = np.array(
            [
                FEEDBACK_GAIN * (2.0 * z[0] - 1.0),
                2.0 * z[1] - 1.0,
                SWITCH_CLEARANCE * z[2],
                2.0 * z[3] - 1.0,
            ]
        )
    elif family == "feedback-then-bang-bang":
        low, high = HALF_PERIOD
        values = np.array(
            [
                FEEDBACK_GAIN * (2.0 * z[0] - 1.0),
                2.0 * z[1] - 1.0,
                SWITCH_CLEARANCE * z[2],
                2.0 * z[3] - 1.0,
                low + (high - low) * z[4],
            ]
        )
    else:
        raise ValueError(f"family={family!r} is invalid: choose from {sorted(FAMILIES)}")
    return tuple(float(v) for v in values)


class FamilyPolicy:
    """The deflections of a batch of candidates of one family, step by step.

    Row i holds one episode; :meth:`restart` starts new episodes in some rows. ``act`` takes the
    batch's observation and the info arrays of the vector env (or of a single env, as arrays of
    length 1) and returns float32-exact deflections.
    """

    def __init__(self, family: str, parameters: np.ndarray, dt: float) -> None:
        if family not in FAMILIES:
            raise ValueError(f"family={family!r} is invalid: choose from {sorted(FAMILIES)}")
        self.family = family
        self.parameters = np.array(parameters, dtype=np.float64).reshape(-1, FAMILIES[family])
        self.dt = dt
        n = self.parameters.shape[0]
        self.step = np.zeros(n, dtype=np.int64)
        self.entry_step = np.full(n, -1, dtype=np.int64)
        self.switch_step = np.full(n, -1, dtype=np.int64)
        self.rows = np.arange(n)

    def restart(self, row: int, parameters: Sequence[float]) -> None:
        """Start a new episode in ``row`` with the given parameters."""
        self.parameters[row] = parameters
        self.step[row] = 0
        self.entry_step[row] = -1
        self.switch_step[row] = -1

    def act(
        self,
        obs: np.ndarray,
        zone: np.ndarray,
        active_obstacle: np.ndarray,
        theta_tilde: np.ndarray,
    ) -> np.ndarray:
        danger = zone == "danger"
        first = (self.entry_step < 0) & danger
        self.entry_step[first] = self.step[first]
        entered = self.entry_step >= 0
        p = self.parameters
        if self.family in ("piecewise", "piecewise-after-entry"):
            since = self.step if self.family == "piecewise" else self.step - self.entry_step
            since = np.where(entered, since, 0) if self.family != "piecewise" else since
            segment = np.minimum((since * self.dt / SEGMENT_SECONDS).astype(np.int64), SEGMENTS - 1)
            action = p[self.rows, segment]
            if self.family == "piecewise-after-entry":
                action = np.where(entered, action, 0.0)
        elif self.family == "constant-after-entry":
            action = np.where(entered, p[:, 0], 0.0)
        elif self.family in OBSERVATION_FAMILIES:
            action = self._feedback(obs)
        else:
            bearing = obs[:, ObservationSpec.of(obs).obstacle(0) + 1].astype(np.float64)
            toward = np.clip(AIM_GAIN * bearing, -1.0, 1.0)
            worst = np.clip(np.sign(theta_tilde) * p[:, 0] + p[:, 1], -1.0, 1.0)
            action = np.where(active_obstacle >= 0, worst, toward)
        self.step += 1
        return action.astype(np.float32).astype(np.float64)

    def _feedback(self, obs: np.ndarray) -> np.ndarray:
        """The observation-only families: a = clip(g bearing + b, -1, 1), then a second phase.

        ``bearing`` and ``clearance`` are the nearest obstacle's (the first triple of the
        observation). ``feedback-then-constant`` holds c from the first step whose clearance is
        below the switch clearance s; ``feedback-then-bang-bang`` alternates c and -c there,
        each held for the half period T.
        """
        spec = ObservationSpec.of(obs)
        p = self.parameters
        bearing = obs[:, spec.obstacle(0) + 1].astype(np.float64)
        feedback = np.clip(p[:, 0] * bearing + p[:, 1], -1.0, 1.0)
        if self.family == "bearing-feedback":
            return feedback
        clearance = obs[:, spec.obstacle(0)].astype(np.float64)
        first = (self.switch_step < 0) & (clearance < p[:, 2])
        self.switch_step[first] = self.step[first]
        switched = self.switch_step >= 0
        if self.family == "feedback-then-constant":
            second = p[:, 3]
        else:
            since = (self.step - self.switch_step) * self.dt
            half = np.floor(since / np.maximum(p[:, 4], HALF_PERIOD[0]) + 1e-9).astype(np.int64)
            second = np.where(half % 2 == 0, p[:, 3], -p[:, 3])
        return np.where(switched, second, feedback)


class FamilyOperator:
    """A :class:`FamilyPolicy` of one candidate as an operator of a single env."""

    def __init__(self, family: str, parameters: Sequence[float], dt: float) -> None:
        self.family = family
        self.parameters = np.asarray(parameters, dtype=np.float64)
        self.dt = dt
        self.policy = FamilyPolicy(family, self.parameters[None, :], dt)

    def reset(self, seed: int | None = None) -> None:
        self.policy = FamilyPolicy(self.family, self.parameters[None, :], self.dt)

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        info = info or {}
        action = self.policy.act(
            np.asarray(obs)[None, :],
            np.array([info.get("zone", "safe")]),
            np.array([info.get("active_obstacle", -1)]),
            np.array([info.get("theta_tilde", 0.0)]),
        )
        return action.astype(np.float32)
