"""Summaries of benchmark rows: mean with a 95% confidence interval and the worst case.

Rows are grouped by filter, operator, scenario, the configuration variant and the sweep's axes.
For each metric of the registry :data:`shared_env.analysis.metrics.METRICS` a group gets its
mean, a 95% confidence interval and its worst episode:

* rates of yes/no outcomes (collision, success): the Wilson score interval
  ``(p + z^2/2n +- z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)``, z = 1.959964;
* other metrics: the Student-t interval ``mean +- t_{0.975, n-1} s / sqrt(n)`` (s the sample
  standard deviation; no interval for n = 1); NaN values (e.g. time to target without success)
  are left out and the count used is reported.

"Worst" is the minimum for metrics where higher is better (R_m, the clearance, success) and the
maximum for the others (each metric declares its direction). The trade-off figure
(:func:`tradeoff_figure`) puts each filter's safety (worst clearance, collision rate) against the
authority it leaves the operator (intervention rate, mean |omega_command - u_h|). Files (written
atomically): ``episodes.parquet``, ``episodes.csv``, ``summary.csv``, ``summary.md``,
``summary.png`` and ``tradeoff.png``.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from shared_env.analysis.io import atomic_write_bytes, atomic_write_text
from shared_env.analysis.metrics import CELL_COLUMNS, METRICS, VARIANT_COLUMN, Metric

#: Two-sided 95% normal quantile.
Z_95 = 1.959963984540054

#: t_{0.975, df} for df = 1..30 (standard tables); larger df use the Cornish-Fisher expansion.
_T_975 = (
    12.706204736,
    4.302652730,
    3.182446305,
    2.776445105,
    2.570581836,
    2.446911851,
    2.364624252,
    2.306004135,
    2.262157163,
    2.228138852,
    2.200985160,
    2.178812830,
    2.160368656,
    2.144786688,
    2.131449546,
    2.119905299,
    2.109815578,
    2.100922040,
    2.093024054,
    2.085963447,
    2.079613845,
    2.073873068,
    2.068657610,
    2.063898562,
    2.059538553,
    2.055529439,
    2.051830516,
    2.048407142,
    2.045229642,
    2.042272456,
)


def t_critical(df: int) -> float:
    """The 0.975 quantile of Student's t with ``df`` degrees of freedom (df >= 1)."""
    if df < 1:
        raise ValueError(f"df={df!r} is invalid: must be >= 1")
    if df <= len(_T_975):
        return _T_975[df - 1]
    z = Z_95
    g1 = (z**3 + z) / 4.0
    g2 = (5 * z**5 + 16 * z**3 + 3 * z) / 96.0
    g3 = (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / 384.0
    g4 = (79 * z**9 + 776 * z**7 + 1482 * z**5 - 1920 * z**3 - 945 * z) / 92160.0
    return z + g1 / df + g2 / df**2 + g3 / df**3 + g4 / df**4


def wilson_interval(successes: int, n: int) -> tuple[float, float]:
    """95% Wilson score interval of a proportion successes / n."""
    if n < 1 or not 0 <= successes <= n:
        raise ValueError(f"successes={successes!r}, n={n!r} are invalid: need 0 <= successes <= n")
    p = successes / n
    z2 = Z_95 * Z_95
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z_95 / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high


def mean_interval(values: Sequence[float]) -> tuple[float, float, float, int]:
    """(mean, low, high, n) of the finite values: the Student-t 95% interval (NaN if n < 2)."""
    data = np.asarray([v for v in values if v is not None], dtype=np.float64)
    data = data[np.isfinite(data)]
    n = int(data.size)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    mean = float(np.mean(data))
    if n < 2:
        return mean, math.nan, math.nan, n
    half = t_critical(n - 1) * float(np.std(data, ddof=1)) / math.sqrt(n)
    return mean, mean - half, mean + half, n


def summarize_metric(metric: Metric, values: Sequence[Any]) -> dict[str, Any]:
    """``<name>_mean``, ``_ci_low``, ``_ci_high``, ``_worst`` and ``_n`` of one metric's values
    over a group's episodes ({} when no episode has the metric). Yes/no metrics give a rate
    with its Wilson interval; the others a mean with its Student-t interval, NaN left out."""
    if all(v is None for v in values):
        return {}
    if metric.binary:
        flags = [bool(v) for v in values]
        mean = sum(flags) / len(flags)
        low, high = wilson_interval(sum(flags), len(flags))
        n = len(flags)
        worst = metric.worst([float(f) for f in flags])
    else:
        numbers = [math.nan if v is None else float(v) for v in values]
        mean, low, high, n = mean_interval(numbers)
        finite = [v for v in numbers if math.isfinite(v)]
        worst = metric.worst(finite) if finite else math.nan
    name = metric.name
    return {
        f"{name}_mean": mean,
        f"{name}_ci_low": low,
        f"{name}_ci_high": high,
        f"{name}_worst": worst,
        f"{name}_n": n,
    }


def summarize(rows: Sequence[Mapping[str, Any]], axes: Sequence[str]) -> list[dict[str, Any]]:
    """One summary row per (filter, operator, scenario, axes) group, in first-seen order.

    Metrics missing from every row are left out; a missing value counts as NaN.
    """
    keys = [*CELL_COLUMNS, *axes]
    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(tuple(row[k] for k in keys), []).append(row)
    out = []
    for group_key, members in groups.items():
        summary: dict[str, Any] = dict(zip(keys, group_key, strict=True))
        summary["episodes"] = len(members)
        summary["guarantees_hold"] = all(bool(m.get("guarantees_hold")) for m in members)
        for metric in METRICS.values():
            summary.update(summarize_metric(metric, [m.get(metric.name) for m in members]))
        out.append(summary)
    return out


def _number(value: float) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.3g}"


