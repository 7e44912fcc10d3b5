"""The operator interface: an operator turns observations (and info) into joystick actions.

Operators act on a single observation of shape (d,) or a batch of shape (N, d), as
stable-baselines3's ``predict`` does, and return actions of shape (1,) or (N, 1) in [-1, 1].
``info`` is the env's info dict (single) or the vector env's batched info (arrays per key).
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator, Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from shared_env.sim.layout import ObservationSpec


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

    #: Whether this class acts on a batch of N envs exactly as N copies acting one env each
    #: would (env i as the copy reset with the i-th seed). A claim each class makes in its own
    #: body (``batches_exactly = True``): a subclass that does not repeat it is not trusted to
    #: batch exactly, since it may draw from ``self.rng`` for the whole batch or keep state the
    #: base class does not know of. Never true of a torch policy (batched matrix products round
    #: differently, and sampling draws one stream for the batch).
    batches_exactly = False

    def __init__(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | Sequence[int] | None = None) -> None:
        """Start a new episode; ``seed`` reseeds: an int, or one seed per env of the next batch
        (env i then draws as an operator reset with ``seed[i]``, see :func:`env_generators`)."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    @property
    def batch_matches_single(self) -> bool:
        """Whether a batch of N envs gives the actions of N single operators: this class and
        every operator it holds (a wrapper's inner, an approach operator, ...) batch exactly; a
        held object with ``act_batch`` but no such property counts as not batching exactly. The
        benchmark steps a cell's seeds as one batch only then
        (:func:`shared_env.analysis.benchmark.cell_episodes`)."""
        if not type(self).__dict__.get("batches_exactly", False):
            return False
        return all(getattr(operator, "batch_matches_single", False) for operator in held(self))

    def act_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """Actions (N,) for a batch of observations; ``info`` holds arrays of length N."""
        raise NotImplementedError

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        single = obs.ndim == 1
        batch_obs = obs[None, :] if single else obs
        batch_info = batch_info_of(info, single, batch_obs.shape[0])
        actions = np.asarray(self.act_batch(batch_obs, batch_info), dtype=np.float64)
        # np.clip's wrappers cost several microseconds per call; NaN passes through either way.
        actions = np.minimum(np.maximum(actions, -1.0), 1.0)
        actions = actions.reshape(-1, 1).astype(np.float32)
        return actions[0] if single else actions

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """stable-baselines3's signature: returns ``(action, state)``."""
        return self.act(obs, None), state


def env_generators(
    seed: int | Sequence[int] | None, n: int, parent: np.random.Generator, salt: int = 0
) -> list[np.random.Generator]:
    """One random stream per env: env i of a batch seeded s draws like a single operator seeded
    s + i (the vector env's convention); with one seed per env, ``seed[i]``. ``salt`` separates
    the streams of operators sharing a seed (a wrapper and the operator it wraps). Unseeded
    operators draw them from ``parent``."""
    if seed is None:
        return [np.random.default_rng(int(parent.integers(0, 2**63))) for _ in range(n)]
    if isinstance(seed, (int, np.integer)):
        return [np.random.default_rng([salt, int(seed) + i]) for i in range(n)]
    seeds = [int(s) for s in seed]
    if len(seeds) != n:
        raise ValueError(f"seed has {len(seeds)} entries: expected one per env of the batch ({n})")
    return [np.random.default_rng([salt, s]) for s in seeds]


