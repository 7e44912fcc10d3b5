"""Falsification over a grid of (filter, scenario, configuration): one row and one case each."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import shared_env
from shared_env.analysis.falsify.search import falsify
from shared_env.analysis.io import write_csv, write_json


def cell_folder(filter_name: str, scenario: str, config_label: str) -> str:
    """Folder name of one cell: ``<filter>-<scenario>-<config label>`` with safe characters."""
    text = f"{filter_name}-{scenario}-{config_label}"
    return re.sub(r"[^A-Za-z0-9._=-]+", "_", text)


def falsify_grid(
    filters: Sequence[str],
    scenarios: Sequence[str],
    configs: Mapping[str, Mapping[str, Any]],
    out: str | Path,
    budget: int = 20_000,
    seed: int = 0,
    method: str = "cma",
    progress: bool = True,
    figures: bool = True,
    **options: Any,
) -> list[dict[str, Any]]:
    """Run :func:`falsify` for every (filter, scenario, configuration) and write each worst case.

    Args:
        filters, scenarios: names.
        configs: label -> overrides, e.g. ``{"defaults": {}, "dt=0.1": {"dt": 0.1}}``.
        out: folder; cell files go to ``out/<filter>-<scenario>-<label>/`` (see
            :meth:`FalsificationResult.write`), the table to ``out/falsification.csv`` and
            ``.json``.
        budget, seed, method, progress, options: passed to :func:`falsify` for every cell.
        figures: draw each worst case (with the ``figures`` extra).

    Returns:
        One row per cell: filter, scenario, config label, worst clearance, collision, the
        family and start kind of the worst case, episodes, wall time, whether the paper's
        guarantee report holds (None for filters that do not claim it) and the counterexample
        session (relative to ``out``; empty without a session).
    """
    out = Path(out)
    if not configs:
        raise ValueError("configs is empty: give at least one label -> overrides entry")
    rows: list[dict[str, Any]] = []
    for filter_name in filters:
        for scenario in scenarios:
            for label, overrides in configs.items():
                result = falsify(
                    filter_name,
                    scenario=scenario,
                    config=dict(overrides),
                    budget=budget,
                    seed=seed,
                    method=method,
                    progress=progress,
                    **options,
                )
                folder = cell_folder(filter_name, scenario, label)
                written = result.write(out / folder, figures=figures)
                session = next((p for p in written if p.name == "worst_case.json"), None)
                rows.append(
                    {
                        "filter": filter_name,
                        "scenario": scenario,
                        "config": label,
                        "worst_clearance": result.worst_clearance,
                        "collision": result.collision,
                        "family": result.best.family,
                        "start_kind": result.best.start_kind,
                        "episodes": result.episodes,
                        "wall_time": result.wall_time,
                        "guarantees_hold": result.guarantees["holds"],
                        "counterexample": f"{folder}/worst_case.json" if session else "",
                    }
                )
    write_csv(out / "falsification.csv", rows)
    write_json(
        out / "falsification.json",
        {
            "budget": budget,
            "seed": seed,
            "method": method,
            "configs": {label: dict(overrides) for label, overrides in configs.items()},
            "options": options,
            "scenario_definitions": scenario_definitions(scenarios),
            "shared_env_version": shared_env.__version__,
            "rows": rows,
        },
    )
    return rows


def scenario_definitions(scenarios: Sequence[str]) -> dict[str, Any]:
    """Each scenario (a name, a file, ``name:START``) as the mapping of its definition, so that a
    record of a search names what it searched even after a scenario file is edited."""
    from shared_env.scenarios import make_scenario

    return {name: make_scenario(name).to_dict() for name in scenarios}
