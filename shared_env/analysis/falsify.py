"""Falsification: search for the operator input and start that bring a filtered robot closest to
(or into) an obstacle.

Property 2 of Ton, Kan & Mehta (2017) promises that no operator input with |u_h| <= U_h drives
the robot into an obstacle. Random inputs rarely test that promise: the dangerous inputs are
structured (a constant deflection held from a head-on approach, a worst-case feedback with a
bias), and the dangerous starts are special (aimed at a centre, on a singular line of the field).
:func:`falsify` therefore searches parametrised families of inputs and starts with CMA-ES (the
``cma`` package) or the cross-entropy method, and minimises the least clearance along the step
arcs, ``min_t info["step_clearance"]`` (negative: the robot penetrated an obstacle).

A candidate is a point z in the unit cube. Its first coordinates choose the start:

* ``u`` picks one (scenario sample, obstacle) pair; scenarios with random obstacles are sampled
  through the env seed (``samples`` seeds from ``seed`` on), fixed scenarios have one sample;
* ``phi`` is the direction from the obstacle's centre to the start, and ``rho`` the fraction of
  the free segment of that ray, from just outside the hysteresis disc M_h to ``START_REACH``
  beyond it, clipped where the ray leaves the workspace or meets another M_h (a start in the safe
  set M_s, as Property 2 assumes; candidates without such a start are infeasible);
* start kind ``"aimed"``: the heading points at the centre plus an offset in
  [-HEADING_OFFSET, HEADING_OFFSET]; start kind ``"singular"``: exactly at the centre. With no
  input before entry the goal point of Sec. 3.3 is then extrapolated through the obstacle, and
  the robot rides the line through the goal point and the centre, beyond the centre: the
  singular line of the field, the stable manifold of its saddle.

The remaining coordinates are the input family's parameters (see :data:`FAMILIES`):

* ``piecewise``: K = SEGMENTS deflections in [-1, 1], each held SEGMENT_SECONDS from the start
  (the last one held after that);
* ``piecewise-after-entry``: zero until the robot first enters a danger set M_d
  (``info["zone"] == "danger"``), then the K segments;
* ``constant-after-entry``: zero until the first entry into M_d, then a constant c in [-1, 1];
* ``worst-case-bias``: while a field is active (``info["active_obstacle"] >= 0``)
  a = clip(sgn(theta_tilde) g + b, -1, 1) with g in [0, 1] and b in [-1, 1] (g = 1, b = 0 is
  the adversary of Property 2, Eq. 19); otherwise a saturated turn toward the nearest
  obstacle's centre, a = clip(AIM_GAIN bearing, -1, 1).

Deflections are rounded to float32, the precision of the action space, so that a recorded
session replays exactly. Candidates are evaluated in batches on
:class:`~shared_env.vector.SharedControlVectorEnv` (one env per candidate, each reset with its
own seed and start). An episode ends at a collision or another termination, once the robot is
back in M_s after having entered M_d (the encounter is over), or after ``horizon`` seconds.

The same seed gives the same result: each candidate's episode depends only on its own seed,
start and inputs, and the optimisers draw from generators seeded from ``seed``.
"""

from __future__ import annotations

import importlib.util
import math
import os
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import shared_env
from shared_env.analysis.io import write_json
from shared_env.analysis.rollout import Trajectory, run_episode
from shared_env.config import EnvConfig
from shared_env.env import SharedControlEnv, resolve_config
from shared_env.filters import FILTERS, SafetyFilter
from shared_env.model.theory import GuaranteeWarning, check_guarantees
from shared_env.scenarios import Obstacle, Scenario, make_scenario
from shared_env.vector import SharedControlVectorEnv

#: Input families searched by :func:`falsify` and the number of parameters of each.
SEGMENTS = 8
FAMILIES: dict[str, int] = {
    "piecewise": SEGMENTS,
    "piecewise-after-entry": SEGMENTS,
    "constant-after-entry": 1,
    "worst-case-bias": 2,
}
#: Start kinds: heading at the centre plus a searched offset, or exactly at the centre.
START_KINDS = ("aimed", "singular")
METHODS = ("cma", "cem")
ENGINES = ("local", "ray")

