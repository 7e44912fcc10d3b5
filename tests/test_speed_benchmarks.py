"""The speed benchmarks (step_speed, compare_revisions, sweep_speed) run and report figures;
instruction_count reads callgrind's output and builds a kernel valgrind can run."""

from __future__ import annotations

import importlib.util
import json
import os
import sys
import time
from pathlib import Path

import pytest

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
        assert {
            name: len(ratios) for name, ratios in row["repeat_ratios"].items()
        } == dict.fromkeys(row["neighbours"], 1)
        # One repeat: the medians of what the machine gave over its slices.
        assert len(row["cores"]) == 1 and 0.0 < row["cores"][0] <= max(2, result["cores"])
        assert len(row["memory_gbps"]) == 1 and row["memory_gbps"][0] > 0.0
    assert "; cores " in printed and " GB/s" in printed
    assert [row["measurement"] for row in result["busy"]] == [
        "none: single env",
        "none: vector N=4",
    ]
    machine = result["machine"]
    assert machine["usable_cores"] == result["cores"]
    assert f"machine: {machine['cpu_model']} ({machine['compiled_for']}" in printed


def test_step_speed_reports_the_ratio_of_each_repeat(capsys):
    step_speed = load_benchmark("step_speed")
    results = {
        "ours": [(10.0, 5.0), (6.0, 3.0), (9.0, 4.0)],
        "CartPoleVectorEnv": [(8.0, 8.0), (10.0, 10.0), (9.0, 9.0)],
    }
    ratios = step_speed.repeat_ratios(results)
    assert ratios == {"CartPoleVectorEnv": [1.25, 0.6, 1.0]}
    assert step_speed.ratio_spread(ratios["CartPoleVectorEnv"]) == (
        "; per repeat 0.60-1.25x, median 1.00x"
    )
    assert step_speed.ratio_spread([1.3]) == ""
    assert step_speed.machine_spread([1.9, 1.2, 2.0], [10.0, 16.25, 12.5]) == (
        "; cores 1.20-2.00 (median 1.90), memory 10.00-16.25 GB/s (median 12.50)"
    )
    assert step_speed.machine_spread([1.5], [9.0]) == "; cores 1.50, memory 9.00 GB/s"
    assert step_speed.machine_spread([], []) == ""
    best = {name: step_speed.best(rates) for name, rates in results.items()}
    row = step_speed.Row("harmonic: vector N=4", best.pop("ours"), best, ratios)
    step_speed.print_table([row])
    printed = capsys.readouterr().out
    # The best rates (1.00x) come from different repeats; the repeats' own ratios say more.
    assert "CartPoleVectorEnv 10 (1.00x; per repeat 0.60-1.25x, median 1.00x)" in printed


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


#: A callgrind output file in the format valgrind 3.19 writes: object and function names
#: compressed to ids after first use, and calls whose inclusive cost belongs to the callee.
CALLGRIND_OUT = """\
# callgrind format
version: 1
creator: callgrind-3.19.0
events: Ir
summary: 1175

ob=(1) /usr/lib/libpython3.11.so
fl=(1) ceval.c
fn=(1) _PyEval_EvalFrameDefault
10 100
+2 50
cob=(2) /usr/lib/x86_64-linux-gnu/libm.so.6
cfi=(2) s_sin.c
cfn=(2) __sincos_fma
calls=3 0
* 1000
-1 5

ob=(2)
fl=(2)
fn=(2)
0 600

ob=(3) ???
fl=(3) ???
fn=(3) 0x00000000216b6000
0 400
cob=(2)
cfi=(2)
cfn=(2)
calls=1 0
0 300
* 20

totals: 1175
"""


def test_instruction_count_reads_each_object_s_own_instructions(tmp_path):
    """Self costs by object: compressed names resolved, a call's inclusive cost left to the
    callee; the sum is callgrind's total."""
    count = load_benchmark("instruction_count")
    out = tmp_path / "run.callgrind"
    out.write_text(CALLGRIND_OUT)
    costs = count.object_costs(out)
    assert costs == {
        "/usr/lib/libpython3.11.so": 155,
        "/usr/lib/x86_64-linux-gnu/libm.so.6": 600,
        "???": 420,
    }
    assert sum(costs.values()) == 1175
    assert count.by_place(costs) == {"kernel": 420, "libm": 600, "other": 155}


def test_instruction_count_per_env_step_is_the_difference_over_the_counted_steps():
    count = load_benchmark("instruction_count")
    short = {"kernel": 1_000, "libm": 10, "other": 5_000}
    long = {"kernel": 1_000 + 40 * 8 * 3, "libm": 10 + 40 * 8, "other": 5_000 + 40 * 8 * 2}
    assert count.per_env_step(short, long, 40, 8) == {"kernel": 3.0, "libm": 1.0, "other": 2.0}


