"""Sweeps of safety filters x operators x scenarios x configurations x seeds, locally or on Ray.

A :class:`Sweep` is plain data: the filters (names of :data:`shared_env.filters.FILTERS`), the
operators (names the caller's ``operator_factory`` understands), the scenarios (names of
:data:`shared_env.scenarios.SCENARIOS`, optionally with a named start: ``"paper-single:Z2"``),
the seeds, base configuration overrides, named configuration *variants* (``{"dt=0.1": {"dt":
0.1}, "rate limit": {"robot.omega_max": 1.0}}``, each run on its own) and config axes
(``{"dt": (0.02, 0.05), "k_a2": (0.2, 1.2)}``, crossed; any key
:class:`~shared_env.config.EnvConfig` accepts). The product of everything but the seeds is the
list of *cells*; a cell runs all seeds in one process, as one vector env where the operator
allows it (:func:`cell_episodes`: the same episodes as a single env per seed), and yields one
row per episode (:func:`run_cell`): the cell's coordinates, every metric of the registry
:data:`shared_env.analysis.metrics.METRICS` (the measured filter time per step included) and
whether the paper's guarantees hold for that filter and configuration (``guarantees_hold``).

:func:`run_sweep` writes, under one output folder::

    config.json           the sweep and the resolved configuration of every cell
    cells/<key>.json      the rows of one finished cell (written atomically as it finishes)
    episodes.parquet      all rows (and episodes.csv), merged from the cell files
    summary.md, summary.csv, summary.png, tradeoff.png   see :mod:`shared_env.analysis.report`

A cell's key hashes everything that determines its rows, the metric set included, so re-running
an interrupted sweep loads the finished cells and runs only the others; changing the sweep or
the metrics changes the keys of the cells it affects. A cell file records the number of rows
it must hold and a checksum of them; a file that does not match (:func:`cell_file_problem`) is
run again with a :class:`CellFileWarning`. Engines: ``"local"`` (a process pool, both cores by
default, whose workers end with the sweep's process however it ends and, after the cells, draw
the report's two figures; one worker runs in-process) and ``"ray"`` (a local Ray cluster, or
``address=`` for a running one); both run the same :func:`run_cell`, so rows are identical for
the same seeds except the timing column.

Operators live in the ``agents`` package, which ``shared_env`` never imports: the caller passes
``operator_factory(name, config) -> operator``, which must build the operator for the cell's
configuration (``scripts/benchmark.py`` passes ``agents.make_operator(name, config=config)``, so
operators get the cell's dt and U_h). It must be picklable (a module-level function) for the
local engine.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import itertools
import json
import math
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from shared_env.analysis.io import atomic_write_bytes, remove_outputs, write_json
from shared_env.analysis.metrics import (
    CELL_COLUMNS,
    METRICS,
    VARIANT_COLUMN,
    episode_metrics,
    metric_set_signature,
    timing_metrics,
)
from shared_env.analysis.rollout import run_batch_episodes, run_episode
from shared_env.config import EnvConfig
from shared_env.env import SharedControlEnv
from shared_env.filters import FILTERS, make_filter
from shared_env.filters.base import RobotState
from shared_env.model.theory import check_guarantees
from shared_env.scenarios import Episode, Scenario, make_scenario
from shared_env.vector import SharedControlVectorEnv

OperatorFactory = Callable[[str, EnvConfig], Any]

#: Version of the row format; part of every cell key.
ROW_FORMAT = 2
#: Version of the cell file layout (:func:`write_cell`).
CELL_FILE_FORMAT = 2


class CellFileWarning(UserWarning):
    """A stored cell file is unreadable or does not hold the cell's rows; it is run again."""


def _canonical(value: Any) -> Any:
    """A JSON-safe, order-stable form of a configuration value (inf as the string "inf")."""
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in sorted(value.items())}
    if isinstance(value, np.generic):
        return value.item()
    return value


#: A cell's scenario from ``"name"``, ``"name:start"`` (a named start such as paper-single's
#: Z2), a scenario file or ``"room.toml:Z1"``: :func:`~shared_env.scenarios.make_scenario`.
parse_scenario = make_scenario


Overrides = tuple[tuple[str, Any], ...]


