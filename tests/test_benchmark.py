"""The benchmark runner: sweeps, statistics, engines, resume, and the harmonic filter's promise."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import Executor, Future
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from agents import Delayed, GoalSeeking
from shared_env.analysis.benchmark import (
    DELAYED_ADVERSARY,
    PRESETS,
    CellFileWarning,
    Sweep,
    deterministic_columns,
    guarantees_hold,
    parse_scenario,
    read_cell,
    run_cell,
    run_sweep,
)
from shared_env.analysis.metrics import METRICS, Metric, episode_metrics
from shared_env.analysis.report import (
    LABEL_STEP,
    LABEL_TOP,
    LABEL_WIDTH,
    Z_95,
    free_label_height,
    markdown_table,
    mean_interval,
    obstacle_radii,
    repeated_cells,
    summarize,
    summary_figure,
    t_critical,
    tradeoff_figure,
    tradeoff_points,
    wilson_interval,
    write_report,
)
from shared_env.analysis.rollout import run_episode
from shared_env.cli.benchmark import build_sweep, operator_factory, parse_args
from shared_env.config import EnvConfig
from shared_env.env import SharedControlEnv
from shared_env.model.theory import minimum_k_a1

ROOT = Path(__file__).resolve().parent.parent
TINY = Sweep.build(
    filters=("harmonic", "none"),
    operators=("worst-case",),
    scenarios=("paper-room",),
    seeds=range(2),
    axes={"dt": (0.05, 0.1)},
    base={"max_steps": 150},
    name="tiny",
)


def same_rows(a, b) -> bool:
    """Rows equal in every deterministic column (NaN equal to NaN)."""
    dump = lambda rows: json.dumps(deterministic_columns(rows), sort_keys=True)  # noqa: E731
    return dump(a) == dump(b)


# --- sweeps -------------------------------------------------------------------------------------
def test_sweep_cells_are_the_product_of_everything_but_the_seeds():
    cells = TINY.cells()
    assert len(cells) == 2 * 1 * 1 * 2
    assert len({c.key() for c in cells}) == len(cells)
    assert TINY.n_episodes == 8
    assert cells[1].config().dt == 0.1 and cells[1].config().max_steps == 150


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"filters": ("nope",)}, "filter='nope'"),
        ({"scenarios": ("nowhere",)}, "scenario='nowhere'"),
        ({"axes": {"k_a1": (1.0, -1.0)}}, "k_a1=-1.0"),
        ({"axes": {"no_such_key": (1,)}}, "no_such_key"),
        ({"seeds": ()}, "seeds"),
        ({"seeds": (1, 1)}, "seeds"),
    ],
)
def test_bad_sweeps_raise_naming_the_field(kwargs, message):
    spec = {
        "filters": ("harmonic",),
        "operators": ("idle",),
        "scenarios": ("paper-room",),
        "seeds": (0,),
        **kwargs,
    }
    with pytest.raises(ValueError, match=message):
        Sweep.build(**spec)


def test_presets_are_valid_and_the_command_line_replaces_their_parts():
    assert {"smoke", "default", "stress"} <= set(PRESETS)
    args = parse_args(
        ["--preset", "smoke", "--filters", "cbf", "--seeds", "2", "--axis", "k_a2=0.2,1.2"]
    )
    sweep = build_sweep(args)
    assert sweep.filters == ("cbf",) and sweep.seeds == (0, 1)
    assert sweep.axes == (("k_a2", (0.2, 1.2)),)
    assert dict(sweep.base)["max_steps"] == 600
    with pytest.raises(ValueError, match="operator='nobody'"):
        operator_factory("nobody", TINY.cells()[0].config())


# --- statistics ---------------------------------------------------------------------------------
def _t_quantile_by_integration(df: int) -> float:
    """The 0.975 quantile of Student's t, by integrating its density and bisecting."""
    log_c = math.lgamma((df + 1) / 2) - math.lgamma(df / 2) - 0.5 * math.log(df * math.pi)

    def cdf_above_zero(x: float) -> float:
        grid = np.linspace(0.0, x, 20001)
        pdf = np.exp(log_c - (df + 1) / 2 * np.log1p(grid**2 / df))
        return float(np.trapezoid(pdf, grid))

    low, high = 0.0, 20.0
    for _ in range(60):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if cdf_above_zero(mid) < 0.475 else (low, mid)
    return 0.5 * (low + high)