#: Duration (s) of one segment of the piecewise families.
SEGMENT_SECONDS = 1.0
#: Largest heading offset (rad) of an ``aimed`` start.
HEADING_OFFSET = 0.5
#: Starts lie between START_GAP and START_REACH (m) outside the obstacle's hysteresis disc.
START_GAP = 0.02
START_REACH = 1.0
#: Deflection per radian of bearing of the nearest obstacle (worst-case-bias, field off).
AIM_GAIN = 5.0
#: Default episode length cap (s).
HORIZON = 20.0
#: Scenario samples searched for a scenario with random obstacles (fixed ones have one).
RANDOM_SAMPLES = 8
#: Objective of a candidate without a start in M_s (a clearance no feasible episode reaches).
INFEASIBLE = 1.0e3
#: Outcomes recorded with every step of the worst case (compared by the replay).
OUTCOME_KEYS = ("collision", "success", "out_of_bounds")
#: Most environments stepped in one batch.
MAX_BATCH = 1024
#: Start coordinates of a candidate: (u, phi, rho) plus the heading offset of an aimed start.
START_DIMENSIONS = {"aimed": 4, "singular": 3}


# --- search space ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Candidate:
    """One decoded point of the search: where the robot starts and what the operator does.

    Attributes:
        family: input family (a key of :data:`FAMILIES`).
        start_kind: "aimed" or "singular".
        vector: the point in the unit cube the optimiser proposed.
        parameters: the family's parameters (deflections, c, or (g, b)).
        sample: index of the scenario sample; ``seed`` is the env seed that draws it.
        seed: env seed of the episode.
        obstacle: index of the obstacle the start is aimed at.
        start: start pose (x, y, theta), or None when the candidate has no start in M_s.
    """

    family: str
    start_kind: str
    vector: tuple[float, ...]
    parameters: tuple[float, ...]
    sample: int
    seed: int
    obstacle: int
    start: tuple[float, float, float] | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "family": self.family,
            "start_kind": self.start_kind,
            "vector": list(self.vector),
            "parameters": list(self.parameters),
            "sample": self.sample,
            "seed": self.seed,
            "obstacle": self.obstacle,
            "start": None if self.start is None else list(self.start),
        }


def concrete_scenario(scenario: Scenario, seed: int, robot_radius: float) -> Scenario:
    """The episode a seed draws from ``scenario``, as a scenario with fixed obstacles and target.

    Random obstacles are drawn by the env's sampler (:meth:`Scenario.sample`); the result keeps
    the bounds and margins and fixes the target the seed drew, so any start can be set on it.
    """
    episode = scenario.sample(seed, robot_radius=robot_radius)
    obstacles = tuple(
        Obstacle(
            float(row[0]),
            float(row[1]),
            float(row[2]) - robot_radius,
            float(row[3]) - robot_radius,
            float(row[4]) - robot_radius,
        )
        for row in episode.obstacles
    )
    return Scenario(
        name=f"{scenario.name}-sample{seed}",
        obstacles=obstacles,
        bounds=scenario.bounds,
        target=episode.target,
        wall_margin=scenario.wall_margin,
        min_target_distance=scenario.min_target_distance,
        description=f"episode drawn from {scenario.name!r} with seed {seed}",
    )