@dataclass(frozen=True)
class Cell:
    """One point of the sweep: a filter, an operator, a scenario, a configuration variant and one
    value per axis."""

    filter: str
    operator: str
    scenario: str
    axes: tuple[tuple[str, Any], ...]
    seeds: tuple[int, ...]
    base: Overrides = ()
    variant: str = ""
    variant_overrides: Overrides = ()

    def overrides(self) -> dict[str, Any]:
        """The configuration overrides of this cell: the base ones, the variant's, then the axis
        values."""
        return {**dict(self.base), **dict(self.variant_overrides), **dict(self.axes)}

    def config(self) -> EnvConfig:
        """The resolved configuration (guarantee checks are recorded per row, never raised)."""
        return EnvConfig.from_mapping({**self.overrides(), "guarantees": "ignore"})

    def key(self) -> str:
        """Hash of everything that determines the cell's rows (its file name): the filter's
        settings, the scenario's definition, the resolved configuration, the variant, the seeds,
        the metric set (every metric's name and version,
        :func:`~shared_env.analysis.metrics.metric_set_signature`), the row format and the
        package version. The operator is known by its name (with its arguments, if the name
        carries them): change its name when changing its behaviour, or run with
        ``resume=False``."""
        from shared_env import __version__

        config = self.config()
        payload = {
            "format": ROW_FORMAT,
            "version": __version__,
            "filter": self.filter,
            "filter_settings": make_filter(self.filter, config).describe(),
            "operator": self.operator,
            "scenario": self.scenario,
            "scenario_definition": parse_scenario(self.scenario).to_dict(),
            "variant": self.variant,
            "config": config.to_dict(),
            "seeds": list(self.seeds),
            "metrics": metric_set_signature(),
        }
        text = json.dumps(_canonical(payload), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def coordinates(self) -> dict[str, Any]:
        """The columns that place a row in the sweep (without the seed)."""
        out: dict[str, Any] = {c: getattr(self, c) for c in CELL_COLUMNS}
        if self.variant:
            out[VARIANT_COLUMN] = self.variant
        out.update(dict(self.axes))
        return out

    def label(self) -> str:
        """Short human-readable name."""
        axes = ", ".join(f"{k}={v}" for k, v in self.axes)
        parts = ", ".join(p for p in (self.variant, axes) if p)
        name = f"{self.filter} / {self.operator} / {self.scenario}"
        return f"{name} [{parts}]" if parts else name


@dataclass(frozen=True)
class Sweep:
    """What to run (see the module docstring). Invalid names and values raise ValueError.

    ``variants`` are named configurations (label, overrides), each applied over ``base``: a
    sweep runs every variant, not their product, so a few chosen conditions (a longer control
    period, a rate limit, ...) cost one variant each. The axes, if any, are crossed with them.
    """

    filters: tuple[str, ...]
    operators: tuple[str, ...]
    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    axes: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    base: Overrides = ()
    name: str = "custom"
    variants: tuple[tuple[str, Overrides], ...] = ()

    def __post_init__(self) -> None:
        for group in ("filters", "operators", "scenarios", "seeds"):
            if not getattr(self, group):
                raise ValueError(f"{group}=() is invalid: give at least one")
        for name in self.filters:
            if name not in FILTERS:
                raise ValueError(f"filter={name!r} is invalid: known filters are {sorted(FILTERS)}")
        for spec in self.scenarios:
            parse_scenario(spec)
        for seed in self.seeds:
            if not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ValueError(f"seed={seed!r} is invalid: seeds are integers >= 0")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds={self.seeds!r} is invalid: seeds must be distinct")
        EnvConfig.from_mapping(dict(self.base))
        labels = [label for label, _ in self.variants]
        if len(set(labels)) != len(labels):
            raise ValueError(f"variants={labels!r} is invalid: labels must be distinct")
        for label, overrides in self.variants:
            if not isinstance(label, str) or not label.strip():
                raise ValueError(f"variant label {label!r} is invalid: give a non-empty name")
            try:
                EnvConfig.from_mapping({**dict(self.base), **dict(overrides)})
            except ValueError as error:
                raise ValueError(f"variant {label!r} is invalid: {error}") from error
        for key, values in self.axes:
            if not values:
                raise ValueError(f"axis {key!r} is invalid: it has no values")
            if key in ("guarantees", VARIANT_COLUMN, *CELL_COLUMNS):
                raise ValueError(f"axis {key!r} is invalid: it is not a model parameter")
            for value in values:
                try:
                    EnvConfig.from_mapping({**dict(self.base), key: value})
                except ValueError as error:
                    raise ValueError(f"axis {key}={value!r} is invalid: {error}") from error

    @classmethod
    def build(
        cls,
        filters: Iterable[str],
        operators: Iterable[str],
        scenarios: Iterable[str],
        seeds: Iterable[int],
        axes: Mapping[str, Iterable[Any]] | None = None,
        base: Mapping[str, Any] | None = None,
        name: str = "custom",
        variants: Mapping[str, Mapping[str, Any]] | None = None,
    ) -> Sweep:
        """A sweep from plain iterables and mappings."""
        return cls(
            filters=tuple(filters),
            operators=tuple(operators),
            scenarios=tuple(scenarios),
            seeds=tuple(int(s) for s in seeds),
            axes=tuple((str(k), tuple(v)) for k, v in (axes or {}).items()),
            base=tuple((str(k), v) for k, v in (base or {}).items()),
            name=name,
            variants=tuple(
                (str(label), tuple((str(k), v) for k, v in overrides.items()))
                for label, overrides in (variants or {}).items()
            ),
        )

    @property
    def axis_names(self) -> list[str]:
        return [key for key, _ in self.axes]

    @property
    def group_columns(self) -> list[str]:
        """The columns beyond filter, operator and scenario that tell the sweep's cells apart:
        the variant (if the sweep has variants) and the axes."""
        return ([VARIANT_COLUMN] if self.variants else []) + self.axis_names

    def cells(self) -> list[Cell]:
        """Every cell, in a fixed order (filters, operators, scenarios, variants, then axes)."""
        axis_values = [values for _, values in self.axes]
        variants = self.variants or (("", ()),)
        out = []
        for f, o, s in itertools.product(self.filters, self.operators, self.scenarios):
            for label, overrides in variants:
                for combo in itertools.product(*axis_values):
                    axes = tuple(zip(self.axis_names, combo, strict=True))
                    out.append(Cell(f, o, s, axes, self.seeds, self.base, label, overrides))
        return out

    @property
    def n_episodes(self) -> int:
        return len(self.cells()) * len(self.seeds)

    def to_dict(self) -> dict[str, Any]:
        return _canonical(
            {
                "name": self.name,
                "filters": list(self.filters),
                "operators": list(self.operators),
                "scenarios": list(self.scenarios),
                "seeds": list(self.seeds),
                "variants": {label: dict(overrides) for label, overrides in self.variants},
                "axes": {k: list(v) for k, v in self.axes},
                "base": dict(self.base),
            }
        )


#: The operator of the default preset with an input delay: the worst-case adversary acting on
#: observations 0.3 s old (a human reaction time).
DELAYED_ADVERSARY = "delayed(inner=worst-case, tau=0.3)"

#: Named sweeps. ``smoke`` is for CI (36 episodes, about 10 s on two cores). ``default`` is
#: what a new user runs first: every filter against a competent operator, the worst-case
#: adversary and the same adversary with a 0.3 s input delay, under four configurations chosen
#: so that the filters differ: the paper's defaults, a control period of 0.1 s, a turn-rate limit
#: of 1 rad/s and a small allocation steepness beta = 0.2 (10 seeds, 1,080 episodes; README,
#: Speed: its run time on two cores). ``stress`` crosses control period, robust gain below and
#: above U_h/2 and a rate limit (360 episodes). Actuator lag and sensor noise are axes too
#: (``robot.actuator_tau``, ``robot.position_noise``). The smoke preset's k_a1 = 16 meets the
#: corrected Eq. (28) for the paper's obstacles, so the paper's guarantees hold there.
PRESETS: dict[str, Sweep] = {
    "smoke": Sweep.build(
        filters=("harmonic", "cbf", "none"),
        operators=("worst-case", "goal-seeking"),
        scenarios=("paper-room",),
        seeds=range(3),
        axes={"k_a1": (1.5, 16.0)},
        base={"max_steps": 600},
        name="smoke",
    ),
    "default": Sweep.build(
        filters=tuple(FILTERS),
        operators=("goal-seeking", "worst-case", DELAYED_ADVERSARY),
        scenarios=("paper-room",),
        seeds=range(10),
        variants={
            "paper": {},
            "dt=0.1": {"dt": 0.1},
            "omega_max=1": {"robot.omega_max": 1.0},
            "beta=0.2": {"beta": 0.2},
        },
        name="default",
    ),
    "stress": Sweep.build(
        filters=("harmonic", "harmonic-no-robust", "cbf"),
        operators=("worst-case",),
        scenarios=("paper-room",),
        seeds=range(10),
        axes={
            "dt": (0.02, 0.05, 0.1),
            "k_a2": (0.2, 1.2),
            "robot.omega_max": (math.inf, 1.5),
        },
        name="stress",
    ),
}


def guarantees_hold(filter_name: str, config: EnvConfig, scenario: Scenario) -> bool:
    """The filter claims the paper's guarantees and the configuration meets their conditions.

    The conditions are Eq. (23), the corrected Eq. (28), an unbounded rate and a sufficient
    danger radius (:func:`shared_env.model.theory.check_guarantees`), for the scenario's obstacles
    (the robot radius added, sampled obstacles at their smallest radius).
    """
    safety_filter = make_filter(filter_name, config)
    if not getattr(safety_filter, "paper_guarantees", False):
        return False
    inflate = config.robot.radius
    radii = [(ob.r_o + inflate, ob.r_d + inflate) for ob in scenario.obstacles]
    if scenario.random_obstacles:
        low, _ = scenario.radius_range
        radii.append((low + inflate, low + scenario.danger_margin + inflate))
    return check_guarantees(config, radii).holds


def replay_filter_time(trajectory: Any, filter_name: str, config: EnvConfig) -> list[float]:
    """Wall time (s) of each of the episode's filter decisions, replayed by direct calls.

    A fresh filter is reset on the episode's map and called with the pose before each recorded
    step and that step's u_h. This is the filter's cost as a Python caller sees it (call overhead
    included); inside the environment the compiled filters run within the step kernel. One
    untimed call first loads any compiled code, so the times are those of a warm filter.
    ``trajectory`` is a :class:`~shared_env.analysis.rollout.Trajectory` or an
    :class:`~shared_env.analysis.rollout.EpisodeColumns`.
    """
    safety_filter = make_filter(filter_name, config)
    episode = Episode(
        obstacles=trajectory.obstacles,
        start=trajectory.start,
        target=trajectory.target,
        bounds=trajectory.bounds,
    )
    x0, y0, theta0 = trajectory.start
    start_state = RobotState(x0, y0, theta0, config.robot.v, 0.0, 0.0)
    if len(trajectory) == 0:
        return []
    u_h = trajectory.column("u_h").tolist()
    poses = zip(
        *(
            [first, *trajectory.column(key).tolist()[:-1]]
            for key, first in (("x", x0), ("y", y0), ("theta", theta0), ("omega", 0.0), ("t", 0.0))
        ),
        strict=True,
    )
    safety_filter.reset(episode, start_state, None)
    safety_filter(start_state, u_h[0], config.dt)
    safety_filter.reset(episode, start_state, None)
    v, dt = config.robot.v, config.dt
    clock = time.perf_counter
    durations = []
    for (x, y, theta, omega, t), command in zip(poses, u_h, strict=True):
        state = RobotState(x, y, theta, v, omega, t)
        start = clock()
        safety_filter(state, command, dt)
        durations.append(clock() - start)
    return durations


#: Most seeds of a cell stepped as one vector env (its recorded steps are held in memory).
BATCH_SEEDS = 64


def cell_episodes(cell: Cell, operator: Any) -> list[Any]:
    """The recorded episodes of a cell, one per seed in order.

    An operator whose batches act as independent operators (``operator.batch_matches_single``,
    true of the scripted, adversarial and corrupted operators of ``agents``) drives up to
    :data:`BATCH_SEEDS` seeds at once in one :class:`~shared_env.vector.SharedControlVectorEnv`
    (:func:`~shared_env.analysis.rollout.run_batch_episodes`), which records the same episodes
    as a single env per seed at a fraction of the Python calls; any other operator runs each
    seed in a single env (:func:`~shared_env.analysis.rollout.run_episode`).
    """
    config = cell.config()
    scenario = parse_scenario(cell.scenario)
    seeds = [int(seed) for seed in cell.seeds]
    if getattr(operator, "batch_matches_single", False):
        episodes: list[Any] = []
        for first in range(0, len(seeds), BATCH_SEEDS):
            batch = seeds[first : first + BATCH_SEEDS]
            with warnings.catch_warnings():  # the guarantee report: rows carry guarantees_hold
                warnings.simplefilter("ignore")
                env = SharedControlVectorEnv(
                    len(batch), scenario=scenario, filter=cell.filter, config=config, parallel=False
                )
            episodes.extend(run_batch_episodes(env, operator, batch))
            env.close()
        return episodes
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        single = SharedControlEnv(scenario=scenario, filter=cell.filter, config=config)
    episodes = [run_episode(single, operator, seed=seed) for seed in seeds]
    single.close()
    return episodes


def run_cell(cell: Cell, operator_factory: OperatorFactory) -> list[dict[str, Any]]:
    """Run every seed of one cell; one row per episode (deterministic except the timing metrics).

    A row holds the cell's key and coordinates (:meth:`Cell.coordinates`), the seed, every
    metric of :data:`~shared_env.analysis.metrics.METRICS` and ``guarantees_hold``. The
    episodes are those of a single env per seed however they are run (:func:`cell_episodes`).
    """
    config = cell.config()
    scenario = parse_scenario(cell.scenario)
    operator = operator_factory(cell.operator, config)
    promised = guarantees_hold(cell.filter, config, scenario)
    key = cell.key()
    rows = []
    for seed, trajectory in zip(cell.seeds, cell_episodes(cell, operator), strict=True):
        row: dict[str, Any] = {"cell": key, **cell.coordinates(), "seed": int(seed)}
        durations = replay_filter_time(trajectory, cell.filter, config)
        row.update(episode_metrics(trajectory, config, filter_durations=durations))
        row["guarantees_hold"] = promised
        rows.append(row)
    return rows


def _run_cell_job(cell: Cell, operator_factory: OperatorFactory) -> list[dict]:
    warnings.simplefilter("ignore")
    return run_cell(cell, operator_factory)


# --- cell files -------------------------------------------------------------------------------
def _json_value(value: Any) -> Any:
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return float(value)
    return value


def rows_checksum(rows: Sequence[Mapping[str, Any]]) -> str:
    """SHA-256 of the rows' canonical JSON text (keys sorted; NaN and inf as JSON extensions)."""
    text = json.dumps([dict(row) for row in rows], sort_keys=True, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def write_cell(folder: Path, cell: Cell, rows: Sequence[Mapping[str, Any]]) -> Path:
    """The rows of a finished cell as ``folder/<key>.json`` (atomic; NaN/inf kept exact), with
    the number of rows expected (one per seed), the seeds and a checksum of the rows, so that
    :func:`read_cell` can tell a complete cell file from a damaged one."""
    clean = [{k: _json_value(v) for k, v in row.items()} for row in rows]
    payload = {
        "format": CELL_FILE_FORMAT,
        "cell": cell.key(),
        "label": cell.label(),
        "expected_rows": len(cell.seeds),
        "seeds": list(cell.seeds),
        "checksum": rows_checksum(clean),
        "rows": clean,
    }
    text = json.dumps(payload, indent=1, allow_nan=True)
    return atomic_write_bytes(folder / f"{cell.key()}.json", text.encode())


def cell_file_problem(payload: Any, cell: Cell) -> str | None:
    """What is wrong with a cell file's content for ``cell``, or None if it holds the cell's
    rows: the layout, the key, one row per seed in order, every metric column and the checksum."""
    if not isinstance(payload, dict):
        return f"the file holds a JSON {type(payload).__name__}, not an object"
    if payload.get("format") != CELL_FILE_FORMAT:
        return f"format={payload.get('format')!r}, expected {CELL_FILE_FORMAT}"
    if payload.get("cell") != cell.key():
        return f"cell={payload.get('cell')!r} is not this cell's key {cell.key()!r}"
    rows = payload.get("rows")
    if not isinstance(rows, list) or not all(isinstance(row, dict) for row in rows):
        return f"rows is a {type(rows).__name__}, not a list of objects"
    expected = payload.get("expected_rows")
    if expected != len(cell.seeds) or payload.get("seeds") != list(cell.seeds):
        return f"expected_rows={expected!r} and seeds do not match the cell's {len(cell.seeds)}"
    if len(rows) != expected:
        return f"{len(rows)} rows, expected {expected}"
    if [row.get("seed") for row in rows] != list(cell.seeds):
        return "the rows' seeds are not the cell's seeds in order (dropped or duplicated rows)"
    missing = [name for name in METRICS if any(name not in row for row in rows)]
    if missing:
        return f"rows lack the metrics {missing}"
    if payload.get("checksum") != rows_checksum(rows):
        return "the checksum does not match the rows"
    return None


def _load_cell(path: Path, cell: Cell) -> tuple[list[dict[str, Any]] | None, str | None]:
    """(rows, None) for a valid cell file, (None, None) for a missing one, (None, problem)."""
    if not path.exists():
        return None, None
    try:
        payload = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        return None, f"unreadable ({error})"
    problem = cell_file_problem(payload, cell)
    return (None, problem) if problem is not None else (payload["rows"], None)


def _warn_invalid(path: Path, cell: Cell, problem: str) -> None:
    warnings.warn(
        f"cell file {path} is invalid: {problem}; running {cell.label()} again",
        CellFileWarning,
        stacklevel=3,
    )


def read_cell(path: Path, cell: Cell) -> list[dict[str, Any]] | None:
    """The rows of ``cell`` stored at ``path``, or None when it must be run (again).

    A missing file is silently None. A file that cannot be read or parsed, or whose content is
    not the cell's complete rows (:func:`cell_file_problem`), is None with a
    :class:`CellFileWarning` naming the file and the problem.
    """
    rows, problem = _load_cell(path, cell)
    if problem is not None:
        _warn_invalid(path, cell, problem)
    return rows


# --- engines ----------------------------------------------------------------------------------
@dataclass
class SweepResult:
    """What :func:`run_sweep` produced."""

    rows: list[dict[str, Any]]
    ran: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    invalid: list[str] = field(default_factory=list)
    files: dict[str, Path] = field(default_factory=dict)
    #: One row per (filter, scenario, configuration) when the sweep was falsified, else None.
    falsification: list[dict[str, Any]] | None = None

    def frame(self) -> Any:
        """The rows as a pandas DataFrame."""
        import pandas as pd

        return pd.DataFrame(self.rows)


def _progress(total: int, enabled: bool, description: str) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, disable=not enabled, desc=description, unit="episode")


#: prctl option: the signal a process receives when its parent dies (linux/prctl.h).
_PR_SET_PDEATHSIG = 1
#: Seconds between a pool worker's checks that its parent is still alive.
PARENT_POLL_S = 0.5


def _exit_with_parent(parent_pid: int) -> None:
    """Make this process end when ``parent_pid`` (its parent) does, however the parent ends.

    On Linux the kernel sends SIGKILL at the parent's death (``prctl(PR_SET_PDEATHSIG)``); on
    every platform a daemon thread also polls ``os.getppid()`` every :data:`PARENT_POLL_S`
    seconds and exits when the process has been re-parented. A parent that died before this
    call is caught by the first check.
    """
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - libc without prctl
            pass
    if os.getppid() != parent_pid:
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(PARENT_POLL_S)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _worker_initializer(parent_pid: int) -> None:
    """Start of a pool worker: die with the parent, and leave Ctrl-C (SIGINT, which a terminal
    sends to the whole process group) to the parent, which stops the workers itself."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _exit_with_parent(parent_pid)


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Cancel the queued cells and end the pool's workers now (running cells are lost)."""
    workers = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in workers:
        if process.is_alive():
            process.kill()
    for process in workers:
        process.join(timeout=5)


@contextlib.contextmanager
def _worker_pool(workers: int) -> Iterator[ProcessPoolExecutor | None]:
    """A pool of ``workers`` fresh ("spawn") processes for the cells and then the report's
    figures, or None for one worker (everything runs in this process).

    The workers end with this process: at its death, even by SIGKILL (:func:`_exit_with_parent`),
    and on any exception in the block, KeyboardInterrupt included, which ends them at once
    (queued work is dropped) before it propagates; after a block that ends normally the pool is
    shut down once its work is done.
    """
    if workers <= 1:
        yield None
        return
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=get_context("spawn"),
        initializer=_worker_initializer,
        initargs=(os.getpid(),),
    )
    try:
        yield pool
    except BaseException:
        _stop_workers(pool)
        raise
    pool.shutdown(wait=True)