@pytest.mark.parametrize("df", [1, 2, 5, 12, 30, 31, 45, 100, 400])
def test_t_critical_matches_the_integrated_density(df):
    assert t_critical(df) == pytest.approx(_t_quantile_by_integration(df), rel=2e-4)


@pytest.mark.parametrize(("k", "n"), [(0, 5), (1, 5), (3, 10), (10, 10), (17, 40)])
def test_wilson_bounds_solve_the_score_equation(k, n):
    low, high = wilson_interval(k, n)
    p_hat = k / n
    for bound in (low, high):
        if abs(bound - p_hat) < 1e-9:
            assert p_hat in (0.0, 1.0)  # the interval ends at an observed 0 or 1
        else:
            score = abs(p_hat - bound) / math.sqrt(bound * (1 - bound) / n)
            assert score == pytest.approx(Z_95, rel=1e-9)
    assert low <= p_hat <= high


def test_kept_quantiles_and_intervals_are_scipy_s_and_bad_input_still_raises():
    for n in (1, 2, 10, 37):
        for k in range(n + 1):
            fresh = stats.binomtest(k, n).proportion_ci(0.95, method="wilson")
            for _ in range(2):  # computed, then kept
                assert wilson_interval(k, n) == (float(fresh.low), float(fresh.high))
    for df in (1, 9, 119):
        assert t_critical(df) == t_critical(df) == float(stats.t.ppf(0.975, df))
    for _ in range(2):
        with pytest.raises(ValueError, match="successes=4, n=3"):
            wilson_interval(4, 3)
        with pytest.raises(ValueError, match="df=0"):
            t_critical(0)


def test_mean_interval_by_hand_and_nan_left_out():
    mean, low, high, n = mean_interval([1.0, 2.0, 3.0, math.nan])
    assert (mean, n) == (2.0, 3)
    assert high - mean == pytest.approx(4.302652730 * 1.0 / math.sqrt(3))
    assert math.isnan(mean_interval([5.0])[1])


def test_summary_worst_case_and_rates():
    rows = [
        {"filter": "f", "operator": "o", "scenario": "s", "collision": c, "R_m": r}
        for c, r in ((False, 0.5), (True, 0.3), (False, 0.7))
    ]
    (summary,) = summarize(rows, [])
    assert summary["collision_mean"] == pytest.approx(1 / 3)
    assert summary["collision_worst"] == 1.0
    assert summary["R_m_worst"] == 0.3 and summary["R_m_mean"] == pytest.approx(0.5)
    assert (summary["collision_ci_low"], summary["collision_ci_high"]) == wilson_interval(1, 3)


# --- engines and files --------------------------------------------------------------------------
def test_local_processes_and_in_process_give_identical_rows(tmp_path):
    serial = run_sweep(TINY, tmp_path / "a", operator_factory, workers=1, progress=False)
    pooled = run_sweep(TINY, tmp_path / "b", operator_factory, workers=2, progress=False)
    assert len(serial.rows) == TINY.n_episodes
    assert same_rows(serial.rows, pooled.rows)
    files = serial.files
    # The pool's workers drew the pooled sweep's figures; this process drew the serial one's.
    for key in ("summary_png", "tradeoff_png"):
        assert pooled.files[key].read_bytes() == files[key].read_bytes()
    for key in (
        "config",
        "episodes_parquet",
        "episodes_csv",
        "summary_md",
        "summary_png",
        "tradeoff_png",
    ):
        assert files[key].exists() and files[key].stat().st_size > 0
    frame = pd.read_parquet(files["episodes_parquet"])
    assert len(frame) == TINY.n_episodes and set(frame["dt"]) == {0.05, 0.1}
    table = files["summary_md"].read_text()
    assert table.count("| harmonic |") == 2 and table.count("| none |") == 2
    config = json.loads(files["config"].read_text())
    assert len(config["cells"]) == 4 and config["sweep"]["axes"] == {"dt": [0.05, 0.1]}