def test_instruction_count_builds_the_kernel_without_avx512():
    """Every feature valgrind cannot run is switched off explicitly; the others keep their
    state, and the CPU's name is kept."""
    count = load_benchmark("instruction_count")
    chosen = count.valgrind_cpu(
        {"avx2": True, "avx512f": True, "avx512vl": True, "evex512": True, "gfni": True,
         "fma": True, "sse4a": False, "vaes": True},
        "znver4",
    )  # fmt: skip
    assert chosen["NUMBA_CPU_NAME"] == "znver4"
    assert chosen["NUMBA_CPU_FEATURES"].split(",") == [
        "+avx2", "-avx512f", "-avx512vl", "-evex512", "+fma", "-gfni", "-sse4a", "-vaes",
    ]  # fmt: skip


def test_instruction_count_children_import_the_given_tree(tmp_path, monkeypatch):
    """--tree puts that checkout first on the children's import path, before any PYTHONPATH
    already set; without it the path is left alone. The counts' fixed settings are there too."""
    count = load_benchmark("instruction_count")
    monkeypatch.setenv("PYTHONPATH", "/elsewhere")
    chosen = count.child_environment(str(tmp_path))
    assert chosen["PYTHONPATH"].split(os.pathsep) == [str(tmp_path.resolve()), "/elsewhere"]
    assert chosen["PYTHONHASHSEED"] == "0" and chosen["OPENBLAS_NUM_THREADS"] == "1"
    assert "NUMBA_CPU_FEATURES" in chosen
    assert count.child_environment(None)["PYTHONPATH"] == "/elsewhere"


def speed_row(label: str, ours: float, neighbours: dict[str, float], ratios=None) -> dict:
    """A step_speed.py JSON row with the given wall-clock rates (CPU rates set equal)."""
    row = {
        "measurement": label,
        "ours": [ours, ours],
        "neighbours": {name: [rate, rate] for name, rate in neighbours.items()},
    }
    if ratios is not None:
        row["repeat_ratios"] = {"CartPoleVectorEnv": ratios}
    return row