def _run_local(
    pending: list[Cell],
    operator_factory: OperatorFactory,
    pool: ProcessPoolExecutor | None,
    on_done: Callable[[Cell, list[dict]], None],
) -> None:
    """Run cells on the pool's workers (:func:`_worker_pool`), or in this process without one.

    ``on_done`` runs in this process as each cell finishes, so finished cells are saved even if
    the sweep is interrupted later.
    """
    if pool is None:
        for cell in pending:
            with warnings.catch_warnings():
                rows = _run_cell_job(cell, operator_factory)
            on_done(cell, rows)
        return
    cell_of = {pool.submit(_run_cell_job, cell, operator_factory): cell for cell in pending}
    futures = set(cell_of)
    while futures:
        done, futures = wait(futures, return_when=FIRST_COMPLETED)
        for future in done:
            on_done(cell_of[future], future.result())


def _project_root() -> str:
    return str(Path(__file__).resolve().parents[2])


def _run_ray(
    pending: list[Cell],
    operator_factory: OperatorFactory,
    workers: int,
    address: str | None,
    on_done: Callable[[Cell, list[dict]], None],
) -> None:
    """Run cells as Ray tasks (one CPU each) and save each as it finishes.

    Without ``address`` a local cluster with ``workers`` CPUs is started (and stopped at the
    end), its workers given this project on PYTHONPATH. With ``address`` the tasks go to a running
    cluster, whose nodes must have this package (and the operators' package) installed.
    """
    try:
        import ray
    except ImportError as error:  # pragma: no cover - depends on the installation
        raise ValueError(
            "engine='ray' is invalid here: Ray is not installed (pip install 'shared_env[ray]')"
        ) from error
    started = False
    if not ray.is_initialized():
        if address is None:
            path = os.pathsep.join(p for p in (_project_root(), os.environ.get("PYTHONPATH")) if p)
            ray.init(
                num_cpus=workers,
                include_dashboard=False,
                log_to_driver=False,
                runtime_env={"env_vars": {"PYTHONPATH": path, "NUMBA_NUM_THREADS": "1"}},
            )
        else:
            ray.init(address=address, log_to_driver=False)
        started = True
    try:
        remote = ray.remote(num_cpus=1)(_run_cell_job)
        factory_ref = ray.put(operator_factory)
        cell_of = {remote.remote(cell, factory_ref): cell for cell in pending}
        refs = list(cell_of)
        while refs:
            done, refs = ray.wait(refs, num_returns=1)
            on_done(cell_of[done[0]], ray.get(done[0]))
    finally:
        if started:
            ray.shutdown()