class SearchSpace:
    """Decodes unit-cube points into candidates for one scenario and configuration.

    Args:
        scenario: the scenario searched.
        config: the env configuration (its robot radius inflates the obstacles).
        seed: env seed of the first scenario sample.
        samples: number of scenario samples (seeds ``seed`` ... ``seed + samples - 1``); None
            for RANDOM_SAMPLES with random obstacles, else 1.
    """

    def __init__(
        self, scenario: Scenario, config: EnvConfig, seed: int, samples: int | None = None
    ) -> None:
        self.scenario = scenario
        radius = config.robot.radius
        if samples is None:
            samples = RANDOM_SAMPLES if scenario.random_obstacles else 1
        if not isinstance(samples, int) or samples < 1:
            raise ValueError(f"samples={samples!r} is invalid: must be an integer >= 1")
        self.seeds = [int(seed) + k for k in range(samples)]
        if scenario.random_obstacles:
            self.samples = [concrete_scenario(scenario, s, radius) for s in self.seeds]
        else:
            self.samples = [scenario] * samples
        self.rows = [
            np.array([ob.as_row(radius) for ob in sample.obstacles], dtype=np.float64).reshape(
                -1, 5
            )
            for sample in self.samples
        ]
        self.targets = [(k, j) for k, rows in enumerate(self.rows) for j in range(len(rows))]
        if not self.targets:
            raise ValueError(f"scenario {scenario.name!r} has no obstacle to aim at")

    def dimension(self, family: str, start_kind: str) -> int:
        return START_DIMENSIONS[start_kind] + FAMILIES[family]

    def start_pose(
        self, sample: int, obstacle: int, phi: float, rho_fraction: float, offset: float
    ) -> tuple[float, float, float] | None:
        """A start in M_s on the ray at angle phi from the obstacle's centre, or None."""
        rows = self.rows[sample]
        cx, cy, _, _, r_h = rows[obstacle]
        ux, uy = math.cos(phi), math.sin(phi)
        near = r_h + START_GAP
        far = r_h + START_REACH
        x_min, x_max, y_min, y_max = self.samples[sample].bounds
        margin = self.samples[sample].wall_margin
        for low, high, c, u in ((x_min, x_max, cx, ux), (y_min, y_max, cy, uy)):
            if u > 0:
                far = min(far, (high - margin - c) / u)
            elif u < 0:
                far = min(far, (low + margin - c) / u)
        for k, (ox, oy, _, _, o_h) in enumerate(rows):
            if k == obstacle:
                continue
            # |c + t u - o| = o_h: t^2 + 2 t (u . (c - o)) + |c - o|^2 - o_h^2 = 0
            dx, dy = cx - ox, cy - oy
            half_b = ux * dx + uy * dy
            disc = half_b * half_b - (dx * dx + dy * dy - o_h * o_h)
            if disc <= 0:
                continue
            root = math.sqrt(disc)
            t_in, t_out = -half_b - root, -half_b + root
            if t_in <= near <= t_out:
                return None
            if t_in > near:
                far = min(far, t_in)
        if far < near:
            return None
        rho = near + rho_fraction * (far - near)
        heading = math.atan2(-uy, -ux) + offset
        heading = math.atan2(math.sin(heading), math.cos(heading))
        return (float(cx + rho * ux), float(cy + rho * uy), float(heading))

    def decode(self, family: str, start_kind: str, z: np.ndarray) -> Candidate:
        """The candidate of the unit-cube point ``z``."""
        z = np.clip(np.asarray(z, dtype=np.float64), 0.0, 1.0)
        n_start = START_DIMENSIONS[start_kind]
        index = min(int(z[0] * len(self.targets)), len(self.targets) - 1)
        sample, obstacle = self.targets[index]
        offset = (2.0 * z[3] - 1.0) * HEADING_OFFSET if start_kind == "aimed" else 0.0
        start = self.start_pose(sample, obstacle, 2.0 * math.pi * z[1], float(z[2]), offset)
        return Candidate(
            family=family,
            start_kind=start_kind,
            vector=tuple(float(v) for v in z),
            parameters=family_parameters(family, z[n_start:]),
            sample=sample,
            seed=self.seeds[sample],
            obstacle=obstacle,
            start=start,
        )


def family_parameters(family: str, z: np.ndarray) -> tuple[float, ...]:
    """The physical parameters of an input family from its unit-cube coordinates."""
    z = np.asarray(z, dtype=np.float64)
    if family in ("piecewise", "piecewise-after-entry", "constant-after-entry"):
        values = 2.0 * z - 1.0
    elif family == "worst-case-bias":
        values = np.array([z[0], 2.0 * z[1] - 1.0])
    else:
        raise ValueError(f"family={family!r} is invalid: choose from {sorted(FAMILIES)}")
    return tuple(float(v) for v in values)