def test_resume_reuses_finished_cells(tmp_path):
    first = run_sweep(TINY, tmp_path, operator_factory, workers=1, progress=False)
    assert len(first.ran) == 4 and not first.reused
    victim = tmp_path / "cells" / f"{first.ran[1]}.json"
    victim.unlink()
    second = run_sweep(TINY, tmp_path, operator_factory, workers=1, progress=False)
    assert second.ran == [first.ran[1]] and len(second.reused) == 3
    assert same_rows(first.rows, second.rows)


def _benchmark_command(
    out: Path, k_a1_values: list[float], workers: int, max_steps: int | None = None
) -> list[str]:
    """scripts/benchmark.py: harmonic against worst-case, one cell per k_a1 value, one seed
    (the smoke preset's 600 steps an episode unless ``max_steps`` says otherwise)."""
    steps = [] if max_steps is None else ["--set", f"max_steps={max_steps}"]
    return [
        sys.executable,
        str(ROOT / "scripts" / "benchmark.py"),
        "--preset", "smoke",
        "--filters", "harmonic",
        "--operators", "worst-case",
        "--axis", "k_a1=" + ",".join(str(v) for v in k_a1_values),
        "--seeds", "1",
        "--workers", str(workers),
        "--no-progress",
        "--out", str(out),
        *steps,
    ]  # fmt: skip