def test_speed_figure_draws_the_default_rows_with_the_repeats_spread(tmp_path):
    speed_figure = load_benchmark("speed_figure")
    cartpole = "CartPoleVectorEnv"
    data = {
        "cores": 2,
        "table": [
            speed_row("harmonic: single env", 130.0, {"CartPole-v1": 100.0}),
            speed_row("harmonic: vector N=64", 300.0, {cartpole: 100.0}, [2.0, 3.0, 2.5]),
            speed_row("harmonic: vector N=1024", 900.0, {cartpole: 800.0}, [0.9, 1.2, 1.0]),
            # A fixed-threading row at the same N is not part of the default's line.
            speed_row("harmonic: vector N=1024 parallel=True", 5.0, {cartpole: 800.0}),
            speed_row("none: vector N=64", 400.0, {cartpole: 120.0}),
            speed_row("none: vector N=1024", 1200.0, {cartpole: 700.0}, [1.5, 1.7]),
        ],
    }
    out = tmp_path / "figures" / "speed.png"
    drawn = speed_figure.draw(data, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(out.parent.glob(".*partial"))
    assert drawn["rates"]["ours, harmonic"] == {64: 300.0, 1024: 900.0}
    assert drawn["rates"]["ours, none"] == {64: 400.0, 1024: 1200.0}
    # The neighbour's line: the median of its rates over the filters' rows at each N.
    assert drawn["rates"][cartpole] == {64: 110.0, 1024: 750.0}
    assert "EnvPool CartPole-v1" not in drawn["rates"]
    # (N, median, low, high) of the repeats; without repeat ratios, the best rates' ratio.
    assert drawn["ratios"]["harmonic"] == [(64, 2.5, 2.0, 3.0), (1024, 1.0, 0.9, 1.2)]
    n, median, low, high = drawn["ratios"]["none"][0]
    assert n == 64 and median == low == high == pytest.approx(400.0 / 120.0)
    assert drawn["ratios"]["none"][1] == (1024, pytest.approx(1.6), 1.5, 1.7)
    assert speed_figure.single_env_line(data["table"]) == "single env: harmonic 1.30x CartPole-v1"


def test_speed_figure_rejects_what_step_speed_does_not_write(tmp_path):
    speed_figure = load_benchmark("speed_figure")
    assert speed_figure.parse_label("cbf: vector N=8192 parallel=False") == ("cbf", 8192, False)
    assert speed_figure.parse_label("harmonic-no-robust: single env") == (
        "harmonic-no-robust",
        None,
        None,
    )
    with pytest.raises(ValueError, match="measurement='harmonic: vector 64'"):
        speed_figure.parse_label("harmonic: vector 64")
    only_single = {"table": [speed_row("none: single env", 1.0, {"CartPole-v1": 1.0})]}
    with pytest.raises(ValueError, match="no vector env rows"):
        speed_figure.draw(only_single, tmp_path / "empty.png")
    assert not (tmp_path / "empty.png").exists()


def test_step_speed_figure_writes_the_png_beside_its_json(tmp_path, capsys):
    step_speed = load_benchmark("step_speed")
    figure = tmp_path / "speed" / "step_speed.png"
    step_speed.main(
        [
            "--seconds", "0.05", "--repeats", "1", "--filters", "none", "--sizes", "4", "16",
            "--threading-sizes", "--figure", str(figure),
        ]
    )  # fmt: skip
    result = json.loads(figure.with_suffix(".json").read_text())
    assert result["arguments"]["sizes"] == [4, 16] and result["arguments"]["figure"] == str(figure)
    assert figure.read_bytes()[:4] == b"\x89PNG"
    assert f"wrote {figure.with_suffix('.json')} and {figure}" in capsys.readouterr().out


def test_step_speed_refuses_a_figure_without_the_quiet_table(tmp_path, capsys):
    step_speed = load_benchmark("step_speed")
    with pytest.raises(SystemExit) as stopped:
        step_speed.main(["--busy-only", "--figure", str(tmp_path / "speed.png")])
    assert stopped.value.code == 2
    assert "--figure draws the quiet table, which --busy-only" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_the_figure_never_takes_the_place_of_its_json(tmp_path, capsys):
    speed_figure = load_benchmark("speed_figure")
    step_speed = load_benchmark("step_speed")
    run = tmp_path / "run.json"
    run.write_text('{"table": []}')
    with pytest.raises(ValueError, match="names a JSON file"):
        speed_figure.draw({"table": []}, run)
    assert run.read_text() == '{"table": []}'
    with pytest.raises(SystemExit):
        step_speed.main(["--figure", str(tmp_path / "speed.JSON")])
    assert "names a JSON file" in capsys.readouterr().err
    no_cartpole = {"table": [{"measurement": "none: vector N=4", "ours": [1, 1], "neighbours": {}}]}
    with pytest.raises(ValueError, match="has no CartPoleVectorEnv rate"):
        speed_figure.draw(no_cartpole, tmp_path / "speed.png")


@pytest.mark.slow
def test_step_stages_all_stages_step_an_env_as_the_kernel_does():
    """The benchmark's compiled period, with all its stages, gives every env that was stepped
    (not reset) the same observation, outputs, state and reward as the vector env's own step."""
    import numpy as np

    from shared_env.sim import kernel as K
    from shared_env.sim.threads import CHUNK
    from shared_env.vector import SharedControlVectorEnv

    step_stages = load_benchmark("step_stages")
    with pytest.warns(Warning):  # the paper room's documented GuaranteeWarning
        env = SharedControlVectorEnv(40, parallel=False)
    env.reset(seed=3)
    actions = np.linspace(-1.0, 1.0, 40).astype(np.float32)
    stepped_any = False
    for _ in range(60):
        state = env.state
        copy = K.KernelArrays(*(np.copy(array) for array in state.arrays))
        returns = state.new_returns()
        stepped = state.done == 0
        step_stages.period_prefix(
            step_stages.BEARINGS_STAGE, CHUNK, actions.astype(np.float64), copy, returns
        )
        obs, rewards, terminated, truncated, _ = env.step(actions)
        assert np.array_equal(copy.obs[stepped], obs[stepped])
        assert np.array_equal(copy.outputs[stepped], env.state.outputs[stepped], equal_nan=True)
        assert np.array_equal(copy.fstate[stepped], env.state.fstate[stepped], equal_nan=True)
        assert np.array_equal(returns.rewards[stepped], rewards[stepped])
        assert np.array_equal(returns.terminated[stepped], terminated[stepped])
        assert np.array_equal(returns.truncated[stepped], truncated[stepped])
        for name in ("istate", "history", "rng", "done"):
            mine, kernel = getattr(copy, name)[stepped], getattr(env.state.arrays, name)[stepped]
            assert np.array_equal(mine, kernel, equal_nan=mine.dtype.kind == "f"), name
        stepped_any |= bool(stepped.any()) and bool((~stepped).any())
    assert stepped_any  # some steps held both stepped and reset envs


@pytest.mark.slow
def test_step_stages_prints_each_part_and_the_neighbour(tmp_path, capsys):
    step_stages = load_benchmark("step_stages")
    out = tmp_path / "made" / "stages.json"
    arguments = ["--filters", "none", "--sizes", "16", "--rounds", "3", "--warmup", "5"]
    arguments += ["--loop-rounds", "2", "--loop-steps", "5", "--json", str(out)]
    ((stages, loops),) = step_stages.main(arguments)
    printed = capsys.readouterr().out
    assert "machine: " in printed and "CartPoleVectorEnv.step in the same loops" in printed
    for name in (*step_stages.STAGES, *step_stages.LOOP_PARTS, "whole env.step"):
        assert name in printed
    assert list(stages.stages_ns) == list(step_stages.STAGES) and stages.n_envs == 16
    assert loops.whole_ns > 0.0 and loops.cartpole_vector_ns > 0.0
    assert sum(loops.parts_ns.values()) == pytest.approx(loops.whole_ns)
    written = json.loads(out.read_text())["tables"][0]
    assert written["stages"]["stages_ns"] == stages.stages_ns
    assert written["loops"]["ratio"] == loops.rate_ratio
    assert not out.with_name(out.name + ".partial").exists()
    assert json.loads(out.read_text())["arguments"]["sizes"] == [16]
    for wrong in (["--loop-steps", "0"], ["--warmup", "-1"], ["--filters", "no-such-filter"]):
        with pytest.raises(SystemExit):
            step_stages.main(wrong)
