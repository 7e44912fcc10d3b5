"""The speed benchmarks (step_speed, compare_revisions, sweep_speed) run and report figures."""

from __future__ import annotations

import importlib.util
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def load_benchmark(name: str):
    spec = importlib.util.spec_from_file_location(
        f"benchmark_{name}", ROOT / "benchmarks" / f"{name}.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_step_speed_table_and_busy_mode(tmp_path, capsys):
    step_speed = load_benchmark("step_speed")
    out = tmp_path / "speed.json"
    step_speed.main(
        [
            "--seconds", "0.05", "--repeats", "1", "--filters", "none", "--sizes", "4",
            "--threading-sizes", "--busy", "--busy-sizes", "4", "--json", str(out),
        ]
    )  # fmt: skip
    printed = capsys.readouterr().out
    assert "CartPoleVectorEnv" in printed and "busy/quiet" in printed
    result = json.loads(out.read_text())
    names = [row["measurement"] for row in result["table"]]
    assert names == ["none: single env", "none: vector N=4"]
    for row in result["table"]:
        assert row["ours"][0] > 0 and all(rate[0] > 0 for rate in row["neighbours"].values())
    assert [row["measurement"] for row in result["busy"]] == [
        "none: single env",
        "none: vector N=4",
    ]


def test_step_speed_times_the_envs_of_a_row_in_turn():
    """The envs of a row share the machine's phases: their slices alternate."""
    step_speed = load_benchmark("step_speed")
    calls: list[str] = []

    def block(name: str, steps: int):
        def run() -> int:
            calls.append(name)
            time.sleep(0.001)
            return steps

        return run

    rates = step_speed.timed_interleaved(
        {"ours": block("ours", 10), "neighbour": block("neighbour", 1)}, 0.06, 3
    )
    runs = [name for k, name in enumerate(calls) if k == 0 or calls[k - 1] != name]
    assert runs == ["ours", "neighbour"] * 3
    assert 5.0 < rates["ours"][0] / rates["neighbour"][0] < 20.0  # 10 env-steps a block against 1


def test_compare_revisions_merges_best_rates(capsys):
    compare = load_benchmark("compare_revisions")
    tables = [
        {"table": [{"measurement": "m", "ours": [2.0, 2.0], "neighbours": {"n": [4.0, 4.0]}}]},
        {"table": [{"measurement": "m", "ours": [3.0, 3.0], "neighbours": {"n": [5.0, 5.0]}}]},
    ]
    merged = compare.merge(tables)
    assert merged == {"m": {"ours": 3.0, "n": 5.0}}
    compare.print_comparison("abc", {"m": {"ours": 1.0, "n": 5.0}}, merged)
    printed = capsys.readouterr().out
    assert "3.00x" in printed and "n 0.20x -> 0.60x" in printed


def test_sweep_speed_runs_both_ways_and_finds_the_same_rows(capsys):
    sweep_speed = load_benchmark("sweep_speed")
    sweep_speed.main(["--preset", "smoke", "--workers", "1", "--single"])
    printed = capsys.readouterr().out
    assert "1. batched" in printed and "1. single env per episode" in printed
    assert "36 episodes" in printed and "CartPole-v1 before it" in printed
    assert "same rows both ways (timing columns aside): yes" in printed
