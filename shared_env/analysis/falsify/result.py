"""Results of the falsifier and the files written for the worst case."""

from __future__ import annotations

import importlib.util
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import shared_env
from shared_env.analysis.falsify.families import FamilyOperator
from shared_env.analysis.falsify.space import Candidate, SearchSpace
from shared_env.analysis.io import deferred_interrupts, remove_outputs, write_json
from shared_env.analysis.rollout import Trajectory, run_episode
from shared_env.config import EnvConfig
from shared_env.env import SharedControlEnv
from shared_env.filters import FILTERS
from shared_env.model.theory import GuaranteeWarning
from shared_env.scenarios import Scenario

#: What :meth:`FalsificationResult.write` puts into its folder (glob patterns).
FALSIFY_OUTPUTS = ("worst_case.*", "worst_case_*", "falsification.json")

#: Outcomes recorded with every step of the worst case (compared by the replay).
OUTCOME_KEYS = ("collision", "success", "out_of_bounds")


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
        the ``figures`` extra) and ``falsification.json`` (the search). What an earlier search
        wrote into ``out`` is removed first, and Ctrl-C waits until the files are written, so
        that the folder never holds files of two searches.
        """
        out = Path(out)
        with deferred_interrupts():  # the files are written together, or not at all
            remove_outputs(out, FALSIFY_OUTPUTS)
            return self._write(out, figures)

    def _write(self, out: Path, figures: bool) -> list[Path]:
        from shared_env.analysis.session import Session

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
