"""Each per-episode metric on a hand-made trajectory, and on a real episode."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents import make_operator
from shared_env import SharedControlEnv
from shared_env.analysis.metrics import (
    CORE_METRICS,
    METRICS,
    EpisodeView,
    Metric,
    chattering,
    collided,
    convergence,
    episode_metrics,
    episode_summary,
    fallback_counts,
    filter_time_per_step,
    full_authority_fraction,
    hunting,
    intervention,
    metric_set_signature,
    path_length,
    register_metric,
    time_to_target,
    timing_metrics,
)
from shared_env.analysis.rollout import Trajectory, run_episode
from shared_env.config import EnvConfig
from shared_env.model.theory import convergence_time_bound

DT = 0.1
DEFAULT_RECORD = {
    "t": 0.0,
    "u_h": 0.0,
    "u_a": 0.0,
    "omega_command": 0.0,
    "omega": 0.0,
    "k_s": 0.0,
    "zone": "safe",
    "active_obstacle": -1,
    "theta_d": 0.0,
    "theta_tilde": 0.0,
    "adversarial": False,
    "clearance": 1.0,
    "step_clearance": 1.0,
    "step_center_distance": 2.0,
    "target_distance": 1.0,
    "singular_offset": 0.0,
    "step_guard": False,
    "goal_switched": False,
    "feasible": True,
    "fallback": False,
    "x": 0.0,
    "y": 0.0,
    "theta": 0.0,
    "action": 0.0,
    "reward": 0.0,
}


def trajectory_of(columns: dict, start=(0.0, 0.0, 0.0), last_info=None, truncated=False):
    """A Trajectory whose records hold the given columns (other keys at their defaults)."""
    n = len(next(iter(columns.values())))
    records = []
    for k in range(n):
        record = dict(DEFAULT_RECORD)
        record["t"] = (k + 1) * DT
        for key, values in columns.items():
            record[key] = values[k]
        records.append(record)
    return Trajectory(
        start=start,
        target=(5.0, 5.0),
        obstacles=np.zeros((0, 5)),
        bounds=(-10.0, 10.0, -10.0, 10.0),
        start_clearance=1.0,
        start_center_distance=2.0,
        records=records,
        truncated=truncated,
        last_info=last_info or {},
    )


def test_collision_is_a_negative_step_clearance():
    assert not collided(trajectory_of({"step_clearance": [0.3, 0.0, 0.2]}))
    assert collided(trajectory_of({"step_clearance": [0.3, -1e-6, 0.2]}))


def test_r_m_and_min_clearance_include_the_start():
    trajectory = trajectory_of({"step_center_distance": [1.5, 0.9, 1.2]})
    row = episode_summary(trajectory, DT)
    assert row["R_m"] == 0.9
    trajectory.start_center_distance = 0.5
    assert episode_summary(trajectory, DT)["R_m"] == 0.5
    trajectory = trajectory_of({"step_clearance": [0.4, 0.2, 0.3]})
    assert episode_summary(trajectory, DT)["min_clearance"] == 0.2


def test_time_in_danger_counts_danger_steps():
    zones = ["safe", "danger", "danger", "hysteresis", "danger"]
    assert episode_summary(trajectory_of({"zone": zones}), DT)["time_in_danger"] == pytest.approx(
        3 * DT
    )


def test_success_timeout_and_time_to_target():
    ok = trajectory_of({"x": [0.0] * 7}, last_info={"success": True})
    assert time_to_target(ok, DT) == pytest.approx(0.7)
    assert episode_summary(ok, DT)["success"] and not episode_summary(ok, DT)["timeout"]
    late = trajectory_of({"x": [0.0] * 7}, last_info={"success": False}, truncated=True)
    assert math.isnan(time_to_target(late, DT))
    assert episode_summary(late, DT)["timeout"]
    crashed = trajectory_of({"x": [0.0] * 3}, last_info={"collision": True}, truncated=True)
    assert not episode_summary(crashed, DT)["timeout"]


def test_path_length_of_a_circle_arc_is_v_times_time():
    # Poses on a circle of radius R = v / omega, written in closed form (no arc_step).
    v, omega, n = 0.3, 1.3, 25
    radius = v / omega
    angles = omega * DT * np.arange(1, n + 1)
    x = radius * np.sin(angles)
    y = radius * (1.0 - np.cos(angles))
    trajectory = trajectory_of({"x": list(x), "y": list(y), "omega": [omega] * n})
    assert path_length(trajectory, DT) == pytest.approx(v * DT * n, rel=1e-12)
    straight = trajectory_of({"x": [0.3, 0.6, 1.0], "y": [0.0, 0.0, 0.0]})
    assert path_length(straight, DT) == pytest.approx(1.0)


def test_intervention_rate_mean_and_integral():
    trajectory = trajectory_of(
        {"omega_command": [0.0, 1.0, 0.5, -1.0], "u_h": [0.0, 0.9, 0.5, 1.0]}
    )
    # gaps 0, 0.1, 0, 2 -> above 0.05: two of four
    result = intervention(trajectory, DT, threshold=0.05)
    assert result["intervention_rate"] == 0.5
    assert result["mean_abs_intervention"] == pytest.approx(2.1 / 4)
    assert result["integrated_abs_intervention"] == pytest.approx(2.1 * DT)
    assert intervention(trajectory, DT, threshold=0.5)["intervention_rate"] == 0.25
    with pytest.raises(ValueError, match="threshold"):
        intervention(trajectory, DT, threshold=-1.0)


def test_mean_k_s_and_full_authority():
    trajectory = trajectory_of({"k_s": [0.0, 0.5, 1.0, 0.0]})
    assert episode_summary(trajectory, DT)["mean_k_s"] == pytest.approx(0.375)
    assert full_authority_fraction(trajectory) == 0.5


def test_hunting_counts_entries_into_danger():
    zones = ["safe", "danger", "danger", "hysteresis", "danger", "safe", "danger"]
    assert hunting(trajectory_of({"zone": zones})) == 3
    assert hunting(trajectory_of({"zone": ["danger", "safe", "danger"]})) == 2
    assert hunting(trajectory_of({"zone": ["safe", "hysteresis"]})) == 0


def test_chattering_sign_changes_and_rate_rms():
    omega = [1.0, -1.0, 0.0, -1.0, 2.0]
    result = chattering(trajectory_of({"omega": omega}), DT)
    # non-zero signs + - - +: two changes over 5 steps of 0.1 s
    assert result["omega_sign_changes_per_s"] == pytest.approx(2 / 0.5)
    rates = np.array([-2.0, 1.0, -1.0, 3.0]) / DT
    assert result["omega_rate_rms"] == pytest.approx(math.sqrt(np.mean(rates**2)))


def test_convergence_time_against_the_corrected_bound():
    k_a1, alpha, eps = 1.5, 0.5, 0.1
    columns = {
        "theta_tilde": [1.0, 0.5, 0.2, 0.05, 0.02, 0.3],
        "goal_switched": [True, False, False, False, False, False],
        "active_obstacle": [0, 0, 0, 0, 0, -1],
    }
    result = convergence(trajectory_of(columns), DT, k_a1, alpha, eps, tolerance=0.1)
    bound = convergence_time_bound(1.0, k_a1, alpha, eps)
    assert result["convergence_events"] == 1
    assert result["convergence_time_max"] == pytest.approx(3 * DT)
    assert result["convergence_bound_ratio_max"] == pytest.approx(3 * DT / bound)
    assert result["convergence_bound_violations"] == 0
    # with a huge gain the bound (about 0.0015 s) is far shorter than the 0.3 s measured
    strict = convergence(trajectory_of(columns), DT, 1e4, alpha, eps, tolerance=0.1)
    assert strict["convergence_bound_violations"] == 1
    # the field switches off before convergence and before the bound has elapsed: not judged
    cut = dict(columns, active_obstacle=[0, 0, -1, -1, -1, -1])
    assert (
        convergence(trajectory_of(cut), DT, k_a1, alpha, eps)["convergence_bound_violations"] == 0
    )
    assert math.isnan(convergence(trajectory_of(cut), DT, k_a1, alpha, eps)["convergence_time_max"])
    # ... but after the bound has elapsed it is a violation
    assert convergence(trajectory_of(cut), DT, 1e4, alpha, eps)["convergence_bound_violations"] == 1
    with pytest.raises(ValueError, match="tolerance"):
        convergence(trajectory_of(columns), DT, k_a1, alpha, eps, tolerance=0.0)


def test_fallback_and_infeasible_counts():
    trajectory = trajectory_of(
        {"feasible": [True, False, False, True], "fallback": [False, True, False, False]}
    )
    assert fallback_counts(trajectory) == {"infeasible_steps": 2, "fallback_steps": 1}


def test_filter_time_per_step_is_the_mean_duration():
    assert filter_time_per_step([1e-6, 3e-6]) == pytest.approx(2e-6)
    assert math.isnan(filter_time_per_step([]))
    with pytest.raises(ValueError, match="durations"):
        filter_time_per_step([1e-6, -1.0])


def test_episode_metrics_on_a_real_episode():
    config = EnvConfig.from_mapping({"guarantees": "ignore", "max_steps": 400})
    env = SharedControlEnv(scenario="paper-room", config=config)
    trajectory = run_episode(env, make_operator("worst-case"), seed=2)
    row = episode_metrics(trajectory, config)
    assert tuple(row) == tuple(METRICS)
    assert math.isnan(row["filter_time_us"])  # no measured durations given
    assert set(CORE_METRICS) <= set(row)
    assert row["collision"] == bool(trajectory.last_info["collision"])
    # constant speed on exact arcs: the path is v * t
    assert row["path_length"] == pytest.approx(config.robot.v * config.dt * len(trajectory))
    assert row["hunting"] >= 1 and row["convergence_events"] >= 1


# --- the registry -------------------------------------------------------------------------------
def test_every_metric_is_declared_once_with_a_direction_kind_and_description():
    assert len(METRICS) == len(set(METRICS))
    for name, metric in METRICS.items():
        assert metric.name == name
        assert metric.better in ("higher", "lower")
        assert isinstance(metric.binary, bool) and metric.description
    assert METRICS["min_clearance"].better == "higher" and METRICS["collision"].binary
    assert METRICS["mean_abs_intervention"].unit == "rad/s"
    assert "mean_intervention" not in METRICS  # the name says |.|, not a square
    assert timing_metrics() == ("filter_time_us",)


def test_registry_values_match_the_metric_functions_on_a_hand_made_episode():
    columns = {
        "omega_command": [0.0, 1.0, 0.5, -1.0],
        "u_h": [0.0, 0.9, 0.5, 1.0],
        "omega": [0.0, 1.0, 0.5, -1.0],
        "k_s": [0.0, 0.5, 1.0, 0.0],
        "zone": ["safe", "danger", "danger", "safe"],
        "step_clearance": [0.3, 0.2, -0.01, 0.1],
    }
    trajectory = trajectory_of(columns)
    config = EnvConfig.from_mapping({"dt": DT})
    row = episode_metrics(trajectory, config, filter_durations=[1e-6, 3e-6])
    assert row["mean_abs_intervention"] == intervention(trajectory, DT)["mean_abs_intervention"]
    assert row["collision"] is True and row["hunting"] == 1
    assert row["filter_time_us"] == pytest.approx(2.0)
    assert row["omega_rate_rms"] == chattering(trajectory, DT)["omega_rate_rms"]


def test_episode_view_reads_each_column_once():
    trajectory = trajectory_of({"k_s": [0.0, 1.0]})
    reads = []
    original = trajectory.column

    def counting(key):
        reads.append(key)
        return original(key)

    trajectory.column = counting
    episode_metrics(trajectory, EnvConfig())
    assert len(reads) == len(set(reads))
    view = EpisodeView(trajectory, EnvConfig())
    assert len(view) == 2 and view.start == trajectory.start


def test_the_metric_set_signature_names_every_metric_and_version(monkeypatch):
    signature = metric_set_signature()
    assert [name for name, _ in signature["metrics"]] == list(METRICS)
    changed = dict(METRICS)
    old = changed["hunting"]
    changed["hunting"] = Metric(
        old.name, old.better, old.binary, old.unit, old.description, old.compute, version=2
    )
    assert metric_set_signature(changed) != signature
    monkeypatch.setattr("shared_env.analysis.metrics.METRICS", dict(METRICS))
    register_metric(Metric("always_one", "higher", False, "", "a constant", lambda view: 1.0))
    from shared_env.analysis import metrics

    assert "always_one" in metrics.METRICS and metric_set_signature() != signature
    with pytest.raises(ValueError, match="always_one"):
        register_metric(Metric("always_one", "higher", False, "", "again", lambda view: 1.0))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"name": "no spaces"}, "name="),
        ({"better": "max"}, "better="),
        ({"version": 0}, "version="),
    ],
)
def test_bad_metric_declarations_raise(kwargs, message):
    spec = {
        "name": "ok",
        "better": "lower",
        "binary": False,
        "unit": "",
        "description": "d",
        "compute": len,
        **kwargs,
    }
    with pytest.raises(ValueError, match=message):
        Metric(**spec)