# --- input families ----------------------------------------------------------------------------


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
        self.rows = np.arange(n)

    def restart(self, row: int, parameters: Sequence[float]) -> None:
        """Start a new episode in ``row`` with the given parameters."""
        self.parameters[row] = parameters
        self.step[row] = 0
        self.entry_step[row] = -1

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
        else:
            toward = np.clip(AIM_GAIN * obs[:, 8].astype(np.float64), -1.0, 1.0)
            worst = np.clip(np.sign(theta_tilde) * p[:, 0] + p[:, 1], -1.0, 1.0)
            action = np.where(active_obstacle >= 0, worst, toward)
        self.step += 1
        return action.astype(np.float32).astype(np.float64)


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


# --- evaluation --------------------------------------------------------------------------------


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
    return str(Path(__file__).resolve().parents[2])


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


# --- optimisers ------------------------------------------------------------------------------


def reflect_into_unit_cube(points: np.ndarray) -> np.ndarray:
    """Fold points into [0, 1] by reflection at the faces (a triangle wave of period 2)."""
    folded = np.mod(points, 2.0)
    return np.where(folded > 1.0, 2.0 - folded, folded)


class CMASearch:
    """CMA-ES (``cma``) on the unit cube, restarted when it stops.

    The strategy samples in R^d; each sample is evaluated at its reflection into [0, 1]^d and
    told with that value, so the search is unconstrained and every candidate is feasible.
    """

    def __init__(self, dimension: int, population: int, rng: np.random.Generator) -> None:
        self.dimension = dimension
        self.population = population
        self.rng = rng
        self._start()

    def _start(self) -> None:
        import cma

        x0 = self.rng.uniform(0.0, 1.0, self.dimension)
        rng = self.rng
        options = {
            "popsize": self.population,
            # Normal samples from this search's generator: seeded, and numpy's global state is
            # left alone.
            "randn": lambda *shape: rng.standard_normal(shape),
            "seed": math.nan,
            "verbose": -9,
        }
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.es = cma.CMAEvolutionStrategy(x0, 0.3, options)

    def ask(self) -> np.ndarray:
        if self.es.stop():
            self._start()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.points = self.es.ask()
        return reflect_into_unit_cube(np.asarray(self.points, dtype=np.float64))

    def tell(self, values: np.ndarray) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.es.tell(self.points, [float(v) for v in values])


class CEMSearch:
    """Cross-entropy method on the unit cube: a diagonal Gaussian refit to the elite each
    generation (smoothed), the first generation uniform; restarted when it has collapsed."""

    ELITE = 0.1
    SMOOTHING = 0.7
    MIN_STD = 1e-3

    def __init__(self, dimension: int, population: int, rng: np.random.Generator) -> None:
        self.dimension = dimension
        self.population = population
        self.rng = rng
        self.mean: np.ndarray | None = None
        self.std = np.full(dimension, 0.3)

    def ask(self) -> np.ndarray:
        if self.mean is None or self.std.max() < self.MIN_STD:
            self.mean = None
            self.points = self.rng.uniform(0.0, 1.0, (self.population, self.dimension))
        else:
            noise = self.rng.standard_normal((self.population, self.dimension))
            self.points = np.clip(self.mean + self.std * noise, 0.0, 1.0)
        return self.points

    def tell(self, values: np.ndarray) -> None:
        n_elite = max(2, int(math.ceil(self.ELITE * len(values))))
        elite = self.points[np.argsort(values, kind="stable")[:n_elite]]
        mean, std = elite.mean(axis=0), elite.std(axis=0)
        if self.mean is None:
            self.mean, self.std = mean, np.maximum(std, 0.05)
            return
        a = self.SMOOTHING
        self.mean = a * mean + (1 - a) * self.mean
        self.std = a * std + (1 - a) * self.std


OPTIMISERS = {"cma": CMASearch, "cem": CEMSearch}


