"""Per-episode metrics of a recorded rollout (one definition each, used by scripts and benchmarks).

A :class:`~shared_env.analysis.rollout.Trajectory` holds one row per step; each metric here
reads it. :func:`episode_summary` gives the core metrics (:data:`CORE_METRICS`) that
``scripts/rollout.py`` prints. The benchmark's metrics form a registry, :data:`METRICS`: each
:class:`Metric` is declared once with its name, which direction is better, whether it is a
yes/no outcome, its unit, a description and the function computing it. The registry gives the
columns of the benchmark's episode rows (:func:`episode_metrics`), the statistics of its
summary (``shared_env.analysis.report``) and part of every benchmark cell's key
(:func:`metric_set_signature`), so stored cells computed with another metric set are never
reused. Adding a metric is one :func:`register_metric` call (or one entry of the list below).

The registered metrics, in table order: steps; collision, success, out_of_bounds, timeout (yes/no
outcomes); R_m (Eq. 29) and min_clearance (least d - r_o); time_in_danger, time_to_target,
path_length; intervention_rate (share of steps with |omega_command - u_h| above
:data:`INTERVENTION_THRESHOLD`), mean_abs_intervention (mean |omega_command - u_h|, rad/s),
integrated_abs_intervention (sum of |omega_command - u_h| dt, rad); mean_k_s,
full_authority_fraction (share of steps with k_s = 0); hunting (entries into M_d);
omega_sign_changes_per_s and omega_rate_rms (chattering); convergence_events,
convergence_time_max, convergence_bound_ratio_max and convergence_bound_violations (theta_tilde
after each field activation against the corrected bound); infeasible_steps, fallback_steps;
filter_time_us (measured with a clock).

omega_command is the filter's rate before the plant's limits, so the intervention metrics measure
the filter and not the actuator; the chattering metrics use the applied omega.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from shared_env.model.dynamics import sinc
from shared_env.model.theory import convergence_time_bound

#: |omega_command - u_h| (rad/s) above which a step counts as an intervention.
INTERVENTION_THRESHOLD = 0.05
#: |theta_tilde| (rad) below which the heading error counts as converged. In discrete time the
#: sliding mode of Eq. (12) keeps a residual of the order of (k_a1 + 2 k_a2) dt around 0.
CONVERGENCE_TOLERANCE = 0.1

#: Columns that identify the cell of a benchmark row (followed by the sweep's variant and axis
#: columns and the seed).
CELL_COLUMNS = ("filter", "operator", "scenario")
#: Column of a benchmark row's configuration variant (when the sweep has variants).
VARIANT_COLUMN = "variant"

#: Metric names that ``scripts/rollout.py`` prints, in table order.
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
        return {
            "intervention_rate": 0.0,
            "mean_abs_intervention": 0.0,
            "integrated_abs_intervention": 0.0,
        }
    gap = np.abs(trajectory.column("omega_command") - trajectory.column("u_h"))
    return {
        "intervention_rate": float(np.mean(gap > threshold)),
        "mean_abs_intervention": float(np.mean(gap)),
        "integrated_abs_intervention": float(np.sum(gap) * dt),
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


# --- the registry -----------------------------------------------------------------------------
Better = Literal["higher", "lower"]


class EpisodeView:
    """One episode as the metrics read it: the trajectory (each column read once), the
    configuration it ran with and, when the caller measured them, the filter's per-step wall
    times (s). Attributes other than these are the trajectory's."""

    def __init__(
        self, trajectory: Any, config: Any, filter_durations: Sequence[float] | None = None
    ) -> None:
        self.trajectory = trajectory
        self.config = config
        self.filter_durations = filter_durations
        self._columns: dict[str, np.ndarray] = {}
        self._groups: dict[Callable[..., Any], Any] = {}

    def __len__(self) -> int:
        return len(self.trajectory)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.trajectory, name)

    def column(self, key: str) -> np.ndarray:
        """The values of one recorded key over the steps (read once)."""
        if key not in self._columns:
            self._columns[key] = self.trajectory.column(key)
        return self._columns[key]

    def group(self, compute: Callable[[EpisodeView], Mapping[str, Any]]) -> Mapping[str, Any]:
        """``compute(self)``, evaluated once: several metrics that share one computation."""
        if compute not in self._groups:
            self._groups[compute] = compute(self)
        return self._groups[compute]


