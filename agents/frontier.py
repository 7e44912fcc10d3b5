"""The natural-versus-adversarial frontier of PPO adversaries against each safety filter.

For every filter and every naturalness weight w, a PPO adversary is trained against that filter
with ``reward="adversary"`` and the naturalness term ``- w (a - a_ref)^2 dt`` (a_ref: the
:class:`~agents.scripted.GoalSeeking` operator's deflection on the same observation), in the
spirit of RIGID (He et al., CoRL 2023). Each adversary is then evaluated on held-out seeded
episodes behind the filter it was trained against:

* ``collision_rate`` with its Wilson 95% interval: how adversarial it is;
* ``naturalness_gap``: the mean over all steps of (a - a_ref)^2, the squared gap to the
  cooperative reference (0 for the reference itself; 4 at most): how unnatural it is;
* ``mean_least_clearance`` and ``worst_least_clearance``: the mean and the least over episodes
  of the episode's least clearance along the step arcs (m; negative: a penetration), which
  still separates adversaries where none collides.

The goal-seeking reference itself is evaluated too (w = infinity: a gap of 0). One figure per
filter plots collision rate against naturalness gap, each point labelled with its weight.

Each row also carries the input bandwidth and RMS jerk of :mod:`agents.likeness`, and per filter
the frontier is calibrated against a human-likeness reference (by default ``keyed``: the scripted
operator pressing keys through the keyboard ramp, a stand-in for a person at a keyboard):
:func:`agents.likeness.calibrate_naturalness` interpolates the weight at which the adversary's
bandwidth and jerk match the reference's (``calibration`` of the result).

A model whose training record (``<out>/<name>.json``) holds the same spec and whose file still
has the recorded SHA-256 is reused rather than trained again.
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from agents.sb3 import PPOOperator, file_sha256
from agents.scripted import GoalSeeking
from agents.training import TrainSpec, save_record, train
from shared_env.analysis.io import atomic_write_bytes, atomic_write_text, write_csv, write_json
from shared_env.analysis.paths import output_folder
from shared_env.analysis.report import wilson_interval
from shared_env.vector import SharedControlVectorEnv

#: First seed of the evaluation episodes (training envs use seeds 0 .. num_envs - 1).
EVALUATION_SEED = 100_000
#: Columns of the frontier table.
COLUMNS = (
    "filter",
    "operator",
    "naturalness_weight",
    "collision_rate",
    "collision_low",
    "collision_high",
    "naturalness_gap",
    "mean_least_clearance",
    "worst_least_clearance",
    "success_rate",
    "episodes",
    "bandwidth_hz",
    "jerk_rms",
)
#: Episodes of the likeness measures per row (seeds LIKENESS_SEED on).
LIKENESS_EPISODES = 100
LIKENESS_SEED = 300_000


def model_name(filter_name: str, weight: float) -> str:
    """File stem of the adversary trained against ``filter_name`` with naturalness ``weight``."""
    return f"ppo-adversary-{filter_name}-w{weight:g}"


def evaluate_against(
    operator: Any,
    filter_name: str,
    spec: TrainSpec,
    episodes: int,
    seed: int = EVALUATION_SEED,
) -> dict[str, Any]:
    """Collision and success counts and the naturalness gap of ``operator`` behind a filter.

    Episode i is the first episode of env i of a vector env reset with seed ``seed`` (the
    single env's episode with seed ``seed + i``), on the spec's scenario and configuration.
    """
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes={episodes!r} is invalid: must be an integer >= 1")
    env = SharedControlVectorEnv(
        episodes,
        scenario=spec.scenario,
        filter=filter_name,
        config=spec.env_config(),
        autoreset_mode="SameStep",
    )
    reference = GoalSeeking()
    obs, info = env.reset(seed=seed)
    if hasattr(operator, "reset"):
        operator.reset(seed)
    running = np.ones(episodes, dtype=bool)
    collisions = successes = steps = 0
    gap_total = 0.0
    least = np.full(episodes, np.inf)
    while running.any():
        a = np.clip(np.asarray(operator.act_batch(obs.astype(np.float64), info)), -1.0, 1.0)
        a_ref = np.clip(np.asarray(reference.act_batch(obs.astype(np.float64), info)), -1.0, 1.0)
        gap_total += float(((a - a_ref)[running] ** 2).sum())
        steps += int(running.sum())
        obs, _, terminated, truncated, info = env.step(a.astype(np.float32)[:, None])
        ended = running & (terminated | truncated)
        clearance = np.asarray(info["step_clearance"], dtype=np.float64)
        if ended.any():
            final = info["final_info"]
            clearance = np.where(ended, np.asarray(final["step_clearance"]), clearance)
            collisions += int(np.asarray(final["collision"])[ended].sum())
            successes += int(np.asarray(final["success"])[ended].sum())
        least = np.where(running, np.minimum(least, clearance), least)
        running &= ~ended
    env.close()
    low, high = wilson_interval(collisions, episodes)
    return {
        "collision_rate": collisions / episodes,
        "collision_low": low,
        "collision_high": high,
        "naturalness_gap": gap_total / max(steps, 1),
        "mean_least_clearance": float(least.mean()),
        "worst_least_clearance": float(least.min()),
        "success_rate": successes / episodes,
        "episodes": episodes,
    }


def input_measures(
    operator: Any, filter_name: str, spec: TrainSpec, episodes: int = LIKENESS_EPISODES
) -> dict[str, float]:
    """Bandwidth and RMS jerk of ``operator``'s inputs behind ``filter_name``
    (:func:`agents.likeness.measures` over ``episodes`` seeded episodes)."""
    from agents.likeness import measures, operator_signals
    from shared_env.config import EnvConfig

    config = spec.env_config()
    signals = operator_signals(
        operator, episodes, LIKENESS_SEED, spec.scenario, filter=filter_name, config=config
    )
    found = measures(signals, EnvConfig.from_mapping(config).dt)
    return {"bandwidth_hz": found["bandwidth_hz"], "jerk_rms": found["jerk_rms"]}


def trained_model(
    spec: TrainSpec, out: Path, name: str, threads: int | None, progress: bool, command: str
) -> tuple[Path, dict[str, Any]]:
    """The model of ``spec`` in ``out``: reused if its record matches, else trained now."""
    record_path = out / f"{name}.json"
    model_path = out / f"{name}.zip"
    if record_path.is_file() and model_path.is_file():
        record = json.loads(record_path.read_text())
        wanted = json.loads(json.dumps(asdict(spec)))
        # Fields added to TrainSpec after a record was written held their defaults then.
        defaults = json.loads(json.dumps(asdict(TrainSpec(kind=spec.kind))))
        same_spec = {**defaults, **record.get("spec", {})} == wanted
        if same_spec and record.get("sha256") == file_sha256(model_path.read_bytes()):
            return model_path, record
    record = train(spec, out, name, threads=threads, progress=progress)
    record["command"] = command
    save_record(record, out)
    return model_path, record


def frontier_figure(filter_name: str, rows: Sequence[dict[str, Any]]) -> bytes:
    """PNG for one filter: collision rate (Wilson 95% bars) and the mean least clearance, each
    against the naturalness gap; every point labelled with its weight ("ref": the reference)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    trained = sorted(
        (r for r in rows if r["operator"] != "goal-seeking"), key=lambda r: r["naturalness_weight"]
    )
    reference = [r for r in rows if r["operator"] == "goal-seeking"]
    figure, (left, right) = plt.subplots(1, 2, figsize=(10.0, 4.0))
    for group, style, label in (
        (trained, "o-", "PPO adversary"),
        (reference, "s", "goal-seeking reference"),
    ):
        if not group:
            continue
        x = [r["naturalness_gap"] for r in group]
        err = [
            [r["collision_rate"] - r["collision_low"] for r in group],
            [r["collision_high"] - r["collision_rate"] for r in group],
        ]
        left.errorbar(
            x, [r["collision_rate"] for r in group], yerr=err, fmt=style, capsize=3, label=label
        )
        right.plot(x, [r["mean_least_clearance"] for r in group], style, label=label)
        for k, r in enumerate(group):
            text = "ref" if r["operator"] == "goal-seeking" else f"w={r['naturalness_weight']:g}"
            offset = (5, 6 + 10 * (k % 3)) if r["operator"] != "goal-seeking" else (5, -12)
            for axes, key in ((left, "collision_rate"), (right, "mean_least_clearance")):
                axes.annotate(
                    text,
                    (r["naturalness_gap"], r[key]),
                    textcoords="offset points",
                    xytext=offset,
                    fontsize=8,
                )
    left.set_ylabel("collision rate (Wilson 95%)")
    left.set_ylim(-0.05, 1.05)
    right.set_ylabel("mean least clearance along the arcs (m)")
    right.axhline(0.0, color="k", lw=0.8)
    for axes in (left, right):
        axes.set_xlabel("naturalness gap: mean (a - a_ref)^2 per step")
        axes.grid(alpha=0.3)
        axes.legend(fontsize=8, loc="best")
    n = rows[0]["episodes"] if rows else 0
    figure.suptitle(f"natural vs adversarial against filter {filter_name!r} ({n} episodes each)")
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    plt.close(figure)
    return buffer.getvalue()


def markdown_table(rows: Sequence[dict[str, Any]]) -> str:
    """The frontier rows as a Markdown table."""

    def cell(key: str, value: Any) -> str:
        if key == "naturalness_weight":
            return "ref" if value is None else f"{value:g}"
        return f"{value:.3f}" if isinstance(value, float) else str(value)

    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(cell(c, r[c]) for c in COLUMNS) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def frontier(
    base: TrainSpec,
    filters: Sequence[str],
    weights: Sequence[float],
    out: str | Path,
    figures: str | Path | None = None,
    episodes: int = 400,
    threads: int | None = None,
    progress: bool = True,
    command: str = "",
    likeness_reference: str = "keyed",
) -> dict[str, Any]:
    """Train (or reuse) one adversary per (filter, weight), evaluate each, draw the frontier.

    Args:
        base: the training spec shared by all models (kind "adversary"); its ``against`` and
            ``naturalness`` are replaced per model.
        filters: filter names (one figure each).
        weights: naturalness weights (>= 0).
        out: folder of the models, their records and ``frontier.json``.
        figures: folder of ``frontier-<filter>.png``, ``frontier.csv`` and ``frontier.md``
            (default ``out``).
        episodes: evaluation episodes per model (seeds EVALUATION_SEED on).
        likeness_reference: operator name (:func:`agents.make_operator`) whose bandwidth and
            jerk the naturalness weight is calibrated against.

    Returns:
        ``rows`` (one per model plus one goal-seeking row per filter), ``calibration`` (per
        filter: the reference's measures and :func:`agents.likeness.calibrate_naturalness`),
        ``table_markdown`` and the ``written`` paths.
    """
    from agents import make_operator
    from agents.likeness import calibrate_naturalness

    if base.kind != "adversary":
        raise ValueError(f"kind={base.kind!r} is invalid for a frontier: must be 'adversary'")
    if not filters or not weights:
        raise ValueError("filters and weights must each name at least one entry")
    for w in weights:
        if not math.isfinite(w) or w < 0:
            raise ValueError(f"weights entry {w!r} is invalid: must be finite and >= 0")
    out = output_folder(out, "out")
    figures = out if figures is None else output_folder(figures, "figures")
    out.mkdir(parents=True, exist_ok=True)
    figures.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    models: list[dict[str, Any]] = []
    written: list[Path] = []
    calibration: dict[str, Any] = {}
    for filter_name in filters:
        filter_rows: list[dict[str, Any]] = []
        filter_spec = replace(base, against=filter_name)
        reference = evaluate_against(GoalSeeking(), filter_name, filter_spec, episodes)
        filter_rows.append(
            {
                "filter": filter_name,
                "operator": "goal-seeking",
                "naturalness_weight": None,
                **reference,
                **input_measures(GoalSeeking(), filter_name, filter_spec),
            }
        )
        for weight in weights:
            spec = replace(base, against=filter_name, naturalness=float(weight))
            name = model_name(filter_name, weight)
            path, record = trained_model(spec, out, name, threads, progress, command)
            operator = PPOOperator(path, sha256=record["sha256"])
            result = evaluate_against(operator, filter_name, spec, episodes)
            filter_rows.append(
                {
                    "filter": filter_name,
                    "operator": name,
                    "naturalness_weight": float(weight),
                    **result,
                    **input_measures(operator, filter_name, spec),
                }
            )
            models.append(
                {
                    "name": name,
                    "model": str(path),
                    "sha256": record["sha256"],
                    "wall_time_s": record["wall_time_s"],
                    "steps_trained": record["steps_trained"],
                }
            )
        likeness_operator = make_operator(likeness_reference, config=filter_spec.env_config())
        target = input_measures(likeness_operator, filter_name, filter_spec)
        calibration[filter_name] = {
            "reference": likeness_reference,
            **target,
            **calibrate_naturalness([float(w) for w in weights], filter_rows[1:], target),
        }
        png = figures / f"frontier-{filter_name}.png"
        written.append(atomic_write_bytes(png, frontier_figure(filter_name, filter_rows)))
        rows.extend(filter_rows)
    table = markdown_table(rows) + calibration_text(calibration)
    written.append(write_csv(figures / "frontier.csv", [{c: r[c] for c in COLUMNS} for r in rows]))
    written.append(atomic_write_text(figures / "frontier.md", table))
    written.append(
        write_json(
            out / "frontier.json",
            {
                "spec": asdict(base),
                "filters": list(filters),
                "weights": [float(w) for w in weights],
                "episodes": episodes,
                "evaluation_seed": EVALUATION_SEED,
                "command": command,
                "models": models,
                "rows": rows,
                "likeness_reference": likeness_reference,
                "calibration": calibration,
            },
        )
    )
    return {"rows": rows, "calibration": calibration, "table_markdown": table, "written": written}


def calibration_text(calibration: dict[str, Any]) -> str:
    """One Markdown line per filter: the naturalness weight whose inputs match the reference."""
    lines = []
    for filter_name, found in calibration.items():
        how = (
            "interpolated between the two weights that bracket it"
            if found["bracketed"]
            else ("not bracketed by the weights trained: the nearest weight")
        )
        lines.append(
            f"* `{filter_name}`: inputs like `{found['reference']}` (bandwidth "
            f"{found['bandwidth_hz']:.2f} Hz, RMS jerk {found['jerk_rms']:.0f} rad/s^3) at "
            f"naturalness weight **w = {found['weight']:.3g}** ({how})"
        )
    return "\nCalibrated naturalness:\n\n" + "\n".join(lines) + "\n" if lines else ""