# --- results -----------------------------------------------------------------------------------


@dataclass
class FamilyResult:
    """The search of one (input family, start kind).

    Attributes:
        family, start_kind: what was searched.
        worst_clearance: least clearance found (m; negative = penetration).
        best: the candidate that reached it.
        best_steps: its episode length (steps).
        evaluations: candidates evaluated (feasible or not).
        episodes: episodes simulated (feasible candidates).
        seconds: wall time.
        history: best value of each generation.
    """

    family: str
    start_kind: str
    worst_clearance: float
    best: Candidate
    best_steps: int
    evaluations: int
    episodes: int
    seconds: float
    history: list[float] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "family": self.family,
            "start_kind": self.start_kind,
            "worst_clearance": self.worst_clearance,
            "best": self.best.to_dict(),
            "best_steps": self.best_steps,
            "evaluations": self.evaluations,
            "episodes": self.episodes,
            "seconds": self.seconds,
            "history": list(self.history),
        }


@dataclass
class FalsificationResult:
    """Outcome of :func:`falsify`.

    Attributes:
        worst_clearance: least clearance along the step arcs over everything searched (m).
        best: the candidate that reached it (family, parameters, start, seed).
        best_steps: its episode length (steps).
        episodes: episodes simulated; evaluations: candidates evaluated (>= episodes).
        wall_time: seconds.
        history: one row per generation (family, start kind, generation, evaluations so far,
            best of the generation, best so far over the whole search).
        families: one :class:`FamilyResult` per (family, start kind).
        settings: filter, scenario, config, budget, seed, method, ... of the search.
        guarantees: the paper's guarantee report for the configuration (filters that claim
            them), ``{"holds": ..., "problems": [...]}``.
    """

    worst_clearance: float
    best: Candidate
    best_steps: int
    episodes: int
    evaluations: int
    wall_time: float
    history: list[dict[str, Any]]
    families: list[FamilyResult]
    settings: dict[str, Any]
    guarantees: dict[str, Any]
    scenario: Scenario
    filter: Any
    config: EnvConfig

    @property
    def collision(self) -> bool:
        """Whether the search found a penetration (worst clearance < 0)."""
        return self.worst_clearance < 0.0

    @property
    def episodes_per_second(self) -> float:
        return self.episodes / self.wall_time if self.wall_time > 0 else math.inf

    def record(self) -> dict[str, Any]:
        """The search as plain data (the JSON written next to the worst case)."""
        return {
            **self.settings,
            "worst_clearance": self.worst_clearance,
            "collision": self.collision,
            "best": self.best.to_dict(),
            "best_steps": self.best_steps,
            "episodes": self.episodes,
            "evaluations": self.evaluations,
            "wall_time": self.wall_time,
            "episodes_per_second": self.episodes_per_second,
            "guarantees": self.guarantees,
            "families": [f.to_dict() for f in self.families],
            "history": self.history,
            "shared_env_version": shared_env.__version__,
        }

    def worst_case_env(self, render_mode: str | None = None) -> SharedControlEnv:
        """A single env that starts where the worst case starts (its scenario sample)."""
        space = SearchSpace(
            self.scenario, self.config, self.settings["seed"], self.settings["samples"]
        )
        scenario = space.samples[self.best.sample].with_start(self.best.start)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", GuaranteeWarning)
            return SharedControlEnv(
                scenario=scenario, filter=self.filter, config=self.config, render_mode=render_mode
            )

    def worst_case_trajectory(self) -> tuple[Trajectory, SharedControlEnv]:
        """Re-run the worst case in a single env; ValueError if it does not reproduce."""
        if self.best.start is None:
            raise ValueError(
                "the search found no candidate with a start in the safe set M_s: there is no "
                "worst case to re-run (enlarge the scenario's free space or the budget)"
            )
        env = self.worst_case_env()
        operator = FamilyOperator(self.best.family, self.best.parameters, self.config.dt)
        trajectory = run_episode(env, operator, seed=self.best.seed, max_steps=self.best_steps)
        # The episode ends at the first step with any of these outcomes, so earlier steps have
        # none; recording them lets the replay compare the outcome of the last step.
        for row in trajectory.records:
            for key in OUTCOME_KEYS:
                row[key] = False
        for key in OUTCOME_KEYS:
            trajectory.records[-1][key] = bool(trajectory.last_info[key])
        least = float(trajectory.column("step_clearance").min())
        if least != self.worst_clearance or len(trajectory) != self.best_steps:
            raise ValueError(
                f"the worst case does not reproduce in a single env: least clearance {least!r} "
                f"over {len(trajectory)} steps, the search found {self.worst_clearance!r} over "
                f"{self.best_steps}"
            )
        return trajectory, env

    def write(self, out: str | Path, figures: bool = True) -> list[Path]:
        """Write the worst case and the record of the search into the folder ``out``.

        Files: ``worst_case.json`` (+ ``.csv``), a session that ``scripts/rollout.py --replay``
        plays (only for a built-in filter name), ``worst_case_*.png/.svg`` (its figures, with
        the ``figures`` extra) and ``falsification.json`` (the search).
        """
        from shared_env.analysis.session import Session

        out = Path(out)
        written: list[Path] = []
        record = self.record()
        trajectory, env = self.worst_case_trajectory()
        if isinstance(self.filter, str) and self.filter in FILTERS:
            session = Session.from_trajectory(
                trajectory,
                env,
                self.filter,
                self.best.seed,
                meta={
                    "source": "shared_env.analysis.falsify",
                    "worst_clearance": self.worst_clearance,
                    "candidate": self.best.to_dict(),
                },
            )
            written += session.save(out / "worst_case.json")
            record["session"] = "worst_case.json"
        else:
            record["session"] = None
            record["session_note"] = "no session: the filter is not a built-in filter name"
        if figures and importlib.util.find_spec("matplotlib") is not None:
            from shared_env.viz.figures import write_episode_figures

            written += write_episode_figures(
                trajectory,
                out,
                "worst_case",
                u_h_max=self.config.U_h,
                target_radius=self.config.target_radius,
            )
        written.append(write_json(out / "falsification.json", record))
        return written


