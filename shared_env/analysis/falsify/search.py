"""The search: budget split over (family, start kind), one optimiser each."""

from __future__ import annotations

import importlib.util
import math
import os
import time
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from shared_env.analysis.falsify.evaluate import (
    INFEASIBLE,
    EvaluatorSpec,
    LocalEngine,
    RayEngine,
)
from shared_env.analysis.falsify.families import FAMILIES
from shared_env.analysis.falsify.optimise import METHODS, OPTIMISERS, CEMSearch, CMASearch
from shared_env.analysis.falsify.result import FalsificationResult, FamilyResult
from shared_env.analysis.falsify.space import START_DIMENSIONS, START_KINDS, SearchSpace
from shared_env.assembly import resolve_config
from shared_env.config import EnvConfig
from shared_env.env import SharedControlEnv
from shared_env.filters import SafetyFilter
from shared_env.model.theory import GuaranteeWarning, check_guarantees
from shared_env.scenarios import Scenario, make_scenario

ENGINES = ("local", "ray")
#: Default episode length cap (s).
HORIZON = 20.0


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
        engine: "local" (this process, one thread: on a shared machine numba's threads cost
            more than they give at these batch sizes) or "ray" (each generation split over
            ``workers`` Ray tasks; ``address`` of a running cluster).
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
