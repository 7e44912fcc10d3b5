"""The benchmark's falsification column: the worst clearance a fixed-budget search finds.

Episodes of the benchmark sample a few operators; the falsifier (:mod:`.falsify`) searches for
the worst operator input and start instead. For every (filter, scenario, configuration) of a
sweep, the configuration being the base overrides, the variant's and the axis values (the
operator and the seeds play no part), :func:`falsify_sweep` runs
:func:`~shared_env.analysis.falsify.falsify_grid` at one budget and seed into
``<out>/falsification/`` and :func:`attach` adds two columns to each summary row:

* ``falsified_worst_clearance``: the least clearance along the step arcs the search found (m;
  negative: the search drove the robot into an obstacle);
* ``counterexample``: its session file, relative to the benchmark folder (play it with
  ``python scripts/rollout.py --replay OUT/<counterexample>``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import shared_env
from shared_env.analysis.metrics import VARIANT_COLUMN

#: Columns the falsification adds to the summary.
FALSIFY_COLUMNS = ("falsified_worst_clearance", "counterexample")
#: Folder of the falsification results inside the benchmark folder.
FALSIFY_FOLDER = "falsification"


def config_label(variant: str, axes: Sequence[tuple[str, Any]]) -> str:
    """The label of a configuration: the variant and the axis values ("defaults" if neither)."""
    parts = [variant] if variant else []
    parts += [f"{key}={value}" for key, value in axes]
    return ", ".join(parts) or "defaults"


def falsification_configs(sweep: Any) -> dict[str, dict[str, Any]]:
    """label -> configuration overrides of each distinct configuration of a sweep's cells."""
    configs: dict[str, dict[str, Any]] = {}
    for cell in sweep.cells():
        label = config_label(cell.variant, cell.axes)
        configs.setdefault(label, {**cell.overrides(), "guarantees": "ignore"})
    return configs


def falsify_sweep(
    sweep: Any,
    out: str | Path,
    budget: int,
    seed: int = 0,
    progress: bool = True,
    resume: bool = True,
) -> list[dict[str, Any]]:
    """Falsify every (filter, scenario, configuration) of ``sweep`` into ``out/falsification``.

    A finished search at the same budget, seed, filters, scenarios (their definitions too: an
    edited scenario file is searched again), configurations and package version
    (``falsification.json``) is reused when ``resume`` is True. Returns the grid's rows with the
    counterexample path made relative to ``out``.
    """
    from shared_env.analysis.falsify import falsify_grid
    from shared_env.analysis.falsify.grid import scenario_definitions

    if not isinstance(budget, int) or isinstance(budget, bool) or budget < 1:
        raise ValueError(f"budget={budget!r} is invalid: must be an integer >= 1")
    folder = Path(out) / FALSIFY_FOLDER
    configs = falsification_configs(sweep)
    record_path = folder / "falsification.json"
    rows: list[dict[str, Any]] | None = None
    if resume and record_path.is_file():
        record = json.loads(record_path.read_text())
        same = (
            record.get("budget") == budget
            and record.get("seed") == seed
            and record.get("configs") == json.loads(json.dumps(configs))
            and record.get("scenario_definitions")
            == json.loads(json.dumps(scenario_definitions(sweep.scenarios), default=str))
            and record.get("shared_env_version") == shared_env.__version__
            and {(r["filter"], r["scenario"], r["config"]) for r in record.get("rows", [])}
            == {(f, s, c) for f in sweep.filters for s in sweep.scenarios for c in configs}
        )
        rows = record["rows"] if same else None
    if rows is None:
        rows = falsify_grid(
            list(sweep.filters),
            list(sweep.scenarios),
            configs,
            folder,
            budget=budget,
            seed=seed,
            progress=progress,
        )
    return [
        {
            **row,
            "counterexample": f"{FALSIFY_FOLDER}/{row['counterexample']}"
            if row["counterexample"]
            else "",
        }
        for row in rows
    ]


def attach(
    summary: Sequence[Mapping[str, Any]],
    falsification: Sequence[Mapping[str, Any]],
    axes: Sequence[str],
) -> list[dict[str, Any]]:
    """The summary rows with :data:`FALSIFY_COLUMNS` from the falsification of their
    (filter, scenario, configuration); NaN and "" where none was run."""
    found = {(r["filter"], r["scenario"], r["config"]): r for r in falsification}
    out = []
    for row in summary:
        variant = str(row.get(VARIANT_COLUMN, "") or "")
        axis_items = [(k, row[k]) for k in axes if k != VARIANT_COLUMN]
        match = found.get((row["filter"], row["scenario"], config_label(variant, axis_items)))
        out.append(
            {
                **row,
                "falsified_worst_clearance": float("nan")
                if match is None
                else float(match["worst_clearance"]),
                "counterexample": "" if match is None else match["counterexample"],
            }
        )
    return out