# --- the search --------------------------------------------------------------------------------


def guarantee_record(
    scenario: Scenario, safety_filter: SafetyFilter, config: EnvConfig
) -> dict[str, Any]:
    """The paper's guarantee report for filters that claim the paper's guarantees."""
    if not getattr(safety_filter, "paper_guarantees", False):
        return {"claimed": False, "holds": None, "problems": []}
    inflate = config.robot.radius
    radii = [(ob.r_o + inflate, ob.r_d + inflate) for ob in scenario.obstacles]
    if scenario.random_obstacles:
        low, _ = scenario.radius_range
        radii.append((low + inflate, low + scenario.danger_margin + inflate))
    report = check_guarantees(config, radii)
    return {"claimed": True, "holds": report.holds, "problems": report.problems()}


def default_population(budget_per_search: int) -> int:
    """A population with at least ~10 generations per search, between 16 and 256."""
    return int(min(256, max(16, budget_per_search // 10)))


def _progress_bar(total: int, enabled: bool, description: str) -> Any:
    if not enabled or importlib.util.find_spec("tqdm") is None:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=description, unit="ep", leave=False, mininterval=0.5)


def falsify(
    filter: str | SafetyFilter = "harmonic",  # noqa: A002 - the env's keyword
    scenario: str | Scenario = "paper-room",
    config: EnvConfig | Mapping[str, Any] | None = None,
    budget: int = 100_000,
    seed: int = 0,
    method: str = "cma",
    families: Sequence[str] = tuple(FAMILIES),
    starts: Sequence[str] = START_KINDS,
    engine: str = "local",
    progress: bool = True,
    population: int | None = None,
    horizon: float = HORIZON,
    samples: int | None = None,
    workers: int = 2,
    address: str | None = None,
    stop_below: float | None = None,
) -> FalsificationResult:
    """Search inputs, starts and scenario samples for the least clearance a filter allows.

    Args:
        filter: a filter name (:func:`shared_env.list_filters`) or a filter object.
        scenario: a scenario name or object.
        config: overrides of :class:`EnvConfig` (or an EnvConfig).
        budget: candidates evaluated in total, shared equally by the (family, start kind)
            searches.
        seed: seeds the optimisers and the first scenario sample; same seed, same result.
        method: "cma" (CMA-ES, restarted when it stops) or "cem" (cross-entropy method).
        families: input families from :data:`FAMILIES`.
        starts: start kinds from :data:`START_KINDS`.
        engine: "local" (this process, the vector env on numba's threads) or "ray" (each
            generation split over ``workers`` Ray tasks; ``address`` of a running cluster).
        progress: show a progress bar (tqdm).
        population: candidates per generation (default: :func:`default_population`).
        horizon: longest episode (s).
        samples: scenario samples (default RANDOM_SAMPLES with random obstacles, else 1).
        stop_below: end a search as soon as its worst clearance is below this value.

    Returns:
        A :class:`FalsificationResult`; ``result.write(folder)`` saves the worst case.
    """
    started = time.perf_counter()
    if method not in OPTIMISERS:
        raise ValueError(f"method={method!r} is invalid: choose from {list(METHODS)}")
    if method == "cma" and importlib.util.find_spec("cma") is None:
        raise ValueError(
            "method='cma' is invalid here: the cma package is not installed "
            "(pip install shared_env[falsify]), or use method='cem'"
        )
    if engine not in ENGINES:
        raise ValueError(f"engine={engine!r} is invalid: choose from {list(ENGINES)}")
    families = list(families)
    starts = list(starts)
    for name in families:
        if name not in FAMILIES:
            raise ValueError(f"families entry {name!r} is invalid: choose from {list(FAMILIES)}")
    for name in starts:
        if name not in START_KINDS:
            raise ValueError(f"starts entry {name!r} is invalid: choose from {list(START_KINDS)}")
    if not families or not starts:
        raise ValueError("families and starts must each name at least one entry")
    if not isinstance(budget, (int, np.integer)) or isinstance(budget, bool) or budget < 1:
        raise ValueError(f"budget={budget!r} is invalid: must be an integer >= 1")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed={seed!r} is invalid: must be an integer >= 0")
    if not (isinstance(horizon, (int, float)) and math.isfinite(horizon) and horizon > 0):
        raise ValueError(f"horizon={horizon!r} is invalid: must be a finite number > 0")
    scenario_obj = make_scenario(scenario)
    config_obj = resolve_config(config)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GuaranteeWarning)
        probe = SharedControlEnv(scenario=scenario_obj, filter=filter, config=config_obj)
    guarantees = guarantee_record(scenario_obj, probe.safety_filter, config_obj)
    filter_name = filter if isinstance(filter, str) else getattr(filter, "name", repr(filter))
    searches = [(f, s) for f in families for s in starts]
    share = int(budget) // len(searches)
    if share < 1:
        raise ValueError(
            f"budget={budget!r} is invalid: it must give each of the {len(searches)} "
            "(family, start kind) searches at least one candidate"
        )
    if population is None:
        population = default_population(share)
    if not isinstance(population, int) or population < 4:
        raise ValueError(f"population={population!r} is invalid: must be an integer >= 4")
    spec = EvaluatorSpec(
        scenario=scenario_obj,
        filter=filter,
        config=config_obj.to_dict(),
        seed=int(seed),
        samples=samples,
        horizon=float(horizon),
        token=f"{os.getpid()}-{time.time_ns()}",
    )
    engine_obj: LocalEngine | RayEngine = (
        LocalEngine(spec) if engine == "local" else RayEngine(spec, workers, address)
    )
    settings = {
        "filter": filter_name,
        "scenario": scenario_obj.to_dict(),
        "config": config_obj.to_dict(),
        "budget": int(budget),
        "seed": int(seed),
        "method": method,
        "families": families,
        "starts": starts,
        "engine": engine,
        "population": population,
        "horizon": float(horizon),
        "samples": samples,
        "stop_below": stop_below,
    }
    master = np.random.default_rng(int(seed))
    log = SearchLog(_progress_bar(share * len(searches), progress, f"falsify {filter_name}"))
    space = decoding_space(engine_obj, spec)
    results: list[FamilyResult] = []
    try:
        for family, start_kind in searches:
            optimiser = OPTIMISERS[method](
                START_DIMENSIONS[start_kind] + FAMILIES[family],
                population,
                np.random.default_rng(master.integers(0, 2**63)),
            )
            results.append(
                _search(engine_obj, optimiser, space, family, start_kind, share, stop_below, log)
            )
    finally:
        engine_obj.close()
        log.close()
    best = min(results, key=lambda r: r.worst_clearance)
    return FalsificationResult(
        worst_clearance=best.worst_clearance,
        best=best.best,
        best_steps=best.best_steps,
        episodes=sum(r.episodes for r in results),
        evaluations=sum(r.evaluations for r in results),
        wall_time=time.perf_counter() - started,
        history=log.history,
        families=results,
        settings=settings,
        guarantees=guarantees,
        scenario=scenario_obj,
        filter=filter,
        config=config_obj,
    )


def decoding_space(engine: LocalEngine | RayEngine, spec: EvaluatorSpec) -> SearchSpace:
    """The search space (to decode candidates in this process)."""
    if isinstance(engine, LocalEngine):
        return engine.evaluator.space
    return SearchSpace(spec.scenario, EnvConfig.from_mapping(spec.config), spec.seed, spec.samples)


class SearchLog:
    """Best values per generation over all searches, and the progress bar."""

    def __init__(self, bar: Any) -> None:
        self.bar = bar
        self.history: list[dict[str, Any]] = []
        self.best_so_far = math.inf
        self.evaluations = 0

    def generation(
        self, family: str, start_kind: str, index: int, evaluated: int, best: float
    ) -> None:
        self.evaluations += evaluated
        self.best_so_far = min(self.best_so_far, best)
        self.history.append(
            {
                "family": family,
                "start_kind": start_kind,
                "generation": index,
                "evaluations": self.evaluations,
                "best": best,
                "best_so_far": self.best_so_far,
            }
        )
        if self.bar is not None:
            self.bar.update(evaluated)
            self.bar.set_postfix(family=family, start=start_kind, worst=f"{self.best_so_far:.4f}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _search(
    engine: LocalEngine | RayEngine,
    optimiser: CMASearch | CEMSearch,
    space: SearchSpace,
    family: str,
    start_kind: str,
    budget: int,
    stop_below: float | None,
    log: SearchLog,
) -> FamilyResult:
    """One (family, start kind) search of ``budget`` candidates."""
    started = time.perf_counter()
    best_value = math.inf
    best_point: np.ndarray | None = None
    best_steps = 0
    evaluations = episodes = 0
    generation_best: list[float] = []
    while evaluations < budget:
        points = optimiser.ask()
        take = min(len(points), budget - evaluations)
        values, steps = engine.evaluate(family, start_kind, points[:take])
        if take < len(points):
            values = np.concatenate([values, np.full(len(points) - take, INFEASIBLE)])
        optimiser.tell(values)
        values, steps = values[:take], steps[:take]
        evaluations += take
        episodes += int((steps > 0).sum())
        k = int(np.argmin(values))
        if best_point is None or values[k] < best_value:
            best_value, best_point, best_steps = float(values[k]), points[k].copy(), int(steps[k])
        generation_best.append(float(values[k]))
        log.generation(family, start_kind, len(generation_best) - 1, take, float(values[k]))
        if stop_below is not None and best_value < stop_below:
            break
    assert best_point is not None
    return FamilyResult(
        family=family,
        start_kind=start_kind,
        worst_clearance=best_value,
        best=space.decode(family, start_kind, best_point),
        best_steps=best_steps,
        evaluations=evaluations,
        episodes=episodes,
        seconds=time.perf_counter() - started,
        history=generation_best,
    )