class StatefulOperator(BaseOperator):
    """An operator with memory kept per env, so a batch of N envs is N independent operators.

    How an episode start is detected, per env:

    * the first call after construction or :meth:`reset` starts every env (and a call with a
      batch size other than the last one does too); ``reset(seed)`` also reseeds the random
      streams, ``reset()`` keeps drawing from them;
    * otherwise env i starts an episode when ``info["t"][i] == 0``: the env's clock is 0 in the
      observation returned by ``reset`` and in the one returned when a vector env autoresets
      (NEXT_STEP: the step after the end; SAME_STEP: the ending step itself). Without ``t`` in
      ``info`` (``info=None``) only the first rule applies.

    Subclasses implement :meth:`start_episodes` (reset the state of the masked envs) and
    :meth:`step_batch` (actions from the current state). Random streams: ``self.rngs[i]`` is env
    i's generator (see :func:`env_generators`); they are reseeded only by :meth:`reset`.
    """

    def __init__(self, seed: int | None = None) -> None:
        super().__init__(seed)
        self.seed_value: int | tuple[int, ...] | None = seed
        self.n_envs: int | None = None
        self.rngs: list[np.random.Generator] = []
        self._restart = True

    def reset(self, seed: int | Sequence[int] | None = None) -> None:
        """Start every env afresh at the next call; a seed also reseeds the random streams (one
        seed per env of the next batch: env i draws as an operator reset with ``seed[i]``)."""
        super().reset(seed)
        if seed is not None:
            self.seed_value = seed if isinstance(seed, (int, np.integer)) else tuple(seed)
            self.n_envs = None
        elif isinstance(self.seed_value, tuple):
            # Seeds per env belong to the batch they were given for; a batch of another size
            # after an unseeded reset draws its streams from self.rng.
            self.seed_value = None
        self._restart = True

    def episode_starts(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """Mask (N,) of the envs whose episode starts at this observation."""
        n = obs.shape[0]
        if self.n_envs != n:
            self.n_envs = n
            self.rngs = env_generators(self.seed_value, n, self.rng, self.stream_salt())
            self._restart = True
        if self._restart:
            self._restart = False
            self.allocate(n)
            return np.ones(n, dtype=bool)
        t = info.get("t") if info else None
        if t is None:
            return np.zeros(n, dtype=bool)
        return np.asarray(t, dtype=np.float64).reshape(n) == 0.0

    def stream_salt(self) -> int:
        """The ``salt`` of this operator's streams (:func:`env_generators`): a digest of its
        class name, plus the number of operators of the same class it holds (a wrapper's inner,
        and theirs), so that a wrapper and the operators it wraps, reset with the same seed,
        draw different numbers, also when they are of one class (``noisy(inner=noisy(...))``)."""
        return zlib.crc32(type(self).__name__.encode()) + held_of_class(self, type(self))

    def allocate(self, n: int) -> None:
        """Create the per-env state arrays for a batch of n envs."""

    def start_episodes(self, mask: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        """Reset the state of the envs in ``mask`` at the first observation of an episode."""

    def step_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """Actions (N,) from the current state (episode starts already handled)."""
        raise NotImplementedError

    def act_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        starts = self.episode_starts(obs, info)
        if starts.any():
            self.start_episodes(starts, obs, info)
        return self.step_batch(obs, info)


def held(operator: Any) -> Iterator[Any]:
    """The operators ``operator`` holds directly: its attributes with ``act_batch``."""
    return (v for v in getattr(operator, "__dict__", {}).values() if hasattr(v, "act_batch"))


def held_of_class(operator: Any, cls: type, _seen: set[int] | None = None) -> int:
    """How many operators of class ``cls`` ``operator`` holds (:func:`held`), directly or
    through the operators it holds."""
    seen = set() if _seen is None else _seen
    count = 0
    for value in held(operator):
        if id(value) not in seen:
            seen.add(id(value))
            count += (type(value) is cls) + held_of_class(value, cls, seen)
    return count


class Wrapper(StatefulOperator):
    """An operator that transforms another one's actions (or what it sees).

    Args:
        inner: the wrapped operator (any object with ``act_batch(obs, info)``).
        seed: seed of this wrapper's own randomness (the inner operator keeps its own).
    """

    def __init__(self, inner: BaseOperator, seed: int | None = None) -> None:
        super().__init__(seed)
        if not hasattr(inner, "act_batch"):
            raise ValueError(f"inner={inner!r} is invalid: it has no act_batch(obs, info)")
        self.inner = inner

    def reset(self, seed: int | Sequence[int] | None = None) -> None:
        super().reset(seed)
        self.inner.reset(seed)

    def inner_actions(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The wrapped operator's deflections (N,), clipped to [-1, 1]."""
        actions = np.asarray(self.inner.act_batch(obs, info), dtype=np.float64)
        return np.clip(actions.reshape(obs.shape[0]), -1.0, 1.0)


def check_dt(dt: float) -> float:
    """The control period as a float; ValueError naming dt unless finite and > 0."""
    if not isinstance(dt, (int, float)) or not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt={dt!r} is invalid: must be a finite number > 0 (s)")
    return float(dt)


def check_range(name: str, value: float, low: float, high: float) -> float:
    """``value`` as a float; ValueError naming it unless low <= value <= high (and finite)."""
    if not isinstance(value, (int, float)) or not np.isfinite(value) or not low <= value <= high:
        raise ValueError(f"{name}={value!r} is invalid: must lie in [{low}, {high}]")
    return float(value)


class SingleEnvInfo(Mapping):
    """A single env's info dict seen as a batch of one: each value as an array of length 1,
    made when the key is first read (operators read a few keys of some thirty); nested dicts
    (``reward_terms``) are left out, and None becomes ``[[nan, nan]]`` (a missing goal point)."""

    __slots__ = ("_info", "_built")

    def __init__(self, info: Mapping[str, Any]) -> None:
        self._info = info
        self._built: dict[str, Any] = {}

    def __getitem__(self, key: str) -> Any:
        built = self._built.get(key, _MISSING)
        if built is not _MISSING:
            return built
        value = self._info[key]
        if isinstance(value, dict):
            raise KeyError(key)
        built = np.asarray([value]) if value is not None else np.full((1, 2), np.nan)
        self._built[key] = built
        return built

    def __iter__(self) -> Iterator[str]:
        return (key for key, value in self._info.items() if not isinstance(value, dict))

    def __len__(self) -> int:
        return sum(1 for _ in self)


_MISSING = object()


def batch_info_of(info: Mapping[str, Any] | None, single: bool, n: int) -> Mapping[str, Any]:
    """Info as arrays of length n (a single env's values wrapped, see :class:`SingleEnvInfo`)."""
    if not info:
        return {}
    if not single:
        return info
    return SingleEnvInfo(info)


def obstacle_slot(obs: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(clearance, bearing, radius) columns of the k-th nearest obstacle in a batch (k from 0);
    ValueError naming ``obstacles_observed`` when the observation reports fewer obstacles."""
    base = ObservationSpec.of(obs).obstacle(k)
    return obs[:, base], obs[:, base + 1], obs[:, base + 2]


def check_observation_length(obs: np.ndarray, expected: int, what: str) -> None:
    """Raise ValueError unless observations (..., d) have the length ``expected`` a trained
    policy takes; the message gives both as ``obstacles_observed`` counts."""
    size = int(np.shape(obs)[-1])
    if size == expected:
        return
    trained = _observed_count(expected)
    given = _observed_count(size)
    raise ValueError(
        f"{what} takes observations of length {expected} ({trained}); this env gives length "
        f"{size} ({given}): make the env with the obstacles_observed the policy was trained with"
    )


def _observed_count(size: int) -> str:
    try:
        return f"obstacles_observed={ObservationSpec.of(np.empty(size)).k_obstacles}"
    except ValueError:
        return "not a SharedControl observation"


def heading(obs: np.ndarray) -> np.ndarray:
    """Robot heading theta from the (cos, sin) features."""
    spec = ObservationSpec.of(obs)
    return np.arctan2(obs[:, spec.sin_theta], obs[:, spec.cos_theta])