def markdown_table(summary: Sequence[Mapping[str, Any]], axes: Sequence[str]) -> str:
    """The summary as a Markdown table: "mean [95% CI] (worst)" per metric."""
    table = [name for name, metric in METRICS.items() if metric.in_table]
    falsified = bool(summary) and "falsified_worst_clearance" in summary[0]
    head = [*CELL_COLUMNS, *axes, "n", "guarantees", *table]
    if falsified:
        head += ["falsified_worst_clearance", "counterexample"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in summary:
        cells = [str(row[k]) for k in (*CELL_COLUMNS, *axes)]
        cells.append(str(row["episodes"]))
        cells.append("yes" if row["guarantees_hold"] else "no")
        for metric in table:
            if f"{metric}_mean" not in row:
                cells.append("-")
                continue
            mean = _number(row[f"{metric}_mean"])
            low, high = row[f"{metric}_ci_low"], row[f"{metric}_ci_high"]
            interval = "" if math.isnan(low) else f" [{_number(low)}, {_number(high)}]"
            cells.append(f"{mean}{interval} ({_number(row[f'{metric}_worst'])})")
        if falsified:
            cells.append(_number(row["falsified_worst_clearance"]))
            cells.append(row["counterexample"] or "-")
        lines.append("| " + " | ".join(cells) + " |")
    legend = (
        "\nEach cell: mean [95% CI] (worst episode). Collision and success are rates with Wilson "
        "intervals; the others use Student-t intervals. filter_time_us is the wall time of one "
        "direct filter call (Python call overhead included). guarantees: the filter claims the "
        "paper's guarantees and the configuration meets Eq. (23), corrected Eq. (28), unbounded "
        "rate and the danger-radius condition."
    )
    if falsified:
        legend += (
            " falsified_worst_clearance: the least clearance (m) a falsification search found "
            "for the row's filter, scenario and configuration (any operator input, start and "
            "scenario sample; negative: a collision); counterexample: its session file."
        )
    legend += "\n"
    return "\n".join(lines) + "\n" + legend


def summary_figure(summary: Sequence[Mapping[str, Any]], axes: Sequence[str]) -> bytes:
    """PNG: collision rate (Wilson 95% CI) and R_m (mean, t 95% CI, worst) per group."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    labels = []
    for row in summary:
        label = f"{row['filter']} / {row['operator']}"
        extra = ", ".join(f"{a}={row[a]}" for a in axes)
        if len(summary) and len({r["scenario"] for r in summary}) > 1:
            label += f" / {row['scenario']}"
        labels.append(label + (f"\n{extra}" if extra else ""))
    y = np.arange(len(summary))
    height = max(3.0, 0.42 * len(summary) + 1.2)
    figure = Figure(figsize=(11, height), layout="constrained")
    left, right = figure.subplots(1, 2, sharey=True)
    rate = np.array([r["collision_mean"] for r in summary])
    low = np.array([r["collision_ci_low"] for r in summary])
    high = np.array([r["collision_ci_high"] for r in summary])
    left.barh(y, rate, xerr=[rate - low, high - rate], color="tab:red", alpha=0.7, capsize=3)
    left.set_xlim(0, 1)
    left.set_xlabel("collision rate (95% Wilson CI)")
    left.set_yticks(y, labels, fontsize=7)
    left.invert_yaxis()
    mean = np.array([r["R_m_mean"] for r in summary])
    r_low = np.array([r["R_m_ci_low"] for r in summary])
    r_high = np.array([r["R_m_ci_high"] for r in summary])
    err = np.nan_to_num(np.vstack([mean - r_low, r_high - mean]))
    right.errorbar(mean, y, xerr=err, fmt="o", color="tab:blue", capsize=3, label="mean, 95% CI")
    right.plot([r["R_m_worst"] for r in summary], y, "x", color="k", label="worst episode")
    right.set_xlabel("R_m (Eq. 29): least distance to an obstacle centre (m)")
    right.legend(fontsize=7, loc="lower right")
    for axis in (left, right):
        axis.grid(alpha=0.3)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=120)
    return buffer.getvalue()


#: The trade-off figure's measures: (column, label) of safety and of operator authority.
TRADEOFF_SAFETY = (
    ("min_clearance", "worst clearance (m): least d - r_o of any episode"),
    ("collision", "collision rate (95% Wilson CI)"),
)
TRADEOFF_AUTHORITY = (
    ("intervention_rate", "intervention rate: share of steps with |omega - u_h| > 0.05"),
    ("mean_abs_intervention", "mean |omega_command - u_h| (rad/s)"),
)


def tradeoff_points(
    rows: Sequence[Mapping[str, Any]], by: Sequence[str] = ("filter",)
) -> list[dict[str, Any]]:
    """Safety against operator authority per group of rows (by default one per filter, all its
    episodes pooled), in first-seen order.

    Each point: ``episodes``; ``collision_rate`` with its Wilson interval (``collision_low``,
    ``collision_high``); ``worst_clearance``, the least ``min_clearance`` of any episode; and the
    means of ``intervention_rate`` and ``mean_abs_intervention`` over the episodes.
    """
    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(tuple(row[k] for k in by), []).append(row)
    points = []
    for key, members in groups.items():
        collisions = sum(bool(m["collision"]) for m in members)
        low, high = wilson_interval(collisions, len(members))
        clearances = [float(m["min_clearance"]) for m in members]
        finite = [c for c in clearances if math.isfinite(c)]
        point: dict[str, Any] = dict(zip(by, key, strict=True))
        point.update(
            episodes=len(members),
            collision_rate=collisions / len(members),
            collision_low=low,
            collision_high=high,
            worst_clearance=min(finite) if finite else math.nan,
        )
        for column, _ in TRADEOFF_AUTHORITY:
            point[column] = mean_interval([m.get(column) for m in members])[0]
        points.append(point)
    return points


def tradeoff_figure(rows: Sequence[Mapping[str, Any]], axes: Sequence[str]) -> bytes:
    """PNG: safety against operator authority, one labelled point per filter.

    Left column: worst clearance against intervention rate; right column: collision rate
    against mean |omega_command - u_h|. Up and left is better: safe and leaving the operator in
    charge. The first row pools every episode of a filter; when the sweep has configuration
    variants, one row per variant follows.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    filters = list(dict.fromkeys(row["filter"] for row in rows))
    colours = matplotlib.colormaps["tab10"]
    markers = "osD^vP*Xph<>"
    panels: list[tuple[str, list[dict[str, Any]]]] = [("all episodes", tradeoff_points(rows))]
    if VARIANT_COLUMN in axes:
        for variant in dict.fromkeys(row[VARIANT_COLUMN] for row in rows):
            members = [row for row in rows if row[VARIANT_COLUMN] == variant]
            panels.append((f"variant {variant}", tradeoff_points(members)))
    operators = ", ".join(dict.fromkeys(str(row["operator"]) for row in rows))
    figure = Figure(figsize=(12, 3.6 * len(panels) + 0.6), layout="constrained")
    grid = figure.subplots(len(panels), 2, squeeze=False)
    for (title, points), (left, right) in zip(panels, grid, strict=True):
        left.set_yscale("symlog", linthresh=0.01)
        left.set_xlim(-0.05, 1.05)
        right.set_xlim(-0.05, max([2.0, *(p["mean_abs_intervention"] for p in points)]) * 1.08)
        right.set_ylim(-0.05, 1.05)
        clearances = [p["worst_clearance"] for p in points if math.isfinite(p["worst_clearance"])]
        low = min([-0.01, *clearances])
        high = max([0.01, *clearances])
        left.set_ylim(low * 1.6, high * 1.6)
        for axis, x_key, y_key in (
            (left, "intervention_rate", "worst_clearance"),
            (right, "mean_abs_intervention", "collision_rate"),
        ):
            placed: list[tuple[float, float]] = []
            to_axes = axis.transScale + axis.transLimits
            order = sorted(points, key=lambda p: to_axes.transform((p[x_key], p[y_key]))[1])
            for point in order:
                k = filters.index(point["filter"])
                colour = colours(k % 10)
                x, y = point[x_key], point[y_key]
                axis.plot([x], [y], linestyle="none", color=colour, ms=7, marker=markers[k % 12])
                fx, fy = to_axes.transform((x, y))
                leftward = fx > 0.7
                label_x, label_y = (fx - 0.02 if leftward else fx + 0.02), fy - 0.01
                while any(
                    abs(label_y - py) < 0.05 and abs(label_x - px) < 0.3 for px, py in placed
                ):
                    label_y += 0.05
                placed.append((label_x, label_y))
                moved = label_y > fy + 0.02
                axis.annotate(
                    point["filter"],
                    (x, y),
                    xytext=(label_x, label_y),
                    textcoords="axes fraction",
                    fontsize=7,
                    color=colour,
                    va="center",
                    ha="right" if leftward else "left",
                    arrowprops={"arrowstyle": "-", "color": colour, "lw": 0.5} if moved else None,
                )
        for point in points:
            k = filters.index(point["filter"])
            rate = point["collision_rate"]
            right.errorbar(
                [point["mean_abs_intervention"]],
                [rate],
                yerr=[[rate - point["collision_low"]], [point["collision_high"] - rate]],
                color=colours(k % 10),
                capsize=2,
                alpha=0.5,
            )
        left.axhline(0.0, color="k", linewidth=0.8, linestyle="--")
        left.text(
            0.99, 0.02, "below 0: a collision", transform=left.transAxes, fontsize=7, ha="right"
        )
        left.set_xlabel(TRADEOFF_AUTHORITY[0][1], fontsize=8)
        left.set_ylabel(
            TRADEOFF_SAFETY[0][1] + "\n(symmetric log scale, linear within 1 cm)", fontsize=8
        )
        right.set_xlabel(TRADEOFF_AUTHORITY[1][1], fontsize=8)
        right.set_ylabel(TRADEOFF_SAFETY[1][1], fontsize=8)
        for axis in (left, right):
            axis.set_title(title, fontsize=9)
            axis.grid(alpha=0.3)
    figure.suptitle(
        f"Safety against operator authority (one point per filter; operators pooled: {operators})",
        fontsize=9,
    )
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    return buffer.getvalue()


def write_report(
    rows: Sequence[Mapping[str, Any]],
    axes: Sequence[str],
    out: str | Path,
    falsification: Sequence[Mapping[str, Any]] | None = None,
) -> dict[str, Path]:
    """Write the episode tables, the summary (CSV, Markdown) and the figures into ``out``.

    ``axes`` are the columns beyond filter, operator and scenario that group the rows (the
    variant and the sweep's axes). ``falsification`` (rows of
    :func:`~shared_env.analysis.benchmark_falsification.falsify_sweep`) adds the columns
    ``falsified_worst_clearance`` and ``counterexample`` to the summary."""
    import pandas as pd

    out = Path(out)
    frame = pd.DataFrame(list(rows))
    parquet = io.BytesIO()
    frame.to_parquet(parquet, index=False)
    files = {
        "episodes_parquet": atomic_write_bytes(out / "episodes.parquet", parquet.getvalue()),
        "episodes_csv": atomic_write_text(out / "episodes.csv", frame.to_csv(index=False)),
    }
    summary = summarize(rows, axes)
    if falsification is not None:
        from shared_env.analysis.benchmark_falsification import attach

        summary = attach(summary, falsification, axes)
    files["summary_csv"] = atomic_write_text(
        out / "summary.csv", pd.DataFrame(summary).to_csv(index=False)
    )
    files["summary_md"] = atomic_write_text(out / "summary.md", markdown_table(summary, axes))
    files["summary_png"] = atomic_write_bytes(out / "summary.png", summary_figure(summary, axes))
    files["tradeoff_png"] = atomic_write_bytes(out / "tradeoff.png", tradeoff_figure(rows, axes))
    return files
