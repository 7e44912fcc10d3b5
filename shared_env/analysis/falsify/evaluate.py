"""Evaluation of candidates on the vector env, in this process or as Ray tasks."""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from shared_env.analysis.falsify.families import FAMILIES, FamilyPolicy
from shared_env.analysis.falsify.space import Candidate, SearchSpace
from shared_env.config import EnvConfig
from shared_env.model.theory import GuaranteeWarning
from shared_env.scenarios import Scenario
from shared_env.vector import SharedControlVectorEnv

#: Objective of a candidate without a start in M_s (a clearance no feasible episode reaches).
INFEASIBLE = 1.0e3
#: Most environments stepped in one batch.
MAX_BATCH = 1024


@dataclass(frozen=True)
class EvaluatorSpec:
    """What a batch evaluator needs (picklable, for remote workers)."""

    scenario: Scenario
    filter: Any
    config: dict[str, Any]
    seed: int
    samples: int | None
    horizon: float
    token: str = ""


class BatchEvaluator:
    """Evaluates candidates on a :class:`SharedControlVectorEnv`, one env per candidate."""

    def __init__(self, spec: EvaluatorSpec) -> None:
        self.spec = spec
        self.config = EnvConfig.from_mapping(spec.config)
        self.space = SearchSpace(spec.scenario, self.config, spec.seed, spec.samples)
        self.max_steps = max(
            1, min(self.config.max_steps, math.ceil(spec.horizon / self.config.dt))
        )
        self.env: SharedControlVectorEnv | None = None
        self.loaded: list[int] = []

    def _env(self, n: int) -> SharedControlVectorEnv:
        if self.env is None or self.env.num_envs < n:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", GuaranteeWarning)
                self.env = SharedControlVectorEnv(
                    n,
                    scenario=self.spec.scenario,
                    filter=self.spec.filter,
                    config=self.config,
                    parallel=False,
                )
            self.env.reset(seed=self.spec.seed)
            # Scenario sample loaded in each env (-1: the scenario itself, with random obstacles).
            self.loaded = [-1 if self.spec.scenario.random_obstacles else 0] * n
        return self.env

    def evaluate(
        self, family: str, start_kind: str, points: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Least clearance and episode length (steps) of each point; INFEASIBLE, 0 without start.

        The points stream through the env slots: a slot whose episode is over is reset with the
        next pending candidate at once, so short episodes do not wait for long ones.
        """
        points = np.atleast_2d(np.asarray(points, dtype=np.float64))
        n = points.shape[0]
        values = np.full(n, INFEASIBLE)
        steps = np.zeros(n, dtype=np.int64)
        candidates = [self.space.decode(family, start_kind, z) for z in points]
        pending = [i for i, c in enumerate(candidates) if c.start is not None]
        if not pending:
            return values, steps
        pending.reverse()
        env = self._env(min(len(pending), MAX_BATCH))
        m = env.num_envs
        policy = FamilyPolicy(family, np.zeros((m, FAMILIES[family])), self.config.dt)
        owner = np.full(m, -1, dtype=np.int64)
        least = np.full(m, np.inf)
        length = np.zeros(m, dtype=np.int64)
        entered = np.zeros(m, dtype=bool)
        obs, infos = self._load(
            env, policy, candidates, pending, owner, least, length, entered, np.ones(m, dtype=bool)
        )
        while (owner >= 0).any():
            actions = policy.act(obs, infos["zone"], infos["active_obstacle"], infos["theta_tilde"])
            obs, _, terminated, truncated, infos = env.step(actions[:, None])
            running = owner >= 0
            least = np.where(running, np.minimum(least, infos["step_clearance"]), least)
            length += running
            zone = infos["zone"]
            entered |= running & (zone == "danger")
            over = running & (
                terminated | truncated | (entered & (zone == "safe")) | (length >= self.max_steps)
            )
            if over.any():
                for slot in np.flatnonzero(over):
                    values[owner[slot]] = least[slot]
                    steps[owner[slot]] = length[slot]
                    owner[slot] = -1
                if pending:
                    obs, infos = self._load(
                        env, policy, candidates, pending, owner, least, length, entered, over
                    ) or (obs, infos)
        return values, steps

    def _load(
        self,
        env: SharedControlVectorEnv,
        policy: FamilyPolicy,
        candidates: list[Candidate],
        pending: list[int],
        owner: np.ndarray,
        least: np.ndarray,
        length: np.ndarray,
        entered: np.ndarray,
        free: np.ndarray,
    ) -> tuple[np.ndarray, dict[str, Any]] | None:
        """Reset free slots with pending candidates; the env's obs and infos after the resets."""
        result = None
        m = env.num_envs
        for slot in np.flatnonzero(free):
            if not pending:
                break
            index = pending.pop()
            candidate = candidates[index]
            mask = np.zeros(m, dtype=bool)
            mask[slot] = True
            seeds: list[int | None] = [None] * m
            seeds[slot] = candidate.seed
            options: dict[str, Any] = {"start": candidate.start, "reset_mask": mask}
            if self.loaded[slot] != candidate.sample:
                options["scenario"] = self.space.samples[candidate.sample]
                self.loaded[slot] = candidate.sample
            result = env.reset(seed=seeds, options=options)
            policy.restart(slot, candidate.parameters)
            owner[slot] = index
            least[slot] = np.inf
            length[slot] = 0
            entered[slot] = False
        return result


#: Evaluators of a worker process, by the token of the search they serve.
_REMOTE_EVALUATORS: dict[str, BatchEvaluator] = {}


def evaluate_remote(
    spec: EvaluatorSpec, family: str, start_kind: str, points: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Body of a remote task: evaluate ``points`` with the worker's evaluator for ``spec``."""
    evaluator = _REMOTE_EVALUATORS.get(spec.token)
    if evaluator is None:
        _REMOTE_EVALUATORS.clear()
        evaluator = _REMOTE_EVALUATORS[spec.token] = BatchEvaluator(spec)
    return evaluator.evaluate(family, start_kind, points)


class LocalEngine:
    """Evaluates each generation in this process."""

    def __init__(self, spec: EvaluatorSpec) -> None:
        self.evaluator = BatchEvaluator(spec)

    def evaluate(
        self, family: str, start_kind: str, points: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        return self.evaluator.evaluate(family, start_kind, points)

    def close(self) -> None:
        self.evaluator.env = None


def _project_root() -> str:
    return str(Path(__file__).resolve().parents[3])


class RayEngine:
    """Splits each generation into ``workers`` chunks evaluated as Ray tasks.

    Without ``address`` a local cluster with ``workers`` CPUs is started (and stopped by
    :meth:`close`), its workers given this project on PYTHONPATH.
    """

    def __init__(self, spec: EvaluatorSpec, workers: int, address: str | None = None) -> None:
        try:
            import ray
        except ImportError as error:
            raise ValueError(
                "engine='ray' is invalid here: Ray is not installed (pip install shared_env[ray])"
            ) from error
        self.ray = ray
        self.workers = max(1, int(workers))
        self.started = False
        if not ray.is_initialized():
            if address is None:
                path = os.pathsep.join(
                    p for p in (_project_root(), os.environ.get("PYTHONPATH")) if p
                )
                ray.init(
                    num_cpus=self.workers,
                    include_dashboard=False,
                    log_to_driver=False,
                    runtime_env={"env_vars": {"PYTHONPATH": path, "NUMBA_NUM_THREADS": "1"}},
                )
            else:
                ray.init(address=address, log_to_driver=False)
            self.started = True
        self.spec_ref = ray.put(spec)
        self.task = ray.remote(num_cpus=1)(evaluate_remote)

    def evaluate(
        self, family: str, start_kind: str, points: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        chunks = np.array_split(points, min(self.workers, len(points)))
        refs = [self.task.remote(self.spec_ref, family, start_kind, c) for c in chunks]
        results = self.ray.get(refs)
        return (
            np.concatenate([r[0] for r in results]),
            np.concatenate([r[1] for r in results]),
        )

    def close(self) -> None:
        if self.started:
            self.ray.shutdown()
            self.started = False
