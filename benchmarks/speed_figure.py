"""The figure of a step_speed.py run: env-steps/s against N, and the ratio to CartPoleVectorEnv.

    python benchmarks/step_speed.py --figure runs/speed/step_speed.png   # measures, then draws
    python benchmarks/speed_figure.py runs/speed/step_speed.json         # draws a stored run

Reads the JSON that ``step_speed.py --json`` (or ``--figure``) writes and draws two panels:

* left, env-steps per wall-clock second (the best of the repeats, as the table prints) of the
  default vector env of each filter at each N,
  with CartPoleVectorEnv and EnvPool's CartPole-v1 (the median of their rates over the
  filters' rows at that N, each measured beside ours);
* right, our rate over CartPoleVectorEnv's at each N: a marker at the median of the repeats'
  ratios (each repeat's rates measured interleaved) and a bar over their range, on a log
  scale with a line at 1x.

The single env's ratio to CartPole-v1 and the machine line go into the title. Rows measured with
``parallel=`` fixed are left out (they share N with the default's rows). The figure is written
through a temporary file and renamed, so an interrupted run leaves no half-written PNG.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from shared_env.analysis.io import atomic_write_bytes

#: A step_speed.py row label: "harmonic: single env", "cbf: vector N=1024",
#: "harmonic: vector N=1024 parallel=False".
LABEL = re.compile(
    r"^(?P<filter>[\w-]+): (?:single env|vector N=(?P<n>\d+)(?: parallel=(?P<p>\w+))?)$"
)
CARTPOLE_VECTOR = "CartPoleVectorEnv"
ENVPOOL = "EnvPool CartPole-v1"


def parse_label(label: str) -> tuple[str, int | None, bool | None]:
    """``(filter, N, parallel)`` of a step_speed.py row label; N is None for the single env and
    parallel None for the default threading."""
    match = LABEL.match(label)
    if match is None:
        raise ValueError(f"measurement={label!r} is not a step_speed.py row label")
    n = match["n"]
    parallel = None if match["p"] is None else match["p"] == "True"
    return match["filter"], None if n is None else int(n), parallel


def vector_series(table: list[dict[str, Any]]) -> dict[str, dict[int, dict[str, Any]]]:
    """The default vector env's rows by filter and N: ``{filter: {N: row}}``."""
    series: dict[str, dict[int, dict[str, Any]]] = {}
    for row in table:
        filter_name, n, parallel = parse_label(row["measurement"])
        if n is not None and parallel is None:
            series.setdefault(filter_name, {})[n] = row
    return series


def neighbour_rates(series: dict[str, dict[int, dict[str, Any]]], name: str) -> dict[int, float]:
    """Neighbour ``name``'s wall-clock rate at each N: the median over the filters' rows."""
    by_n: dict[int, list[float]] = {}
    for rows in series.values():
        for n, row in rows.items():
            if name in row["neighbours"]:
                by_n.setdefault(n, []).append(row["neighbours"][name][0])
    return {n: float(np.median(rates)) for n, rates in sorted(by_n.items())}


def ratio_points(rows: dict[int, dict[str, Any]]) -> list[tuple[int, float, float, float]]:
    """``(N, median, low, high)`` of our ratio to CartPoleVectorEnv over the repeats, per N;
    a row without per-repeat ratios gives its best rates' ratio for all three."""
    points = []
    for n, row in sorted(rows.items()):
        if CARTPOLE_VECTOR not in row["neighbours"]:
            raise ValueError(f"measurement={row['measurement']!r} has no {CARTPOLE_VECTOR} rate")
        ratios = row.get("repeat_ratios", {}).get(CARTPOLE_VECTOR) or [
            row["ours"][0] / row["neighbours"][CARTPOLE_VECTOR][0]
        ]
        points.append((n, float(np.median(ratios)), min(ratios), max(ratios)))
    return points


def machine_title(data: dict[str, Any]) -> str:
    """The title's machine line (the CPU numba compiled for, the cores) from a run's JSON."""
    machine = data.get("machine")
    if not machine:
        return f"{data.get('cores', '?')} usable cores"
    return (
        f"{machine['cpu_model']} ({machine['compiled_for']}, {machine['vector_isa']}), "
        f"{machine['usable_cores']} usable cores, numba {machine['numba']}"
    )