@dataclass(frozen=True)
class Metric:
    """One per-episode metric, declared once for the tables, the summary and the cell key.

    Attributes:
        name: column name in the episode rows and prefix of the summary's columns.
        better: "higher" or "lower": which direction is better (the summary's worst episode is
            the opposite extreme).
        binary: a yes/no outcome (summarised as a rate with a Wilson interval) rather than a
            continuous value (Student-t interval).
        unit: physical unit ("" for counts, rates and flags).
        description: what it measures, in one line.
        compute: ``compute(view) -> value`` for an :class:`EpisodeView`.
        version: raise it when the definition changes, so stored benchmark cells computed with
            the old definition are recomputed.
        in_table: shown in the Markdown summary (the CSV has every metric).
        timing: measured with a clock, so it differs between runs of the same episode.
    """

    name: str
    better: Better
    binary: bool
    unit: str
    description: str
    compute: Callable[[EpisodeView], Any]
    version: int = 1
    in_table: bool = False
    timing: bool = False

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ValueError(f"name={self.name!r} is invalid: a metric name is an identifier")
        if self.better not in ("higher", "lower"):
            raise ValueError(f"better={self.better!r} is invalid: choose 'higher' or 'lower'")
        if not isinstance(self.version, int) or self.version < 1:
            raise ValueError(f"version={self.version!r} is invalid: an integer >= 1")

    def worst(self, values: Sequence[float]) -> float:
        """The worst of some values: the minimum if higher is better, else the maximum."""
        return float(min(values) if self.better == "higher" else max(values))


#: Every benchmark metric by name, in table order; add one with :func:`register_metric`.
METRICS: dict[str, Metric] = {}


def register_metric(metric: Metric) -> Metric:
    """Add a metric to :data:`METRICS` (ValueError if its name is taken)."""
    if metric.name in METRICS:
        raise ValueError(f"metric {metric.name!r} is invalid: a metric of that name exists")
    METRICS[metric.name] = metric
    return metric


def metric_set_signature(metrics: Mapping[str, Metric] | None = None) -> dict[str, Any]:
    """What determines the metric columns: every metric's name and version, and the thresholds
    the definitions use. Part of every benchmark cell key."""
    chosen = METRICS if metrics is None else metrics
    return {
        "metrics": [[m.name, m.version] for m in chosen.values()],
        "intervention_threshold": INTERVENTION_THRESHOLD,
        "convergence_tolerance": CONVERGENCE_TOLERANCE,
    }


def _intervention_group(view: EpisodeView) -> dict[str, float]:
    return intervention(view, view.config.dt)


def _chattering_group(view: EpisodeView) -> dict[str, float]:
    return chattering(view, view.config.dt)


def _convergence_group(view: EpisodeView) -> dict[str, float]:
    ctrl = view.config.controller
    return convergence(view, view.config.dt, ctrl.k_a1, ctrl.alpha, ctrl.eps)


def _from(group: Callable[[EpisodeView], Mapping[str, Any]], key: str) -> Callable[..., Any]:
    def compute(view: EpisodeView) -> Any:
        return view.group(group)[key]

    compute.__name__ = key
    return compute


def _filter_time_us(view: EpisodeView) -> float:
    if view.filter_durations is None:
        return math.nan
    return 1e6 * filter_time_per_step(view.filter_durations)


def _outcome(key: str) -> Callable[[EpisodeView], bool]:
    def compute(view: EpisodeView) -> bool:
        return bool(view.last_info.get(key, False))

    compute.__name__ = key
    return compute


def _timeout(view: EpisodeView) -> bool:
    last = view.last_info
    ended = any(bool(last.get(k, False)) for k in ("collision", "success", "out_of_bounds"))
    return bool(view.truncated and not ended)


