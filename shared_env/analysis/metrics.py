"""Per-episode metrics of a recorded rollout (one definition each, used by scripts and benchmarks).

A :class:`~shared_env.analysis.rollout.Trajectory` holds one row per step; each metric here
reads it.
:func:`episode_summary` gives the core metrics (:data:`CORE_METRICS`) that ``scripts/rollout.py``
prints; :func:`episode_metrics` gives every metric of the benchmark (:data:`BENCHMARK_METRICS`):

=============================  ==============================================================
metric                         definition
=============================  ==============================================================
collision                      some step's arc came closer than r_o to an obstacle centre
R_m                            Eq. (29): least distance to an obstacle centre (m)
min_clearance                  least d - r_o (m); negative on a collision
time_in_danger                 seconds the filter decided inside a danger set M_d
success / timeout              reached the target / ran out of steps with no other outcome
time_to_target                 seconds until the target was reached (NaN without success)
path_length                    length of the travelled arcs (m)
intervention_rate              fraction of steps with |omega_command - u_h| > threshold
mean_intervention              mean |omega_command - u_h| (rad/s)
integrated_intervention        sum of |omega_command - u_h| dt (rad)
mean_k_s                       mean allocation k_s
full_authority_fraction        fraction of steps with k_s = 0 (omega = u_h by construction)
hunting                        number of entries into a danger set M_d
omega_sign_changes_per_s       sign changes of the applied omega per second
omega_rate_rms                 RMS of (omega_k - omega_{k-1}) / dt (rad/s^2)
convergence_events             field activations (a new goal point, Sec. 3.3)
convergence_time_max           longest time for |theta_tilde| to fall below the tolerance
convergence_bound_ratio_max    largest measured time / corrected bound (theory module)
convergence_bound_violations   activations whose error outlived bound + one step
infeasible_steps               steps where the filter found no command meeting its constraints
fallback_steps                 steps whose command came from the filter's fallback rule
=============================  ==============================================================

omega_command is the filter's rate before the plant's limits, so the intervention metrics measure
the filter and not the actuator; the chattering metrics use the applied omega.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from shared_env.model.dynamics import sinc
from shared_env.model.theory import convergence_time_bound

#: |omega_command - u_h| (rad/s) above which a step counts as an intervention.
INTERVENTION_THRESHOLD = 0.05
#: |theta_tilde| (rad) below which the heading error counts as converged. In discrete time the
#: sliding mode of Eq. (12) keeps a residual of the order of (k_a1 + 2 k_a2) dt around 0.
CONVERGENCE_TOLERANCE = 0.1

#: Metric names in the order tables print them.
CORE_METRICS = (
    "steps",
    "collision",
    "success",
    "out_of_bounds",
    "timeout",
    "R_m",
    "min_clearance",
    "mean_k_s",
    "time_in_danger",
)


def min_center_distance(trajectory: Any) -> float:
    """R_m of Eq. (29): the least distance from the robot to an obstacle centre (m).

    Taken over the exact arcs of every step (``step_center_distance``), with the start pose.
    """
    values = trajectory.column("step_center_distance")
    start = trajectory.start_center_distance
    return float(min(np.min(values), start)) if values.size else float(start)


def min_clearance(trajectory: Any) -> float:
    """The least clearance d - r_o over the episode (m); negative means a collision."""
    values = trajectory.column("step_clearance")
    start = trajectory.start_clearance
    return float(min(np.min(values), start)) if values.size else float(start)


def mean_allocation(trajectory: Any) -> float:
    """Mean k_s over the steps of the episode."""
    values = trajectory.column("k_s")
    return float(np.mean(values)) if values.size else 0.0


def time_in_danger(trajectory: Any, dt: float) -> float:
    """Seconds the filter spent deciding inside a danger set M_d."""
    zones = trajectory.column("zone")
    return float(np.count_nonzero(zones == "danger") * dt)


def episode_summary(trajectory: Any, dt: float) -> dict[str, Any]:
    """The core metrics of one episode."""
    last = trajectory.last_info
    collision = bool(last.get("collision", False))
    success = bool(last.get("success", False))
    out_of_bounds = bool(last.get("out_of_bounds", False))
    return {
        "steps": len(trajectory),
        "collision": collision,
        "success": success,
        "out_of_bounds": out_of_bounds,
        "timeout": bool(trajectory.truncated and not (collision or success or out_of_bounds)),
        "R_m": min_center_distance(trajectory),
        "min_clearance": min_clearance(trajectory),
        "mean_k_s": mean_allocation(trajectory),
        "time_in_danger": time_in_danger(trajectory, dt),
    }


#: Every per-episode metric of :func:`episode_metrics`, in table order.
BENCHMARK_METRICS = (
    "steps",
    "collision",
    "success",
    "out_of_bounds",
    "timeout",
    "R_m",
    "min_clearance",
    "time_in_danger",
    "time_to_target",
    "path_length",
    "intervention_rate",
    "mean_intervention",
    "integrated_intervention",
    "mean_k_s",
    "full_authority_fraction",
    "hunting",
    "omega_sign_changes_per_s",
    "omega_rate_rms",
    "convergence_events",
    "convergence_time_max",
    "convergence_bound_ratio_max",
    "convergence_bound_violations",
    "infeasible_steps",
    "fallback_steps",
)


def collided(trajectory: Any) -> bool:
    """Some step's exact arc came closer than r_o to an obstacle (the env's collision flag)."""
    values = trajectory.column("step_clearance")
    return bool(values.size and np.min(values) < 0.0)


def time_to_target(trajectory: Any, dt: float) -> float:
    """Seconds until the target was reached; NaN if the episode did not end in success."""
    if not bool(trajectory.last_info.get("success", False)):
        return math.nan
    return len(trajectory) * dt


def path_length(trajectory: Any, dt: float) -> float:
    """Length of the travelled path (m): the sum of the exact arcs of Eq. (1).

    Each step moves along an arc of turn omega dt whose chord is the distance between the
    recorded poses; the arc is chord / sinc(omega dt / 2).
    """
    if not len(trajectory):
        return 0.0
    x = np.concatenate(([trajectory.start[0]], trajectory.column("x")))
    y = np.concatenate(([trajectory.start[1]], trajectory.column("y")))
    chords = np.hypot(np.diff(x), np.diff(y))
    omega = trajectory.column("omega")
    return float(sum(c / sinc(0.5 * w * dt) for c, w in zip(chords, omega, strict=True)))


def intervention(
    trajectory: Any, dt: float, threshold: float = INTERVENTION_THRESHOLD
) -> dict[str, float]:
    """Intervention rate (|omega_command - u_h| > threshold), mean and integrated |omega - u_h|."""
    if threshold < 0 or not math.isfinite(threshold):
        raise ValueError(f"threshold={threshold!r} is invalid: must be a finite number >= 0")
    if not len(trajectory):
        return {"intervention_rate": 0.0, "mean_intervention": 0.0, "integrated_intervention": 0.0}
    gap = np.abs(trajectory.column("omega_command") - trajectory.column("u_h"))
    return {
        "intervention_rate": float(np.mean(gap > threshold)),
        "mean_intervention": float(np.mean(gap)),
        "integrated_intervention": float(np.sum(gap) * dt),
    }


def full_authority_fraction(trajectory: Any) -> float:
    """Fraction of steps with k_s = 0, where Eq. (2) gives omega = u_h: the operator alone."""
    values = trajectory.column("k_s")
    return float(np.mean(values == 0.0)) if values.size else 1.0


def hunting(trajectory: Any) -> int:
    """Entries into a danger set M_d: steps in M_d whose previous step was not (a first step in
    M_d counts as an entry). Switching between two overlapping danger sets is not an entry."""
    zones = trajectory.column("zone")
    if not zones.size:
        return 0
    inside = zones == "danger"
    previous = np.concatenate(([False], inside[:-1]))
    return int(np.count_nonzero(inside & ~previous))


def chattering(trajectory: Any, dt: float) -> dict[str, float]:
    """Sign changes of the applied omega per second and the RMS of d omega / dt.

    A sign change is a step whose omega has the opposite sign of the last non-zero omega before
    it; zeros neither count nor reset. The rate is (omega_k - omega_{k-1}) / dt over consecutive
    steps.
    """
    omega = trajectory.column("omega")
    if omega.size < 2:
        return {"omega_sign_changes_per_s": 0.0, "omega_rate_rms": 0.0}
    signs = np.sign(omega)
    signs = signs[signs != 0.0]
    changes = int(np.count_nonzero(signs[1:] != signs[:-1])) if signs.size > 1 else 0
    rate = np.diff(omega) / dt
    return {
        "omega_sign_changes_per_s": changes / (omega.size * dt),
        "omega_rate_rms": float(np.sqrt(np.mean(rate * rate))),
    }


def convergence(
    trajectory: Any,
    dt: float,
    k_a1: float,
    alpha: float,
    eps: float,
    tolerance: float = CONVERGENCE_TOLERANCE,
) -> dict[str, float]:
    """theta_tilde convergence after each field activation, against the corrected bound.

    An activation is a step where the filter switched a field on (``goal_switched``), with
    heading error tt_0. Its convergence time is the time until |theta_tilde| <= ``tolerance``
    while the same obstacle's field stays on; the bound is
    :func:`shared_env.model.theory.convergence_time_bound` (tt_0, k_a1, alpha, eps). An activation
    violates the bound when its error outlives bound + dt (one step of zero-order hold), whether
    it converged later or the field switched off first. Activations cut short before the bound
    has elapsed are not judged.
    """
    if tolerance <= 0 or not math.isfinite(tolerance):
        raise ValueError(f"tolerance={tolerance!r} is invalid: must be a finite number > 0")
    result = {
        "convergence_events": 0,
        "convergence_time_max": math.nan,
        "convergence_bound_ratio_max": math.nan,
        "convergence_bound_violations": 0,
    }
    if not len(trajectory):
        return result
    switched = trajectory.column("goal_switched").astype(bool)
    active = trajectory.column("active_obstacle")
    error = np.abs(trajectory.column("theta_tilde"))
    times: list[float] = []
    ratios: list[float] = []
    violations = 0
    starts = np.flatnonzero(switched)
    for k0 in starts:
        bound = convergence_time_bound(float(error[k0]), k_a1, alpha, eps)
        elapsed = math.nan
        last = k0
        for k in range(k0, len(trajectory)):
            if active[k] != active[k0] or (k > k0 and switched[k]):
                break
            last = k
            if error[k] <= tolerance:
                elapsed = (k - k0) * dt
                break
        if math.isnan(elapsed):
            survived = (last - k0 + 1) * dt
            if survived > bound + dt:
                violations += 1
            continue
        times.append(elapsed)
        if bound > 0.0:
            ratios.append(elapsed / bound)
        if elapsed > bound + dt:
            violations += 1
    result["convergence_events"] = int(starts.size)
    if times:
        result["convergence_time_max"] = float(max(times))
    if ratios:
        result["convergence_bound_ratio_max"] = float(max(ratios))
    result["convergence_bound_violations"] = violations
    return result


def fallback_counts(trajectory: Any) -> dict[str, int]:
    """Steps where the filter was infeasible, and steps that used its fallback rule."""
    feasible = trajectory.column("feasible").astype(bool)
    fallback = trajectory.column("fallback").astype(bool)
    return {
        "infeasible_steps": int(np.count_nonzero(~feasible)),
        "fallback_steps": int(np.count_nonzero(fallback)),
    }


def filter_time_per_step(durations_s: Any) -> float:
    """Mean filter compute time per step (s) from the measured per-call durations."""
    values = np.asarray(durations_s, dtype=np.float64)
    if values.size == 0:
        return math.nan
    if np.any(values < 0) or not np.all(np.isfinite(values)):
        raise ValueError("durations_s is invalid: durations must be finite and >= 0")
    return float(np.mean(values))


def episode_metrics(
    trajectory: Any,
    config: Any,
    *,
    intervention_threshold: float = INTERVENTION_THRESHOLD,
    convergence_tolerance: float = CONVERGENCE_TOLERANCE,
) -> dict[str, Any]:
    """Every metric of :data:`BENCHMARK_METRICS` for one episode run with ``config``."""
    dt = config.dt
    ctrl = config.controller
    row = episode_summary(trajectory, dt)
    row["collision"] = collided(trajectory)
    row["time_to_target"] = time_to_target(trajectory, dt)
    row["path_length"] = path_length(trajectory, dt)
    row.update(intervention(trajectory, dt, intervention_threshold))
    row["full_authority_fraction"] = full_authority_fraction(trajectory)
    row["hunting"] = hunting(trajectory)
    row.update(chattering(trajectory, dt))
    row.update(convergence(trajectory, dt, ctrl.k_a1, ctrl.alpha, ctrl.eps, convergence_tolerance))
    row.update(fallback_counts(trajectory))
    return {key: row[key] for key in BENCHMARK_METRICS}


def format_table(rows: list[dict[str, Any]], columns: list[str] | None = None) -> str:
    """A plain-text table of dict rows (floats to 4 significant digits)."""
    if not rows:
        return "(no rows)"
    columns = columns or list(rows[0])

    def cell(value: Any) -> str:
        if isinstance(value, bool):
            return "yes" if value else "no"
        if isinstance(value, float):
            return "nan" if math.isnan(value) else f"{value:.4g}"
        return str(value)

    body = [[cell(row.get(c, "")) for c in columns] for row in rows]
    widths = [max(len(c), *(len(r[k]) for r in body)) for k, c in enumerate(columns)]
    lines = ["  ".join(c.rjust(w) for c, w in zip(columns, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(v.rjust(w) for v, w in zip(r, widths, strict=True)) for r in body]
    return "\n".join(lines)