def single_env_line(table: list[dict[str, Any]]) -> str:
    """ "single env: harmonic 1.31x, ... CartPole-v1" from the single-env rows."""
    parts = []
    for row in table:
        filter_name, n, _ = parse_label(row["measurement"])
        if n is None and "CartPole-v1" in row["neighbours"]:
            ratio = row["ours"][0] / row["neighbours"]["CartPole-v1"][0]
            parts.append(f"{filter_name} {ratio:.2f}x")
    return f"single env: {', '.join(parts)} CartPole-v1" if parts else ""


def draw(data: dict[str, Any], path: str | os.PathLike[str]) -> dict[str, Any]:
    """Draw the figure of a step_speed.py run's JSON ``data`` into ``path`` (PNG); returns what
    was drawn: ``{"rates": {line: {N: rate}}, "ratios": {filter: [(N, median, low, high)]}}``."""
    path = Path(path)
    if path.suffix.lower() == ".json":
        raise ValueError(f"path={str(path)!r} names a JSON file: the figure is a PNG")
    import matplotlib  # noqa: PLC0415 - the bench extra

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    series = vector_series(data.get("table", []))
    if not series:
        raise ValueError("the run has no vector env rows to draw (step_speed.py --sizes)")
    rates: dict[str, dict[int, float]] = {
        f"ours, {name}": {n: row["ours"][0] for n, row in sorted(rows.items())}
        for name, rows in series.items()
    }
    for neighbour in (CARTPOLE_VECTOR, ENVPOOL):
        found = neighbour_rates(series, neighbour)
        if found:
            rates[neighbour] = found
    ratios = {name: ratio_points(rows) for name, rows in series.items()}

    figure, (left, right) = plt.subplots(1, 2, figsize=(11, 4.4), layout="constrained")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    styles = {CARTPOLE_VECTOR: ("k", "--"), ENVPOOL: ("0.55", ":")}
    for index, (line, points) in enumerate(rates.items()):
        colour, style = styles.get(line, (colours[index % len(colours)], "-"))
        left.plot(list(points), list(points.values()), style, color=colour, marker="o", label=line)
    sizes = sorted({n for points in rates.values() for n in points})
    for axis in (left, right):
        axis.set_xscale("log", base=2)
        axis.set_xticks(sizes, [str(n) for n in sizes])
        axis.set_xlabel("N (envs in the vector env)")
        axis.grid(True, which="major", alpha=0.3)
    left.set_yscale("log")
    left.set_ylabel("env-steps per second (wall clock)")
    left.set_title("rates: best of the repeats, each measured beside ours")
    left.legend(fontsize=8)
    for index, (name, points) in enumerate(ratios.items()):
        n = np.array([p[0] for p in points], dtype=float)
        median = np.array([p[1] for p in points])
        spread = np.array([[p[1] - p[2] for p in points], [p[3] - p[1] for p in points]])
        shift = 2.0 ** (0.08 * (index - (len(ratios) - 1) / 2))  # side by side at each N
        right.errorbar(
            n * shift,
            median,
            yerr=spread,
            marker="o",
            capsize=3,
            color=colours[index % len(colours)],
            label=name,
        )
    right.axhline(1.0, color="k", linewidth=0.8)
    right.set_yscale("log", base=2)  # 0.5x and 2x equally far from 1x
    lows = [p[2] for points in ratios.values() for p in points]
    highs = [p[3] for points in ratios.values() for p in points]
    ticks = [2.0**k for k in range(-12, 13) if min(lows) / 1.5 <= 2.0**k <= max(highs) * 1.5]
    right.set_yticks(ticks, [f"{t:g}x" for t in ticks])
    right.set_ylabel("ours / CartPoleVectorEnv")
    right.set_title("ratio: median of the repeats, bar over their range")
    right.legend(fontsize=8)
    single = single_env_line(data.get("table", []))
    figure.suptitle(
        f"SharedControl-v1 vector env beside CartPole: {machine_title(data)}"
        + (f"\n{single}" if single else ""),
        fontsize=10,
    )
    image = io.BytesIO()
    figure.savefig(image, dpi=130, format="png")
    plt.close(figure)
    atomic_write_bytes(path, image.getvalue())
    return {"rates": rates, "ratios": ratios}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("run", help="a step_speed.py JSON file")
    parser.add_argument("--out", help="the PNG to write (default: the JSON's name with .png)")
    args = parser.parse_args(argv)
    out = args.out or str(Path(args.run).with_suffix(".png"))
    draw(json.loads(Path(args.run).read_text()), out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