for _metric in (
    Metric("steps", "lower", False, "", "steps of the episode", len),
    Metric(
        "collision",
        "lower",
        True,
        "",
        "some step's arc came closer than r_o to an obstacle centre",
        collided,
        in_table=True,
    ),
    Metric("success", "higher", True, "", "reached the target", _outcome("success"), in_table=True),
    Metric("out_of_bounds", "lower", True, "", "left the workspace", _outcome("out_of_bounds")),
    Metric("timeout", "lower", True, "", "ran out of steps with no other outcome", _timeout),
    Metric(
        "R_m",
        "higher",
        False,
        "m",
        "Eq. (29): least distance to an obstacle centre",
        min_center_distance,
        in_table=True,
    ),
    Metric(
        "min_clearance",
        "higher",
        False,
        "m",
        "least d - r_o; negative on a collision",
        min_clearance,
        in_table=True,
    ),
    Metric(
        "time_in_danger",
        "lower",
        False,
        "s",
        "time the filter decided inside a danger set M_d",
        lambda view: time_in_danger(view, view.config.dt),
    ),
    Metric(
        "time_to_target",
        "lower",
        False,
        "s",
        "time until the target was reached (NaN without success)",
        lambda view: time_to_target(view, view.config.dt),
    ),
    Metric(
        "path_length",
        "lower",
        False,
        "m",
        "length of the travelled arcs",
        lambda view: path_length(view, view.config.dt),
    ),
    Metric(
        "intervention_rate",
        "lower",
        False,
        "",
        "fraction of steps with |omega_command - u_h| > INTERVENTION_THRESHOLD",
        _from(_intervention_group, "intervention_rate"),
        in_table=True,
    ),
    Metric(
        "mean_abs_intervention",
        "lower",
        False,
        "rad/s",
        "mean |omega_command - u_h|",
        _from(_intervention_group, "mean_abs_intervention"),
    ),
    Metric(
        "integrated_abs_intervention",
        "lower",
        False,
        "rad",
        "sum of |omega_command - u_h| dt",
        _from(_intervention_group, "integrated_abs_intervention"),
    ),
    Metric("mean_k_s", "lower", False, "", "mean allocation k_s", mean_allocation),
    Metric(
        "full_authority_fraction",
        "higher",
        False,
        "",
        "fraction of steps with k_s = 0 (omega = u_h by construction)",
        full_authority_fraction,
    ),
    Metric("hunting", "lower", False, "", "entries into a danger set M_d", hunting),
    Metric(
        "omega_sign_changes_per_s",
        "lower",
        False,
        "1/s",
        "sign changes of the applied omega per second",
        _from(_chattering_group, "omega_sign_changes_per_s"),
    ),
    Metric(
        "omega_rate_rms",
        "lower",
        False,
        "rad/s^2",
        "RMS of (omega_k - omega_{k-1}) / dt",
        _from(_chattering_group, "omega_rate_rms"),
    ),
    Metric(
        "convergence_events",
        "lower",
        False,
        "",
        "field activations (a new goal point, Sec. 3.3)",
        _from(_convergence_group, "convergence_events"),
    ),
    Metric(
        "convergence_time_max",
        "lower",
        False,
        "s",
        "longest time for |theta_tilde| to fall below CONVERGENCE_TOLERANCE",
        _from(_convergence_group, "convergence_time_max"),
    ),
    Metric(
        "convergence_bound_ratio_max",
        "lower",
        False,
        "",
        "largest measured convergence time / corrected bound",
        _from(_convergence_group, "convergence_bound_ratio_max"),
    ),
    Metric(
        "convergence_bound_violations",
        "lower",
        False,
        "",
        "activations whose heading error outlived the bound + one step",
        _from(_convergence_group, "convergence_bound_violations"),
    ),
    Metric(
        "infeasible_steps",
        "lower",
        False,
        "",
        "steps where the filter found no command meeting its constraints",
        lambda view: fallback_counts(view)["infeasible_steps"],
    ),
    Metric(
        "fallback_steps",
        "lower",
        False,
        "",
        "steps whose command came from the filter's fallback rule",
        lambda view: fallback_counts(view)["fallback_steps"],
    ),
    Metric(
        "filter_time_us",
        "lower",
        False,
        "us",
        "wall time of one direct filter call (Python call overhead included)",
        _filter_time_us,
        timing=True,
    ),
):
    register_metric(_metric)
del _metric


def timing_metrics() -> tuple[str, ...]:
    """Names of the metrics measured with a clock (they differ between runs)."""
    return tuple(name for name, m in METRICS.items() if m.timing)


def episode_metrics(
    trajectory: Any, config: Any, filter_durations: Sequence[float] | None = None
) -> dict[str, Any]:
    """Every metric of :data:`METRICS` for one episode run with ``config``, in table order.

    ``filter_durations`` are the filter's measured per-step wall times (s); without them the
    timing metrics are NaN.
    """
    view = EpisodeView(trajectory, config, filter_durations)
    return {name: metric.compute(view) for name, metric in METRICS.items()}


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