def test_resume_after_a_killed_run(tmp_path):
    out = tmp_path / "run"
    command = _benchmark_command(out, [1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5], workers=1)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    process = subprocess.Popen(
        command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    cells = out / "cells"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and len(list(cells.glob("*.json"))) < 2:
            assert process.poll() is None, "the sweep finished before it could be interrupted"
            time.sleep(0.02)
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
    survivors = {p.name: p.stat().st_mtime_ns for p in cells.glob("*.json")}
    assert 2 <= len(survivors) < 8
    assert not list(cells.glob("*.tmp"))
    sweep = build_sweep(parse_args(command[2:]))
    resumed = run_sweep(sweep, out, operator_factory, workers=1, progress=False)
    assert len(resumed.reused) == len(survivors) and len(resumed.ran) == 8 - len(survivors)
    for name, mtime in survivors.items():
        assert (cells / name).stat().st_mtime_ns == mtime
    fresh = run_sweep(sweep, tmp_path / "fresh", operator_factory, workers=1, progress=False)
    assert same_rows(resumed.rows, fresh.rows)


def test_harmonic_never_collides_on_the_smoke_preset_where_theory_promises_it(tmp_path):
    smoke = PRESETS["smoke"]
    sweep = Sweep.build(
        filters=("harmonic",),
        operators=smoke.operators,
        scenarios=smoke.scenarios,
        seeds=smoke.seeds,
        axes=dict(smoke.axes),
        base=dict(smoke.base),
    )
    rows = run_sweep(sweep, tmp_path, operator_factory, workers=1, progress=False).rows
    promised = [r for r in rows if r["guarantees_hold"]]
    assert promised, "the smoke preset must contain a configuration meeting the guarantees"
    assert not any(r["collision"] for r in promised)
    assert all(r["min_clearance"] >= 0.0 for r in promised)


@pytest.mark.slow
def test_ray_and_local_give_identical_rows(tmp_path):
    pytest.importorskip("ray")
    local = run_sweep(TINY, tmp_path / "local", operator_factory, workers=1, progress=False)
    ray_rows = run_sweep(
        TINY, tmp_path / "ray", operator_factory, engine="ray", workers=2, progress=False
    )
    assert same_rows(local.rows, ray_rows.rows)


def test_guarantees_hold_only_for_the_paper_filter_meeting_every_condition():
    room = parse_scenario("paper-room")
    ob = room.obstacles[0]
    needed = minimum_k_a1(0.3, ob.r_o, ob.r_d, 0.5, 0.1)
    above = EnvConfig.from_mapping({"k_a1": 1.01 * needed})
    below = EnvConfig.from_mapping({"k_a1": 0.99 * needed})
    assert guarantees_hold("harmonic", above, room)
    assert not guarantees_hold("harmonic", below, room)
    assert not guarantees_hold("harmonic", above.replace({"k_a2": 0.9}), room)  # Eq. (23)
    assert not guarantees_hold("harmonic", above.replace({"robot.omega_max": 5.0}), room)
    for other in ("harmonic-no-robust", "traded", "cbf", "none"):
        assert not guarantees_hold(other, above, room)


# --- operators built for the cell -------------------------------------------------------------
def test_a_delayed_operator_in_a_benchmark_cell_delays_by_the_cells_dt():
    """tau = 0.2 s is 2 steps at dt = 0.1 s (4 at the default 0.05 s): the cell's rows are those
    of the operator built for dt = 0.1."""
    sweep = Sweep.build(
        filters=("none",),
        operators=("delayed",),
        scenarios=("paper-room",),
        seeds=(3,),
        axes={"dt": (0.1,)},
        base={"max_steps": 80},
    )
    (cell,) = sweep.cells()
    config = cell.config()
    operator = operator_factory(cell.operator, config)
    assert operator.dt == 0.1 and operator.delay_steps == 2
    (row,) = run_cell(cell, operator_factory)

    def metrics_with(delayed):
        env = SharedControlEnv(scenario="paper-room", filter="none", config=config)
        values = episode_metrics(run_episode(env, delayed, seed=3), config)
        return {k: v for k, v in values.items() if not METRICS[k].timing}

    right = metrics_with(Delayed(GoalSeeking(), tau=0.2, dt=0.1))
    wrong = metrics_with(Delayed(GoalSeeking(), tau=0.2, dt=0.05))
    measured = {k: row[k] for k in right}
    assert json.dumps(measured, sort_keys=True) == json.dumps(right, sort_keys=True)
    assert json.dumps(measured, sort_keys=True) != json.dumps(wrong, sort_keys=True)


# --- the metric set is part of the cell key -----------------------------------------------------
ONE_CELL = Sweep.build(
    filters=("harmonic",),
    operators=("worst-case",),
    scenarios=("paper-room",),
    seeds=(0, 1),
    base={"max_steps": 120},
)


def test_a_cell_computed_with_another_metric_set_is_never_reused(tmp_path, monkeypatch):
    first = run_sweep(ONE_CELL, tmp_path, operator_factory, workers=1, progress=False, report=False)
    assert len(first.ran) == 1
    again = run_sweep(ONE_CELL, tmp_path, operator_factory, workers=1, progress=False, report=False)
    assert again.reused == first.ran and not again.ran
    extra = Metric("steps_squared", "lower", False, "", "steps^2", lambda view: len(view) ** 2)
    monkeypatch.setitem(METRICS, extra.name, extra)
    added = run_sweep(ONE_CELL, tmp_path, operator_factory, workers=1, progress=False, report=False)
    assert not added.reused and len(added.ran) == 1 and added.ran != first.ran
    assert all(row["steps_squared"] == row["steps"] ** 2 for row in added.rows)
    old = METRICS["hunting"]
    monkeypatch.setitem(
        METRICS,
        "hunting",
        Metric(old.name, old.better, old.binary, old.unit, old.description, old.compute, 2),
    )
    bumped = run_sweep(
        ONE_CELL, tmp_path, operator_factory, workers=1, progress=False, report=False
    )
    assert not bumped.reused and bumped.ran not in (first.ran, added.ran)


# --- damaged cell files are run again -----------------------------------------------------------
def _rows_dropped(payload):
    payload["rows"] = payload["rows"][:1]


def _rows_dropped_count_fixed(payload):
    payload["rows"] = payload["rows"][:1]
    payload["expected_rows"] = 1


def _row_duplicated(payload):
    payload["rows"] = [payload["rows"][0], payload["rows"][0]]


def _value_changed(payload):
    payload["rows"][1]["min_clearance"] = 1.0


def _metric_missing(payload):
    for row in payload["rows"]:
        del row["hunting"]


CORRUPTIONS = {
    "rows empty": lambda p: p.update(rows=[]),
    "rows dropped": _rows_dropped,
    "rows dropped, count edited": _rows_dropped_count_fixed,
    "row duplicated": _row_duplicated,
    "rows a number": lambda p: p.update(rows=5),
    "value changed": _value_changed,
    "metric missing": _metric_missing,
    "checksum missing": lambda p: p.pop("checksum"),
    "another cell's key": lambda p: p.update(cell="0123456789abcdef"),
}


@pytest.mark.parametrize("damage", [*CORRUPTIONS, "a JSON list", "truncated"])
def test_a_damaged_cell_file_is_recomputed_with_a_warning(tmp_path, damage):
    first = run_sweep(ONE_CELL, tmp_path, operator_factory, workers=1, progress=False, report=False)
    (key,) = first.ran
    path = tmp_path / "cells" / f"{key}.json"
    text = path.read_text()
    if damage == "a JSON list":
        path.write_text(json.dumps(json.loads(text)["rows"]))
    elif damage == "truncated":
        path.write_text(text[: len(text) // 2])
    else:
        payload = json.loads(text)
        CORRUPTIONS[damage](payload)
        path.write_text(json.dumps(payload))
    with pytest.warns(CellFileWarning, match=key):
        second = run_sweep(
            ONE_CELL, tmp_path, operator_factory, workers=1, progress=False, report=False
        )
    assert second.ran == [key] and second.invalid == [key] and not second.reused
    assert len(second.rows) == 2 and same_rows(first.rows, second.rows)
    (cell,) = ONE_CELL.cells()
    assert same_rows(read_cell(path, cell), first.rows)  # rewritten whole, no warning


def test_a_valid_cell_file_carries_its_row_count_and_checksum(tmp_path):
    first = run_sweep(ONE_CELL, tmp_path, operator_factory, workers=1, progress=False, report=False)
    payload = json.loads((tmp_path / "cells" / f"{first.ran[0]}.json").read_text())
    assert payload["expected_rows"] == 2 and payload["seeds"] == [0, 1]
    assert len(payload["checksum"]) == 64


# --- pool workers end with the sweep ----------------------------------------------------------
def _process_table() -> dict[int, tuple[int, str, str]]:
    """pid -> (parent pid, state, start time) of every process (psutil, else Linux /proc)."""
    try:
        import psutil
    except ImportError:
        psutil = None
    table: dict[int, tuple[int, str, str]] = {}
    if psutil is not None:
        for process in psutil.process_iter(["ppid", "status", "create_time"]):
            info = process.info
            state = "Z" if info["status"] == psutil.STATUS_ZOMBIE else "R"
            table[process.pid] = (info["ppid"], state, str(info["create_time"]))
        return table
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        table[int(entry)] = (int(fields[1]), fields[0], fields[19])
    return table


def _descendants(pid: int) -> dict[int, str]:
    """pid -> start time of every living descendant of ``pid``."""
    table = _process_table()
    children: dict[int, list[int]] = {}
    for child, (parent, _, _) in table.items():
        children.setdefault(parent, []).append(child)
    found, stack = {}, [pid]
    while stack:
        for child in children.get(stack.pop(), []):
            if table[child][1] != "Z":
                found[child] = table[child][2]
                stack.append(child)
    return found


def _survivors(processes: dict[int, str], within_s: float) -> dict[int, str]:
    """The processes (pid -> start time) still alive after up to ``within_s`` seconds."""
    deadline = time.monotonic() + within_s
    while True:
        table = _process_table()
        alive = {
            pid: start
            for pid, start in processes.items()
            if pid in table and table[pid][1] != "Z" and table[pid][2] == start
        }
        if not alive or time.monotonic() > deadline:
            return alive
        time.sleep(0.1)


def _start_pooled_benchmark(out: Path) -> subprocess.Popen:
    """scripts/benchmark.py with two workers on a sweep long enough to be interrupted, once both
    workers run (at least two cells finished and three children: two workers, the tracker).

    Episodes of 20,000 steps make the 38 cells after the first two take about 20 s here: a test
    process that a loaded machine holds up for a few seconds between this check and its signal
    still finds the sweep running (with the preset's 600 steps they took 1.5-3.5 s, and a
    loaded run once found the sweep finished and its interrupt too late)."""
    command = _benchmark_command(
        out, [1.0 + 0.25 * k for k in range(40)], workers=2, max_steps=20_000
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    process = subprocess.Popen(
        command,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        assert process.poll() is None, "the sweep ended before it could be interrupted"
        if len(list((out / "cells").glob("*.json"))) >= 2 and len(_descendants(process.pid)) >= 3:
            return process
        time.sleep(0.05)
    process.kill()
    raise AssertionError("the pool workers did not start within 120 s")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads Linux process tables")
def test_kill_9_of_a_pooled_benchmark_leaves_no_process_behind(tmp_path):
    process = _start_pooled_benchmark(tmp_path / "run")
    children = _descendants(process.pid)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    survivors = _survivors(children, within_s=5.0)
    for pid in survivors:
        os.kill(pid, signal.SIGKILL)
    assert not survivors, f"processes outlived the killed benchmark: {sorted(survivors)}"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads Linux process tables")
def test_ctrl_c_of_a_pooled_benchmark_stops_it_and_its_workers(tmp_path):
    process = _start_pooled_benchmark(tmp_path / "run")
    children = _descendants(process.pid)
    os.killpg(process.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group
    try:
        code = process.wait(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    survivors = _survivors(children, within_s=5.0)
    for pid in survivors:
        os.kill(pid, signal.SIGKILL)
    assert code == 130
    assert not survivors, f"processes outlived the interrupted benchmark: {sorted(survivors)}"
    assert not list((tmp_path / "run" / "cells").glob("*.tmp"))
    assert len(list((tmp_path / "run" / "cells").glob("*.json"))) < 40  # stopped mid-sweep


# --- variants and the safety/authority trade-off ------------------------------------------------
def test_variants_are_run_each_on_its_own_and_label_the_rows(tmp_path):
    sweep = Sweep.build(
        filters=("none",),
        operators=("idle",),
        scenarios=("paper-room",),
        seeds=(0,),
        base={"max_steps": 20},
        variants={"paper": {}, "slow": {"dt": 0.1}},
        axes={"k_a2": (0.8, 1.2)},
    )
    cells = sweep.cells()
    assert [(c.variant, dict(c.axes)["k_a2"], c.config().dt) for c in cells] == [
        ("paper", 0.8, 0.05),
        ("paper", 1.2, 0.05),
        ("slow", 0.8, 0.1),
        ("slow", 1.2, 0.1),
    ]
    assert len({c.key() for c in cells}) == 4 and sweep.group_columns == ["variant", "k_a2"]
    result = run_sweep(sweep, tmp_path, operator_factory, workers=1, progress=False)
    assert [row["variant"] for row in result.rows] == ["paper", "paper", "slow", "slow"]
    assert result.files["summary_md"].read_text().count("| slow |") == 2
    with pytest.raises(ValueError, match="variant 'bad'"):
        Sweep.build(
            filters=("none",),
            operators=("idle",),
            scenarios=("paper-room",),
            seeds=(0,),
            variants={"bad": {"dt": -1.0}},
        )
    args = parse_args(["--preset", "smoke", "--variant", "paper:", "--variant", "slow:dt=0.1"])
    assert build_sweep(args).variants == (("paper", ()), ("slow", (("dt", 0.1),)))


def test_the_default_preset_holds_conditions_where_the_filters_differ():
    default = PRESETS["default"]
    variants = {label: dict(overrides) for label, overrides in default.variants}
    assert {"dt": 0.1} in variants.values() and {"beta": 0.2} in variants.values()
    assert any("robot.omega_max" in overrides for overrides in variants.values())
    assert DELAYED_ADVERSARY in default.operators and set(default.filters) >= {"harmonic", "cbf"}
    sweep = Sweep.build(
        filters=("harmonic", "harmonic-no-robust"),
        operators=(DELAYED_ADVERSARY,),
        scenarios=default.scenarios,
        seeds=(3, 4),
        variants={"dt=0.1": variants["dt=0.1"]},
    )
    rows = [row for cell in sweep.cells() for row in run_cell(cell, operator_factory)]
    collisions = {f: sum(r["collision"] for r in rows if r["filter"] == f) for f in sweep.filters}
    assert collisions == {"harmonic": 0, "harmonic-no-robust": 2}


def test_tradeoff_points_pool_each_filter_and_the_figure_is_a_png():
    rows = [
        {"filter": f, "operator": "o", "scenario": "s", "variant": v, **values}
        for f, v, values in (
            ("a", "x", {"collision": False, "min_clearance": 0.2, "intervention_rate": 0.5}),
            ("a", "y", {"collision": True, "min_clearance": -0.01, "intervention_rate": 0.7}),
            ("b", "x", {"collision": False, "min_clearance": 0.1, "intervention_rate": 0.1}),
        )
    ]
    for row in rows:
        row["mean_abs_intervention"] = 2.0 * row["intervention_rate"]
    a, b = tradeoff_points(rows)
    assert (a["filter"], a["episodes"], a["collision_rate"]) == ("a", 2, 0.5)
    assert a["worst_clearance"] == -0.01 and a["intervention_rate"] == pytest.approx(0.6)
    assert (a["collision_low"], a["collision_high"]) == wilson_interval(1, 2)
    assert b["mean_abs_intervention"] == pytest.approx(0.2) and b["collision_rate"] == 0.0
    by_variant = tradeoff_points(rows, by=("filter", "variant"))
    assert [(p["filter"], p["variant"]) for p in by_variant] == [("a", "x"), ("a", "y"), ("b", "x")]
    png = tradeoff_figure(rows, ["variant"])
    assert png.startswith(b"\x89PNG") and len(png) > 10_000


def test_trade_off_labels_clear_each_other_and_stay_below_the_axes_top():
    assert free_label_height(0.5, 0.4, []) == 0.4
    # A label in the way: the next free height above it.
    assert free_label_height(0.5, 0.4, [(0.6, 0.38)]) == pytest.approx(0.4 + LABEL_STEP)
    assert free_label_height(0.5, 0.4, [(0.6, 0.42)]) == pytest.approx(0.4 + 2 * LABEL_STEP)
    # Far enough to the side, no label is in the way.
    assert free_label_height(0.5, 0.4, [(0.5 + LABEL_WIDTH, 0.4)]) == 0.4
    # Near the top the label goes below its point instead of over the panel's title.
    column = [(0.5, LABEL_TOP - k * LABEL_STEP) for k in range(3)]
    height = free_label_height(0.5, LABEL_TOP - 0.01, column)
    assert height <= LABEL_TOP
    assert all(abs(height - y) >= LABEL_STEP for _, y in column)
    placed: list[tuple[float, float]] = []
    for _ in range(12):
        placed.append((0.5, free_label_height(0.5, 0.9, placed)))
    heights = sorted(y for _, y in placed)
    assert max(heights) <= LABEL_TOP
    assert np.all(np.diff(heights) >= LABEL_STEP - 1e-9)


def test_a_metric_registered_only_in_this_process_is_refused_by_pool_workers(tmp_path, monkeypatch):
    extra = Metric("steps_squared", "lower", False, "", "steps^2", lambda view: len(view) ** 2)
    monkeypatch.setitem(METRICS, extra.name, extra)
    with pytest.raises(ValueError, match="another metric set"):
        run_sweep(ONE_CELL, tmp_path, operator_factory, workers=2, progress=False, report=False)


def _grid_rows(filters, operators, variants, seeds=3):
    """Episode rows where filter "none" ignores the variant (same episodes in every variant)."""
    rows = []
    for f in filters:
        for o in operators:
            for k, v in enumerate(variants):
                for seed in range(seeds):
                    shift = 0.0 if f == "none" else 0.01 * k
                    rows.append(
                        {
                            "filter": f,
                            "operator": o,
                            "scenario": "paper-room",
                            "variant": v,
                            "collision": seed == 0 and f == "none",
                            "success": seed > 0,
                            "R_m": 0.3 + 0.05 * seed + shift,
                            "min_clearance": -0.07 + 0.05 * seed + shift,
                            "intervention_rate": 0.1 * seed,
                            "mean_abs_intervention": 0.2 * seed,
                            "filter_time_us": 10.0 + seed + k,  # a clock: differs anyway
                        }
                    )
    return rows


def _png_size(png: bytes) -> tuple[int, int]:
    return int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")


class InlineExecutor(Executor):
    """Runs each submitted call at once, recording the function's name."""

    def __init__(self) -> None:
        self.submitted: list[str] = []

    def submit(self, fn, /, *args, **kwargs) -> Future:
        self.submitted.append(fn.__name__)
        future: Future = Future()
        future.set_result(fn(*args, **kwargs))
        return future


def test_a_report_whose_figures_an_executor_draws_writes_the_same_files(tmp_path):
    rows = _grid_rows(["harmonic", "none"], ["worst-case"], ["paper", "dt=0.1"])
    here = write_report(rows, ["variant"], tmp_path / "here")
    executor = InlineExecutor()
    drawn = write_report(rows, ["variant"], tmp_path / "drawn", executor=executor)
    assert executor.submitted == ["summary_figure", "tradeoff_figure"]
    assert list(drawn) == list(here)
    for key, path in here.items():
        assert drawn[key].name == path.name
        assert drawn[key].read_bytes() == path.read_bytes(), key


def test_a_filter_that_ignores_an_axis_is_shown_once():
    rows = _grid_rows(["harmonic", "none"], ["worst-case"], ["paper", "beta=0.2", "dt=0.1"])
    summary = summarize(rows, ["variant"])
    repeats = repeated_cells(summary, ["variant"])
    labels = {i: (summary[i]["filter"], summary[i]["variant"]) for i in repeats}
    assert labels == {4: ("none", "beta=0.2"), 5: ("none", "dt=0.1")}
    assert all(value == ("variant", "paper") for value in repeats.values())


def test_summary_figure_stays_readable_for_many_groups():
    filters = [f"filter-{k}" for k in range(9)] + ["none"]
    variants = ["paper", "dt=0.1", "omega_max=1", "beta=0.2"]
    rows = _grid_rows(filters, ["goal-seeking", "worst-case", "delayed"], variants, seeds=2)
    summary = summarize(rows, ["variant"])
    assert len(summary) == 120
    png = summary_figure(summary, ["variant"])
    width, height = _png_size(png)
    assert png.startswith(b"\x89PNG")
    assert width < 2400 and height < 2400  # a grid, not one 120-row list
    wide = summarize(
        _grid_rows(filters[:3], ["worst-case"], [f"v{k}" for k in range(12)]), ["variant"]
    )
    width, height = _png_size(summary_figure(wide, ["variant"]))
    assert width < 2400 and height < 2400  # 12 columns: the two heatmaps stacked
    assert obstacle_radii("paper-room") == [0.37]  # the R_m colour bar's reference line
    assert obstacle_radii("random") == []


def test_summary_markdown_has_the_headline_columns_only():
    rows = _grid_rows(["harmonic", "none"], ["worst-case"], ["paper"])
    text = markdown_table(summarize(rows, ["variant"]), ["variant"])
    head = text.splitlines()[0]
    for column in ("collision", "success", "R_m", "min_clearance", "intervention_rate"):
        assert f" {column} " in head
    for column in ("hunting", "mean_k_s", "filter_time_us", "fallback_steps"):
        assert column not in head
    assert "summary.csv" in text
