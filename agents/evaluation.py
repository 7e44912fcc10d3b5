"""Outcome rates of an operator over many seeded episodes, on the batched env.

Episode i of an evaluation seeded s is the episode a single env reset with seed s + i runs
(the vector env's convention), so the rates are reproducible and comparable between operators:
every operator meets the same starts, targets and obstacles. Every rate comes with its 95% Wilson
interval, the mean episode length and the success gap ON - OFF with Student-t intervals
(:mod:`shared_env.analysis.report`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from shared_env.analysis.report import mean_interval, wilson_interval
from shared_env.vector import SharedControlVectorEnv

OUTCOMES = ("success", "collision", "out_of_bounds", "timeout")


@dataclass(frozen=True)
class EpisodeOutcomes:
    """Per-episode results of a seeded evaluation, in seed order.

    ``outcome`` holds an index into :data:`OUTCOMES`, ``steps`` the episode lengths;
    ``squared_intervention`` and ``k_s`` the sums of (omega - u_h)^2 and of k_s over all steps.
    """

    outcome: np.ndarray
    steps: np.ndarray
    squared_intervention: float
    k_s: float

    def flags(self, name: str) -> np.ndarray:
        """Boolean per episode: did it end in outcome ``name``."""
        return self.outcome == OUTCOMES.index(name)


def run_episodes(
    operator: Any,
    episodes: int = 200,
    seed: int = 0,
    scenario: str = "paper-room",
    filter: str = "harmonic",  # noqa: A002 - the env's keyword
    config: Mapping[str, Any] | None = None,
    batch: int = 200,
) -> EpisodeOutcomes:
    """Run ``episodes`` seeded episodes of ``operator``; the per-episode outcomes.

    Episodes run ``batch`` at a time in one vector env; each env runs one episode (its first)
    and the operator is reset (with the batch's first seed) before each batch.
    """
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes={episodes!r} is invalid: must be an integer >= 1")
    if not isinstance(batch, int) or batch < 1:
        raise ValueError(f"batch={batch!r} is invalid: must be an integer >= 1")
    outcome = np.empty(episodes, dtype=np.int64)
    lengths = np.empty(episodes, dtype=np.int64)
    intervention_total = 0.0
    k_s_total = 0.0
    done_so_far = 0
    while done_so_far < episodes:
        n = min(batch, episodes - done_so_far)
        env = SharedControlVectorEnv(
            n, scenario=scenario, filter=filter, config=config, autoreset_mode="SameStep"
        )
        first_seed = seed + done_so_far
        obs, info = env.reset(seed=first_seed)
        if hasattr(operator, "reset"):
            operator.reset(first_seed)
        running = np.ones(n, dtype=bool)
        steps = np.zeros(n, dtype=np.int64)
        while running.any():
            actions = operator.act(obs, info)
            obs, _, terminated, truncated, info = env.step(actions)
            gap = info["omega"] - info["u_h"]
            k_s = info["k_s"]
            ended = terminated | truncated
            if ended.any():
                final = info["final_info"]
                gap = np.where(ended, final["omega"] - final["u_h"], gap)
                k_s = np.where(ended, final["k_s"], k_s)
            intervention_total += float((gap[running] ** 2).sum())
            k_s_total += float(k_s[running].sum())
            steps[running] += 1
            for i in np.flatnonzero(ended & running):
                if final["success"][i]:
                    name = "success"
                elif final["collision"][i]:
                    name = "collision"
                elif final["out_of_bounds"][i]:
                    name = "out_of_bounds"
                else:
                    name = "timeout"
                outcome[done_so_far + i] = OUTCOMES.index(name)
            running &= ~ended
        env.close()
        lengths[done_so_far : done_so_far + n] = steps
        done_so_far += n
    return EpisodeOutcomes(outcome, lengths, intervention_total, k_s_total)


def summarise_outcomes(outcomes: EpisodeOutcomes) -> dict[str, float]:
    """Rates with 95% intervals from per-episode outcomes.

    Keys: ``episodes``; for each outcome of :data:`OUTCOMES` its rate (in [0, 1], the rates
    summing to 1) and its Wilson interval ``<outcome>_low`` / ``<outcome>_high``;
    ``mean_steps`` with its Student-t interval ``mean_steps_low`` / ``mean_steps_high``;
    ``mean_squared_intervention`` (mean of (omega - u_h)^2 over all steps, rad^2/s^2: the
    quantity the intervention penalty of the reward weighs) and ``mean_k_s``.
    """
    episodes = int(outcomes.outcome.size)
    result: dict[str, float] = {"episodes": episodes}
    for key in OUTCOMES:
        count = int(outcomes.flags(key).sum())
        low, high = wilson_interval(count, episodes)
        result[key] = count / episodes
        result[f"{key}_low"] = low
        result[f"{key}_high"] = high
    mean, low, high, _ = mean_interval(outcomes.steps.astype(np.float64))
    result["mean_steps"] = mean
    result["mean_steps_low"] = low
    result["mean_steps_high"] = high
    total_steps = max(int(outcomes.steps.sum()), 1)
    result["mean_squared_intervention"] = outcomes.squared_intervention / total_steps
    result["mean_k_s"] = outcomes.k_s / total_steps
    return result


def evaluate(
    operator: Any,
    episodes: int = 200,
    seed: int = 0,
    scenario: str = "paper-room",
    filter: str = "harmonic",  # noqa: A002 - the env's keyword
    config: Mapping[str, Any] | None = None,
    batch: int = 200,
) -> dict[str, float]:
    """Run ``episodes`` seeded episodes of ``operator`` and return its outcome rates with 95%
    confidence intervals (:func:`run_episodes`, then :func:`summarise_outcomes`)."""
    return summarise_outcomes(
        run_episodes(operator, episodes, seed, scenario, filter, config, batch)
    )


def paired_gap(on: np.ndarray, off: np.ndarray) -> tuple[float, float, float]:
    """(mean, low, high) of success ON minus success OFF over the same seeded episodes.

    The episodes are paired (the same seed with and without the filter), so the interval is the
    Student-t 95% interval of the per-episode differences (each -1, 0 or 1); it has zero width
    when every episode differs the same way.
    """
    differences = on.astype(np.float64) - off.astype(np.float64)
    mean, low, high, _ = mean_interval(differences)
    return mean, low, high


#: k_a2 values of the adversary rows: below and above U_h / 2 = 1 (Eq. 23 asks k_a2 > U_h/2).
K_A2_BELOW, K_A2_ABOVE = 0.8, 1.2


def conditions(
    adversarial: bool, base: Mapping[str, Any] | None = None
) -> list[tuple[str, str, dict[str, Any]]]:
    """(label, filter, config overrides) an operator is evaluated under.

    Every operator: the filter OFF and ON (default gains). Adversaries also: the filter ON with
    k_a2 below U_h / 2 (guarantees voided, checked with ``guarantees="ignore"``). ``base`` are
    overrides applied first in every condition (the condition's own keys win).
    """
    rows = [
        ("filter off", "none", {"guarantees": "ignore"}),
        (f"filter on, k_a2={K_A2_ABOVE}", "harmonic", {"guarantees": "ignore", "k_a2": K_A2_ABOVE}),
    ]
    if adversarial:
        rows.append(
            (
                f"filter on, k_a2={K_A2_BELOW}",
                "harmonic",
                {"guarantees": "ignore", "k_a2": K_A2_BELOW},
            )
        )
    return [(label, name, {**dict(base or {}), **overrides}) for label, name, overrides in rows]


def evaluation_rows(
    operators: Mapping[str, tuple[Any, bool]],
    episodes: int = 200,
    seed: int = 100_000,
    scenario: str = "paper-room",
    progress: bool = True,
    config: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Outcome rates of each operator under :func:`conditions`, plus the lean-on-the-filter gap.

    ``operators`` maps a name to (operator, adversarial). The gap of a row is the operator's
    success with the filter ON (default gains) minus its success with the filter OFF: how much
    of its success it owes to the filter. Seeds ``seed .. seed + episodes - 1`` are the same
    episodes for every operator and condition. ``config`` are overrides applied in every
    condition (see :func:`conditions`); build the operators for the same configuration
    (``agents.make_operator(name, config=config)``).
    """
    from tqdm.auto import tqdm

    jobs = [
        (name, op, label, filter_name, config)
        for name, (op, adversarial) in operators.items()
        for label, filter_name, overrides in conditions(adversarial, config)
    ]
    rows: list[dict[str, Any]] = []
    success: dict[tuple[str, str], np.ndarray] = {}
    for name, op, label, filter_name, overrides in tqdm(
        jobs, disable=not progress, desc="evaluate"
    ):
        outcomes = run_episodes(
            op, episodes, seed=seed, scenario=scenario, filter=filter_name, config=overrides
        )
        success[(name, label)] = outcomes.flags("success")
        rows.append({"operator": name, "condition": label, **summarise_outcomes(outcomes)})
    for row in rows:
        off = success[(row["operator"], "filter off")]
        on = success[(row["operator"], f"filter on, k_a2={K_A2_ABOVE}")]
        gap, low, high = paired_gap(on, off)
        row["lean_on_filter_gap"] = gap
        row["lean_on_filter_gap_low"] = low
        row["lean_on_filter_gap_high"] = high
    return rows


#: The evaluation table's columns: (key, heading, kind). A "rate" is shown in percent with its
#: Wilson interval, a "gap" in percentage points with its paired interval, "steps" as a mean
#: number of steps with its Student-t interval, a "number" as it is (floats to 3 decimals).
TABLE_COLUMNS = (
    ("operator", "operator", "text"),
    ("condition", "condition", "text"),
    ("episodes", "n", "text"),
    ("success", "success %", "rate"),
    ("collision", "collision %", "rate"),
    ("out_of_bounds", "out of bounds %", "rate"),
    ("timeout", "timeout %", "rate"),
    ("lean_on_filter_gap", "success gap ON - OFF (points)", "gap"),
    ("mean_steps", "mean steps", "steps"),
)


def format_cell(row: Mapping[str, Any], key: str, kind: str) -> str:
    """One table cell: the value and, for numbers, its 95% interval ``value [low, high]``."""
    if kind == "text":
        return str(row[key])
    if kind == "number":
        value = row[key]
        return f"{value:.3f}" if isinstance(value, float) else str(value)
    value, low, high = row[key], row.get(f"{key}_low"), row.get(f"{key}_high")
    if kind in ("rate", "gap"):
        scale, digits = 100.0, 1
    else:
        scale, digits = 1.0, 0
    text = f"{value * scale:.{digits}f}"
    if low is None or high is None or not (np.isfinite(low) and np.isfinite(high)):
        return text
    return f"{text} [{low * scale:.{digits}f}, {high * scale:.{digits}f}]"


def markdown_table(
    rows: list[dict[str, Any]], columns: Sequence[tuple[str, str, str]] = TABLE_COLUMNS
) -> str:
    """Rows as a GitHub Markdown table: each number with its 95% confidence interval, rates in
    percent to one decimal, steps to the nearest step."""
    lines = ["| " + " | ".join(head for _, head, _ in columns) + " |"]
    lines.append("|" + "".join("---|" if kind == "text" else "--:|" for _, _, kind in columns))
    for row in rows:
        lines.append("| " + " | ".join(format_cell(row, k, kind) for k, _, kind in columns) + " |")
    return "\n".join(lines) + "\n"


#: What the table's intervals are, for the text under it.
TABLE_NOTE = (
    "Each number: value [95% confidence interval]. Rates: Wilson score intervals. The success "
    "gap is success with the filter ON (k_a2 = 1.2) minus success with it OFF over the same "
    "seeded episodes: a Student-t interval of the paired per-episode differences. Mean steps: "
    "Student-t interval."
)


#: The held-out table's columns: the scenario and whether it (or only its seeds) was held out,
#: then the evaluation table's.
HELDOUT_COLUMNS = (
    ("scenario", "scenario", "text"),
    ("held_out", "held out", "text"),
    *TABLE_COLUMNS,
)


def heldout_rows(
    operators: Mapping[str, tuple[Any, bool]],
    scenarios: Sequence[str],
    trained_on: Mapping[str, Sequence[str]] | None = None,
    episodes: int = 1000,
    seed: int = 200_000,
    progress: bool = True,
    config: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """:func:`evaluation_rows` on every scenario of ``scenarios`` (95% intervals included).

    Each row also carries ``scenario`` and ``held_out``: "scenario" when the operator was not
    trained on that scenario, "seeds" when it was (the evaluation seeds ``seed ..`` are far from
    the training envs' seeds), "-" for an operator with no training record (``trained_on`` maps
    an operator name to the scenarios it was trained on).
    """
    trained_on = dict(trained_on or {})
    rows: list[dict[str, Any]] = []
    for scenario in scenarios:
        for row in evaluation_rows(operators, episodes, seed, scenario, progress, config):
            seen = trained_on.get(row["operator"])
            held = "-" if seen is None else ("seeds" if scenario in seen else "scenario")
            rows.append({"scenario": scenario, "held_out": held, **row})
    return rows


def training_scenarios(record: Mapping[str, Any]) -> list[str]:
    """The scenarios a model's training record says it was trained (or cloned) on."""
    if "scenarios" in record:
        return [str(s) for s in record["scenarios"]]
    spec = record.get("spec", {})
    return [str(spec.get("scenario", "paper-room")), *[str(s) for s in spec.get("mix", [])]]
