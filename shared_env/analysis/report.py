"""Summaries of benchmark rows: mean with a 95% confidence interval and the worst case.

Rows are grouped by filter, operator, scenario and the sweep's axes. For each metric of
:data:`SUMMARY_METRICS` a group gets its mean, a 95% confidence interval and its worst episode:

* rates of yes/no outcomes (collision, success): the Wilson score interval
  ``(p + z^2/2n +- z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)``, z = 1.959964;
* other metrics: the Student-t interval ``mean +- t_{0.975, n-1} s / sqrt(n)`` (s the sample
  standard deviation; no interval for n = 1); NaN values (e.g. time to target without success)
  are left out and the count used is reported.

"Worst" is the maximum for metrics where more is worse and the minimum for R_m and the
clearance. Files (written atomically): ``episodes.parquet``, ``episodes.csv``, ``summary.csv``,
``summary.md`` and ``summary.png``.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from shared_env.analysis.benchmark import CELL_COLUMNS
from shared_env.analysis.io import atomic_write_bytes, atomic_write_text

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

#: Metrics summarised, each with its direction: "max" (more is worse) or "min" (less is worse),
#: and whether it is a yes/no outcome.
SUMMARY_METRICS: dict[str, tuple[str, bool]] = {
    "collision": ("max", True),
    "success": ("min", True),
    "timeout": ("max", True),
    "R_m": ("min", False),
    "min_clearance": ("min", False),
    "time_in_danger": ("max", False),
    "time_to_target": ("max", False),
    "path_length": ("max", False),
    "intervention_rate": ("max", False),
    "mean_intervention": ("max", False),
    "integrated_intervention": ("max", False),
    "mean_k_s": ("max", False),
    "full_authority_fraction": ("min", False),
    "hunting": ("max", False),
    "omega_sign_changes_per_s": ("max", False),
    "omega_rate_rms": ("max", False),
    "convergence_bound_violations": ("max", False),
    "infeasible_steps": ("max", False),
    "fallback_steps": ("max", False),
    "filter_time_us": ("max", False),
}

#: Metrics shown in the Markdown table (the CSV has all of SUMMARY_METRICS).
TABLE_METRICS = (
    "collision",
    "success",
    "R_m",
    "min_clearance",
    "intervention_rate",
    "mean_k_s",
    "hunting",
    "omega_sign_changes_per_s",
    "convergence_bound_violations",
    "fallback_steps",
    "filter_time_us",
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
        for metric, (direction, binary) in SUMMARY_METRICS.items():
            values = [m.get(metric) for m in members]
            if all(v is None for v in values):
                continue
            if binary:
                flags = [bool(v) for v in values]
                mean = sum(flags) / len(flags)
                low, high = wilson_interval(sum(flags), len(flags))
                n = len(flags)
                worst = float(max(flags) if direction == "max" else min(flags))
            else:
                numbers = [math.nan if v is None else float(v) for v in values]
                mean, low, high, n = mean_interval(numbers)
                finite = [v for v in numbers if math.isfinite(v)]
                worst = math.nan
                if finite:
                    worst = max(finite) if direction == "max" else min(finite)
            summary[f"{metric}_mean"] = mean
            summary[f"{metric}_ci_low"] = low
            summary[f"{metric}_ci_high"] = high
            summary[f"{metric}_worst"] = worst
            summary[f"{metric}_n"] = n
        out.append(summary)
    return out


def _number(value: float) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.3g}"


def markdown_table(summary: Sequence[Mapping[str, Any]], axes: Sequence[str]) -> str:
    """The summary as a Markdown table: "mean [95% CI] (worst)" per metric."""
    head = [*CELL_COLUMNS, *axes, "n", "guarantees", *TABLE_METRICS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in summary:
        cells = [str(row[k]) for k in (*CELL_COLUMNS, *axes)]
        cells.append(str(row["episodes"]))
        cells.append("yes" if row["guarantees_hold"] else "no")
        for metric in TABLE_METRICS:
            if f"{metric}_mean" not in row:
                cells.append("-")
                continue
            mean = _number(row[f"{metric}_mean"])
            low, high = row[f"{metric}_ci_low"], row[f"{metric}_ci_high"]
            interval = "" if math.isnan(low) else f" [{_number(low)}, {_number(high)}]"
            cells.append(f"{mean}{interval} ({_number(row[f'{metric}_worst'])})")
        lines.append("| " + " | ".join(cells) + " |")
    legend = (
        "\nEach cell: mean [95% CI] (worst episode). Collision and success are rates with Wilson "
        "intervals; the others use Student-t intervals. filter_time_us is the wall time of one "
        "direct filter call (Python call overhead included). guarantees: the filter claims the "
        "paper's guarantees and the configuration meets Eq. (23), corrected Eq. (28), unbounded "
        "rate and the danger-radius condition.\n"
    )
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


def write_report(
    rows: Sequence[Mapping[str, Any]], axes: Sequence[str], out: str | Path
) -> dict[str, Path]:
    """Write the episode tables, the summary (CSV, Markdown) and the figure into ``out``."""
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
    files["summary_csv"] = atomic_write_text(
        out / "summary.csv", pd.DataFrame(summary).to_csv(index=False)
    )
    files["summary_md"] = atomic_write_text(out / "summary.md", markdown_table(summary, axes))
    files["summary_png"] = atomic_write_bytes(out / "summary.png", summary_figure(summary, axes))
    return files