def resolved_configuration(sweep: Sweep) -> dict[str, Any]:
    """The sweep and, per cell, the resolved configuration, filter settings and scenario."""
    cells = []
    for cell in sweep.cells():
        config = cell.config()
        cells.append(
            {
                "key": cell.key(),
                "label": cell.label(),
                "variant": cell.variant,
                "filter": make_filter(cell.filter, config).describe(),
                "operator": cell.operator,
                "scenario": parse_scenario(cell.scenario).to_dict(),
                "config": config.to_dict(),
            }
        )
    from shared_env import __version__

    return _canonical({"sweep": sweep.to_dict(), "shared_env_version": __version__, "cells": cells})


def check_operators(sweep: Sweep, operator_factory: OperatorFactory) -> None:
    """Build the operator of every cell once, with the cell's configuration, before anything
    runs, so that a value an operator refuses (``noisy(eps=2)``) is a ValueError naming it here
    rather than in a worker process."""
    built: set[tuple[str, str]] = set()
    for cell in sweep.cells():
        config = cell.config()
        key = (cell.operator, repr(config))
        if key not in built:
            operator_factory(cell.operator, config)
            built.add(key)


#: The files of :func:`run_sweep`'s report (glob patterns; the cell files are kept apart).
REPORT_OUTPUTS = ("episodes.parquet", "episodes.csv", "summary.*", "tradeoff.*")


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    operator_factory: OperatorFactory,
    *,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
    resume: bool = True,
    progress: bool = True,
    report: bool = True,
    falsify_budget: int | None = None,
    falsify_seed: int = 0,
) -> SweepResult:
    """Run (or finish) a sweep into ``out``; see the module docstring for the files.

    Args:
        sweep: what to run.
        out: output folder.
        operator_factory: ``factory(name, config) -> operator`` (picklable).
        engine: "local" (process pool) or "ray".
        workers: processes (local) or CPUs of a started Ray cluster; default min(2, cpu count).
        address: address of a running Ray cluster (engine "ray" only).
        resume: reuse finished cell files in ``out/cells``; False runs every cell again.
        progress: show a progress bar.
        report: write the merged tables, the summary and the figure.
        falsify_budget: if given, also falsify every (filter, scenario, configuration) at this
            budget (episodes per search) into ``out/falsification`` and add the columns
            ``falsified_worst_clearance`` and ``counterexample`` to the summary
            (:mod:`shared_env.analysis.benchmark_falsification`).
        falsify_seed: seed of those searches.
    """
    if engine not in ("local", "ray"):
        raise ValueError(f"engine={engine!r} is invalid: choose 'local' or 'ray'")
    if address is not None and engine != "ray":
        raise ValueError(f"address={address!r} is invalid with engine={engine!r}: use 'ray'")
    workers = workers if workers is not None else min(2, os.cpu_count() or 1)
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers={workers!r} is invalid: must be an integer >= 1")
    check_operators(sweep, operator_factory)
    out = Path(out)
    cells_dir = out / "cells"
    cells_dir.mkdir(parents=True, exist_ok=True)
    # The merged tables and the report are of the last finished sweep: an earlier sweep's go
    # before this one's configuration is written (the cell files, keyed by content, stay).
    remove_outputs(out, REPORT_OUTPUTS)
    configuration = resolved_configuration(sweep)
    if falsify_budget is not None:
        configuration["falsify"] = {"budget": falsify_budget, "seed": falsify_seed}
    files = {"config": write_json(out / "config.json", configuration)}

    cells = sweep.cells()
    finished: dict[str, list[dict[str, Any]]] = {}
    result = SweepResult(rows=[])
    if resume:
        for cell in cells:
            path = cells_dir / f"{cell.key()}.json"
            rows, problem = _load_cell(path, cell)
            if problem is not None:
                _warn_invalid(path, cell, problem)
                result.invalid.append(cell.key())
            if rows is not None:
                finished[cell.key()] = rows
                result.reused.append(cell.key())
    pending = [cell for cell in cells if cell.key() not in finished]
    bar = _progress(len(cells) * len(sweep.seeds), progress, f"benchmark {sweep.name}")
    bar.update(len(finished) * len(sweep.seeds))

    def on_done(cell: Cell, rows: list[dict[str, Any]]) -> None:
        key = cell.key()
        if any(row.get("cell") != key or not METRICS.keys() <= row.keys() for row in rows):
            raise ValueError(
                f"the rows of {cell.label()} were computed with another metric set than this "
                "process's: a worker process knows only the metrics registered when its modules "
                "are imported (register them in an imported module, or run with workers=1)"
            )
        write_cell(cells_dir, cell, rows)
        finished[cell.key()] = rows
        result.ran.append(cell.key())
        bar.update(len(rows))

    local = engine == "local" and bool(pending)
    # The local pool is kept for the report, whose two figures its workers draw.
    with _worker_pool(workers if local else 1) as pool:
        try:
            if local:
                _run_local(pending, operator_factory, pool, on_done)
            elif pending:
                _run_ray(pending, operator_factory, workers, address, on_done)
        finally:
            bar.close()
        result.rows = [row for cell in cells for row in finished[cell.key()]]
        if falsify_budget is not None:
            from shared_env.analysis.benchmark_falsification import falsify_sweep

            result.falsification = falsify_sweep(
                sweep, out, falsify_budget, seed=falsify_seed, progress=progress, resume=resume
            )
        if report:
            from shared_env.analysis.report import write_report

            files.update(
                write_report(
                    result.rows,
                    sweep.group_columns,
                    out,
                    falsification=result.falsification,
                    executor=pool,
                )
            )
    result.files = files
    return result


def deterministic_columns(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Rows without the clock-measured columns (what must agree between engines and runs)."""
    timing = set(timing_metrics())
    return [{k: v for k, v in row.items() if k not in timing} for row in rows]


__all__ = [
    "CELL_COLUMNS",
    "CELL_FILE_FORMAT",
    "DELAYED_ADVERSARY",
    "PRESETS",
    "VARIANT_COLUMN",
    "Cell",
    "CellFileWarning",
    "Sweep",
    "SweepResult",
    "cell_file_problem",
    "check_operators",
    "read_cell",
    "rows_checksum",
    "write_cell",
    "deterministic_columns",
    "guarantees_hold",
    "parse_scenario",
    "replay_filter_time",
    "run_cell",
    "run_sweep",
]
