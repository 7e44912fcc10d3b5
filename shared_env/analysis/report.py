"""Summaries of benchmark rows: mean with a 95% confidence interval and the worst case.

Rows are grouped by filter, operator, scenario, the configuration variant and the sweep's axes.
For each metric of the registry :data:`shared_env.analysis.metrics.METRICS` a group gets its
mean, a 95% confidence interval and its worst episode:

* rates of yes/no outcomes (collision, success): the Wilson score interval
  ``(p + z^2/2n +- z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)``, z = 1.959964
  (``scipy.stats.binomtest(...).proportion_ci(method="wilson")``);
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

import functools
import io
import math
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from shared_env.analysis.io import atomic_write_bytes, atomic_write_text
from shared_env.analysis.metrics import CELL_COLUMNS, METRICS, VARIANT_COLUMN, Metric

#: Two-sided 95% normal quantile.
Z_95 = float(stats.norm.ppf(0.975))


@functools.lru_cache(maxsize=1024)
def t_critical(df: int) -> float:
    """The 0.975 quantile of Student's t with ``df`` degrees of freedom (df >= 1). Kept for each
    df once computed: a summary asks for the same few (its groups' episode counts) thousands of
    times, and scipy takes about 0.3 ms a call."""
    if df < 1:
        raise ValueError(f"df={df!r} is invalid: must be >= 1")
    return float(stats.t.ppf(0.975, df))


def wilson_interval(successes: int, n: int) -> tuple[float, float]:
    """95% Wilson score interval of a proportion successes / n (no continuity correction)."""
    if n < 1 or not 0 <= successes <= n:
        raise ValueError(f"successes={successes!r}, n={n!r} are invalid: need 0 <= successes <= n")
    return _wilson_interval(int(successes), int(n))


@functools.lru_cache(maxsize=4096)
def _wilson_interval(successes: int, n: int) -> tuple[float, float]:
    """:func:`wilson_interval` by scipy, kept for each (successes, n) once computed, as
    :func:`t_critical` is (a group of n episodes has n + 1 possible counts)."""
    interval = stats.binomtest(successes, n).proportion_ci(0.95, method="wilson")
    return float(interval.low), float(interval.high)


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
    """The summary as a Markdown table of the headline metrics (those flagged ``in_table``):
    "mean [95% CI] (worst)" per metric. Every metric is in ``summary.csv``."""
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
        "intervals; the others use Student-t intervals. guarantees: the filter claims the "
        "paper's guarantees and the configuration meets Eq. (23), corrected Eq. (28), unbounded "
        "rate and the danger-radius condition. Every other metric (intervention size, k_s, "
        "hunting, convergence, fallback steps, filter time, ...) is in summary.csv with its "
        "interval and worst case.\n"
    )
    if falsified:
        legend += (
            " falsified_worst_clearance: the least clearance (m) a falsification search found "
            "for the row's filter, scenario and configuration (any operator input, start and "
            "scenario sample; negative: a collision); counterexample: its session file."
        )
    legend += "\n"
    return "\n".join(lines) + "\n" + legend


def obstacle_radii(scenario: str) -> list[float]:
    """The distinct r_o of a scenario's fixed obstacles ([] when it has none or is unknown)."""
    from shared_env.analysis.benchmark import parse_scenario

    try:
        obstacles = parse_scenario(scenario).obstacles
    except (ValueError, KeyError, TypeError):
        return []
    return sorted({round(float(o.r_o), 6) for o in obstacles})


def _signature(row: Mapping[str, Any]) -> tuple:
    """A group's metric values, leaving out clock-measured ones: equal signatures mean the
    same episodes."""
    values = []
    for name, metric in METRICS.items():
        if metric.timing:
            continue
        for part in ("mean", "worst", "n"):
            value = row.get(f"{name}_{part}")
            values.append("nan" if isinstance(value, float) and math.isnan(value) else value)
    return tuple(values)


def repeated_cells(
    summary: Sequence[Mapping[str, Any]], axes: Sequence[str]
) -> dict[int, tuple[str, Any]]:
    """Groups that repeat another group because their filter ignores one axis.

    A group is a repeat when a group listed before it, with the same filter, operator and
    scenario and differing in exactly one axis, has the same metric values (clock-measured
    metrics left out): the same episodes. Returns {index of the repeat: (axis, the value of
    that axis in the group it repeats)}.
    """
    repeats: dict[int, tuple[str, Any]] = {}
    first_seen: dict[tuple, int] = {}
    for i, row in enumerate(summary):
        key = (tuple(row[c] for c in CELL_COLUMNS), _signature(row))
        for j in [first_seen[key]] if key in first_seen else []:
            differing = [a for a in axes if summary[j][a] != row[a]]
            if len(differing) == 1:
                repeats[i] = (differing[0], summary[j][differing[0]])
        first_seen.setdefault(key, i)
    return repeats


def _axis_label(axis: str) -> str:
    return axis.removeprefix("robot.")


def summary_figure(
    summary: Sequence[Mapping[str, Any]], axes: Sequence[str], dpi: int = 110
) -> bytes:
    """PNG: heatmaps of the collision rate (Wilson 95% CI) and of R_m (worst episode, mean).

    One row of panels per operator (and scenario); in each panel one row per filter and one
    column per configuration (variant and axis values). R_m is coloured on a diverging scale
    centred on r_o, marked on its colour bar: red cells had an episode closer than r_o to an
    obstacle centre. A group whose filter ignores an axis (same episodes as the group one axis
    value earlier) is drawn once: the repeat is a grey cell naming the value it repeats.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.figure import Figure

    filters = list(dict.fromkeys(r["filter"] for r in summary))
    facets = list(dict.fromkeys((r["operator"], r["scenario"]) for r in summary))
    conditions = list(dict.fromkeys(tuple(r[a] for a in axes) for r in summary))
    repeats = repeated_cells(summary, axes)
    scenarios = list(dict.fromkeys(r["scenario"] for r in summary))
    radii = sorted({r for name in scenarios for r in obstacle_radii(name)})
    counts = sorted({int(r["episodes"]) for r in summary})
    n_text = f"n = {counts[0]}" if len(counts) == 1 else f"n = {counts[0]}-{counts[-1]}"

    def column_label(condition: tuple) -> str:
        return "\n".join(f"{_axis_label(a)}={v}" for a, v in zip(axes, condition, strict=True))

    n_cols = max(len(conditions), 1)
    label_w = 0.09 * max(len(f) for f in filters) + 0.6
    panel_w = 1.0 * n_cols + label_w
    panel_h = 0.34 * len(filters) + 0.6 + 0.16 * max(len(axes), 1)
    # Up to 6 columns the two metrics sit side by side; wider sweeps stack them (one above the
    # other for each operator) so that the figure stays about a page wide.
    stacked = n_cols > 6
    if stacked:
        size = (panel_w + 1.4, 2 * panel_h * len(facets) + 1.1)
        figure_rows = 2 * len(facets)
    else:
        size = (2 * panel_w + 1.4, panel_h * len(facets) + 1.1)
        figure_rows = len(facets)
    figure = Figure(figsize=size, layout="constrained")
    cells = figure.subplots(figure_rows, 1 if stacked else 2, squeeze=False)
    grid = cells.reshape(len(facets), 2)
    worst = np.array([r["R_m_worst"] for r in summary], dtype=float)
    finite = worst[np.isfinite(worst)]
    centre = radii[0] if len(radii) == 1 else float(np.median(finite)) if finite.size else 1.0
    low = min([centre - 0.05, *finite])
    high = max([centre + 0.05, *finite])
    norm = TwoSlopeNorm(vcenter=centre, vmin=low, vmax=high)
    index = {
        (r["filter"], r["operator"], r["scenario"], tuple(r[a] for a in axes)): i
        for i, r in enumerate(summary)
    }
    r_o_text = ", ".join(f"{r:g}" for r in radii)
    r_m_label = "R_m (m): worst episode (mean)"
    if radii:
        r_m_label += f"; centred on r_o = {r_o_text} m (black line)"
    images = []
    for (operator, scenario), (left, right) in zip(facets, grid, strict=True):
        rate = np.full((len(filters), n_cols), np.nan)
        r_m = np.full((len(filters), n_cols), np.nan)
        for fi, name in enumerate(filters):
            for ci, condition in enumerate(conditions):
                i = index.get((name, operator, scenario, condition))
                if i is None or i in repeats:
                    continue
                rate[fi, ci] = summary[i]["collision_mean"]
                r_m[fi, ci] = summary[i]["R_m_worst"]
        images.append(left.imshow(rate, cmap="Reds", vmin=0, vmax=1, aspect="auto"))
        images.append(right.imshow(r_m, cmap="RdBu", norm=norm, aspect="auto"))
        for fi, name in enumerate(filters):
            for ci, condition in enumerate(conditions):
                i = index.get((name, operator, scenario, condition))
                for axis in (left, right):
                    if i is None or i in repeats:
                        axis.add_patch(
                            matplotlib.patches.Rectangle(
                                (ci - 0.5, fi - 0.5), 1, 1, facecolor="0.93", edgecolor="white"
                            )
                        )
                if i is None:
                    continue
                if i in repeats:
                    axis_name, value = repeats[i]
                    text = f"as {_axis_label(axis_name)}={value}"
                    for axis in (left, right):
                        axis.text(ci, fi, text, ha="center", va="center", fontsize=6, color="0.45")
                    continue
                row = summary[i]
                p = row["collision_mean"]
                left.text(
                    ci,
                    fi,
                    f"{100 * p:.0f}% [{100 * row['collision_ci_low']:.0f}, "
                    f"{100 * row['collision_ci_high']:.0f}]",
                    ha="center",
                    va="center",
                    fontsize=6.5,
                    color="white" if p > 0.55 else "black",
                )
                value = row["R_m_worst"]
                dark = abs(norm(value) - 0.5) > 0.35 if math.isfinite(value) else False
                right.text(
                    ci,
                    fi,
                    f"{_number(value)} ({_number(row['R_m_mean'])})",
                    ha="center",
                    va="center",
                    fontsize=6.5,
                    color="white" if dark else "black",
                )
        for axis, what in (
            (left, "collision rate [95% Wilson CI]"),
            (right, r_m_label),
        ):
            axis.set_yticks(range(len(filters)), filters, fontsize=7.5)
            axis.set_xticks(range(n_cols), [column_label(c) for c in conditions], fontsize=6.5)
            axis.xaxis.tick_top()
            axis.tick_params(length=0)
            axis.set_xlabel(what, fontsize=8)
            axis.set_ylabel(f"operator: {operator}", fontsize=8, fontweight="bold")
            for edge in axis.spines.values():
                edge.set_visible(False)
    shrink = 0.6 if len(facets) > 1 and not stacked else 0.95
    figure.colorbar(images[0], ax=list(grid[:, 0]), shrink=shrink, label="collision rate")
    bar = figure.colorbar(images[1], ax=list(grid[:, 1]), shrink=shrink, label="worst R_m (m)")
    for radius in radii:
        bar.ax.axhline(radius, color="k", lw=2.0)
    figure.suptitle(
        f"Benchmark on {', '.join(scenarios)}: collision rate and R_m (Eq. 29) per filter; "
        f"{n_text} episodes per cell. R_m below r_o (red) is a collision.",
        fontsize=9,
    )
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi)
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


#: Axes-fraction spacing of the trade-off figure's labels, and the highest a label may sit.
LABEL_STEP = 0.05
LABEL_WIDTH = 0.3
LABEL_TOP = 0.95


def free_label_height(x: float, y: float, placed: Sequence[tuple[float, float]]) -> float:
    """The height (axes fraction) nearest above ``y`` at which a label at ``x`` clears the
    labels already ``placed``, in steps of LABEL_STEP; below ``y`` when that would put it above
    LABEL_TOP (outside the axes, over the panel's title)."""

    def clear(height: float) -> bool:
        return all(
            abs(height - py) >= LABEL_STEP or abs(x - px) >= LABEL_WIDTH for px, py in placed
        )

    height = y
    while not clear(height):
        height += LABEL_STEP
    if height <= LABEL_TOP:
        return height
    height = y - LABEL_STEP
    while not clear(height):
        height -= LABEL_STEP
    return height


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
    scenarios = ", ".join(dict.fromkeys(str(row["scenario"]) for row in rows))
    counts = sorted({p["episodes"] for _, points in panels for p in points})
    n_text = f"n = {counts[0]}" if len(counts) == 1 else f"n = {counts[0]}-{counts[-1]}"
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
                label_x = fx - 0.02 if leftward else fx + 0.02
                anchor_y = fy - 0.01
                label_y = free_label_height(label_x, anchor_y, placed)
                placed.append((label_x, label_y))
                moved = abs(label_y - anchor_y) > LABEL_STEP / 2  # moved by a LABEL_STEP or more
                # A straight leader from the label's anchor, not clipped to the label's box or
                # shrunk (matplotlib's default), and the labels kept out of the constrained
                # layout (they lie inside the axes): both cost more than the rest of the figure.
                leader = {
                    "arrowstyle": "-",
                    "color": colour,
                    "lw": 0.5,
                    "patchA": None,
                    "shrinkA": 0,
                    "shrinkB": 0,
                }
                label = axis.annotate(
                    point["filter"],
                    (x, y),
                    xytext=(label_x, label_y),
                    textcoords="axes fraction",
                    fontsize=7,
                    color=colour,
                    va="center",
                    ha="right" if leftward else "left",
                    arrowprops=leader if moved else None,
                )
                label.set_in_layout(False)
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
        f"Safety against operator authority on {scenarios}: one point per filter, "
        f"{n_text} episodes per point (operators pooled: {operators})",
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
    executor: Executor | None = None,
) -> dict[str, Path]:
    """Write the episode tables, the summary (CSV, Markdown) and the figures into ``out``.

    ``axes`` are the columns beyond filter, operator and scenario that group the rows (the
    variant and the sweep's axes). ``falsification`` (rows of
    :func:`~shared_env.analysis.benchmark_falsification.falsify_sweep`) adds the columns
    ``falsified_worst_clearance`` and ``counterexample`` to the summary. With an ``executor``
    (the sweep's process pool) its workers draw the two figures, one figure a worker, while this
    process writes the tables: drawing them is most of the report's time. The files are the
    same either way."""
    import pandas as pd

    out = Path(out)
    rows = list(rows)
    summary = summarize(rows, axes)
    if falsification is not None:
        from shared_env.analysis.benchmark_falsification import attach

        summary = attach(summary, falsification, axes)
    figures = {
        "summary_png": ("summary.png", summary_figure, summary),
        "tradeoff_png": ("tradeoff.png", tradeoff_figure, rows),
    }
    drawn = {}
    if executor is not None:
        drawn = {key: executor.submit(draw, data, axes) for key, (_, draw, data) in figures.items()}
    frame = pd.DataFrame(rows)
    parquet = io.BytesIO()
    frame.to_parquet(parquet, index=False)
    files = {
        "episodes_parquet": atomic_write_bytes(out / "episodes.parquet", parquet.getvalue()),
        "episodes_csv": atomic_write_text(out / "episodes.csv", frame.to_csv(index=False)),
    }
    files["summary_csv"] = atomic_write_text(
        out / "summary.csv", pd.DataFrame(summary).to_csv(index=False)
    )
    files["summary_md"] = atomic_write_text(out / "summary.md", markdown_table(summary, axes))
    for key, (name, draw, data) in figures.items():
        png = drawn[key].result() if key in drawn else draw(data, axes)
        files[key] = atomic_write_bytes(out / name, png)
    return files
