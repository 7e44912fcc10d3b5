"""The benchmark's falsification column: one search per (filter, scenario, configuration)."""

from __future__ import annotations

import json
import math
import warnings

import pandas as pd
import pytest

import shared_env
from shared_env.analysis.benchmark import Sweep, run_sweep
from shared_env.analysis.benchmark_falsification import (
    attach,
    config_label,
    falsification_configs,
)
from shared_env.analysis.falsify import FAMILIES, START_KINDS
from shared_env.cli.benchmark import main as benchmark_main
from shared_env.cli.benchmark import operator_factory

#: The smallest budget that gives every (family, start kind) search one candidate.
TINY_BUDGET = len(FAMILIES) * len(START_KINDS)

SWEEP = Sweep.build(
    filters=("none", "cbf"),
    operators=("goal-seeking",),
    scenarios=("paper-room",),
    seeds=range(1),
    variants={"paper": {}, "dt=0.1": {"dt": 0.1}},
    base={"max_steps": 100},
    name="tiny-falsify",
)


@pytest.fixture(autouse=True)
def _quiet_guarantees():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", shared_env.GuaranteeWarning)
        yield


def test_configurations_are_the_variants_and_axes_without_operators_or_seeds():
    configs = falsification_configs(SWEEP)
    assert list(configs) == ["paper", "dt=0.1"]
    assert configs["dt=0.1"] == {"max_steps": 100, "dt": 0.1, "guarantees": "ignore"}
    assert config_label("", ()) == "defaults"
    assert config_label("slow", (("k_a2", 1.2),)) == "slow, k_a2=1.2"


@pytest.mark.slow
def test_the_summary_gains_the_worst_clearance_and_its_counterexample(tmp_path):
    result = run_sweep(
        SWEEP,
        tmp_path,
        operator_factory,
        workers=1,
        progress=False,
        falsify_budget=2 * TINY_BUDGET,
    )
    assert len(result.falsification) == 4
    summary = pd.read_csv(result.files["summary_csv"], keep_default_na=False)
    assert len(summary) == 4
    for _, row in summary.iterrows():
        assert math.isfinite(float(row["falsified_worst_clearance"]))
        assert row["counterexample"].startswith("falsification/")
        session = json.loads((tmp_path / row["counterexample"]).read_text())
        assert session  # a session file the rollout script replays
    by_filter = summary.groupby("filter")["falsified_worst_clearance"].min()
    assert by_filter["none"] < by_filter["cbf"]
    table = result.files["summary_md"].read_text()
    assert "falsified_worst_clearance" in table and "falsification/" in table
    record = json.loads((tmp_path / "falsification" / "falsification.json").read_text())
    assert record["budget"] == 2 * TINY_BUDGET
    # The same budget again reuses the searches; the summary is the same.
    again = run_sweep(
        SWEEP,
        tmp_path,
        operator_factory,
        workers=1,
        progress=False,
        falsify_budget=2 * TINY_BUDGET,
    )
    assert again.falsification == result.falsification


def test_rows_without_a_search_get_nan_and_no_file():
    summary = [{"filter": "cbf", "scenario": "paper-room", "variant": "paper"}]
    rows = attach(summary, [], ["variant"])
    assert math.isnan(rows[0]["falsified_worst_clearance"]) and rows[0]["counterexample"] == ""


@pytest.mark.parametrize("value", ["0", "-5"])
def test_the_command_rejects_a_bad_budget(value, tmp_path):
    with pytest.raises(SystemExit, match="--falsify"):
        benchmark_main(["--preset", "smoke", "--falsify", value, "--out", str(tmp_path)])


@pytest.mark.slow
def test_the_command_writes_the_column(tmp_path, capsys):
    code = benchmark_main(
        [
            "--preset",
            "smoke",
            "--filters",
            "none",
            "--seeds",
            "1",
            "--falsify",
            str(TINY_BUDGET),
            "--out",
            str(tmp_path),
            "--no-progress",
        ]
    )
    assert code == 0
    assert "falsified_worst_clearance" in capsys.readouterr().out
    summary = pd.read_csv(tmp_path / "summary.csv")
    assert summary["falsified_worst_clearance"].notna().all()


def test_a_search_is_run_again_when_its_scenario_file_changes(tmp_path):
    """The reuse of a finished search compares the scenarios' definitions: after the file's
    obstacle moves, the same command searches again instead of pairing the new cells with the
    old obstacle's worst case."""
    from shared_env.analysis.benchmark_falsification import falsify_sweep
    from shared_env.scenarios import Obstacle, Scenario

    path = tmp_path / "room.toml"
    Scenario(name="room", obstacles=(Obstacle(5.0, 5.0),), start=(1.0, 5.0, 0.0)).to_file(path)
    sweep = Sweep.build(
        filters=["none"], operators=["idle"], scenarios=[str(path)], seeds=[0], name="room"
    )
    first = falsify_sweep(sweep, tmp_path / "out", TINY_BUDGET, progress=False)
    record_path = tmp_path / "out" / "falsification" / "falsification.json"
    record = json.loads(record_path.read_text())
    assert record["scenario_definitions"][str(path)]["obstacles"][0]["x"] == 5.0
    assert record["shared_env_version"] == shared_env.__version__
    assert falsify_sweep(sweep, tmp_path / "out", TINY_BUDGET, progress=False) == first
    stamp = record_path.stat().st_mtime_ns
    Scenario(name="room", obstacles=(Obstacle(6.0, 5.0),), start=(1.0, 5.0, 0.0)).to_file(path)
    falsify_sweep(sweep, tmp_path / "out", TINY_BUDGET, progress=False)
    record = json.loads(record_path.read_text())
    assert record_path.stat().st_mtime_ns != stamp
    assert record["scenario_definitions"][str(path)]["obstacles"][0]["x"] == 6.0
