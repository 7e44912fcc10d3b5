"""The operator interface: an operator turns observations (and info) into joystick actions.

Operators act on a single observation of shape (d,) or a batch of shape (N, d), as
stable-baselines3's ``predict`` does, and return actions of shape (1,) or (N, 1) in [-1, 1].
``info`` is the env's info dict (single) or the vector env's batched info (arrays per key).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from shared_env import kernel as K


@runtime_checkable
class Operator(Protocol):
    """What every operator provides."""

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode (and reseed, if the operator is random)."""

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        """Action(s) in [-1, 1]: shape (1,) for one observation, (N, 1) for a batch."""


class BaseOperator:
    """Shared plumbing: batching, an SB3-style ``predict``, and observation field access.

    Subclasses implement :meth:`act_batch` on observations of shape (N, d).
    """

    def __init__(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """Actions (N,) for a batch of observations; ``info`` holds arrays of length N."""
        raise NotImplementedError

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        single = obs.ndim == 1
        batch_obs = obs[None, :] if single else obs
        batch_info = batch_info_of(info, single, batch_obs.shape[0])
        actions = np.clip(
            np.asarray(self.act_batch(batch_obs, batch_info), dtype=np.float64), -1, 1
        )
        actions = actions.reshape(-1, 1).astype(np.float32)
        return actions[0] if single else actions

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """stable-baselines3's signature: returns ``(action, state)``."""
        return self.act(obs, None), state


def batch_info_of(info: dict[str, Any] | None, single: bool, n: int) -> dict[str, Any]:
    """Info as arrays of length n (single-env info values are wrapped)."""
    if not info:
        return {}
    if not single:
        return info
    out: dict[str, Any] = {}
    for key, value in info.items():
        if isinstance(value, dict):
            continue
        out[key] = np.asarray([value]) if value is not None else np.full((1, 2), np.nan)
    return out


def obstacle_slot(obs: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(clearance, bearing, radius) columns of the k-th nearest obstacle in a batch."""
    base = K.OBS_HEAD + K.OBS_PER_OBSTACLE * k
    return obs[:, base], obs[:, base + 1], obs[:, base + 2]


def heading(obs: np.ndarray) -> np.ndarray:
    """Robot heading theta from the (cos, sin) features."""
    return np.arctan2(obs[:, 3], obs[:, 2])
