"""Outcome rates of an operator over many seeded episodes, on the batched env.

Episode i of an evaluation seeded s is the episode a single env reset with seed s + i runs
(the vector env's convention), so the rates are reproducible and comparable between operators:
every operator meets the same starts, targets and obstacles.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from shared_env.vector import SharedControlVectorEnv

OUTCOMES = ("success", "collision", "out_of_bounds", "timeout")


def evaluate(
    operator: Any,
    episodes: int = 200,
    seed: int = 0,
    scenario: str = "paper-room",
    filter: str = "harmonic",  # noqa: A002 - the env's keyword
    config: Mapping[str, Any] | None = None,
    batch: int = 200,
) -> dict[str, float]:
    """Run ``episodes`` seeded episodes of ``operator`` and return its outcome rates.

    Episodes run ``batch`` at a time in one vector env; each env runs one episode (its first)
    and the operator is reset (with the batch's first seed) before each batch. Returned keys:
    ``episodes``, ``success``, ``collision``, ``out_of_bounds``, ``timeout`` (rates in [0, 1],
    summing to 1), ``mean_steps``, ``mean_squared_intervention`` (mean of (omega - u_h)^2 over
    all steps, rad^2/s^2: the quantity the intervention penalty of the reward weighs) and
    ``mean_k_s``.
    """
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes={episodes!r} is invalid: must be an integer >= 1")
    if not isinstance(batch, int) or batch < 1:
        raise ValueError(f"batch={batch!r} is invalid: must be an integer >= 1")
    counts = dict.fromkeys(OUTCOMES, 0)
    steps_total = 0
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
                    counts["success"] += 1
                elif final["collision"][i]:
                    counts["collision"] += 1
                elif final["out_of_bounds"][i]:
                    counts["out_of_bounds"] += 1
                else:
                    counts["timeout"] += 1
            running &= ~ended
        env.close()
        steps_total += int(steps.sum())
        done_so_far += n
    result: dict[str, float] = {"episodes": episodes}
    for key in OUTCOMES:
        result[key] = counts[key] / episodes
    result["mean_steps"] = steps_total / episodes
    result["mean_squared_intervention"] = intervention_total / max(steps_total, 1)
    result["mean_k_s"] = k_s_total / max(steps_total, 1)
    return result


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
    for name, op, label, filter_name, overrides in tqdm(
        jobs, disable=not progress, desc="evaluate"
    ):
        result = evaluate(
            op, episodes, seed=seed, scenario=scenario, filter=filter_name, config=overrides
        )
        rows.append({"operator": name, "condition": label, **result})
    by_key = {(r["operator"], r["condition"]): r for r in rows}
    for row in rows:
        off = by_key[(row["operator"], "filter off")]["success"]
        on = by_key[(row["operator"], f"filter on, k_a2={K_A2_ABOVE}")]["success"]
        row["lean_on_filter_gap"] = on - off
    return rows


def markdown_table(rows: list[dict[str, Any]], columns: list[str]) -> str:
    """Rows as a GitHub Markdown table (floats to 3 decimals)."""

    def cell(value: Any) -> str:
        return f"{value:.3f}" if isinstance(value, float) else str(value)

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(cell(row[c]) for c in columns) + " |" for row in rows]
    return "\n".join(lines) + "\n"


#: Normal quantile of the two-sided 95% intervals.
Z_95 = 1.959963984540054


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% for the default z).

    Unlike the normal (Wald) interval it stays inside [0, 1] and does not collapse to a point
    at 0 or n successes: 1000 successes in 1000 trials give (0.9962, 1.0).
    """
    if not isinstance(trials, int) or trials < 1:
        raise ValueError(f"trials={trials!r} is invalid: must be an integer >= 1")
    if not 0 <= successes <= trials:
        raise ValueError(f"successes={successes!r} is invalid: must be in [0, trials={trials}]")
    p = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * np.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return float(max(0.0, centre - half)), float(min(1.0, centre + half))


def difference_interval(
    successes_a: int, trials_a: int, successes_b: int, trials_b: int, z: float = Z_95
) -> tuple[float, float]:
    """Newcombe's hybrid score interval of p_a - p_b from the two Wilson intervals.

    It treats the two proportions as independent; for the lean-on-the-filter gap the two
    conditions meet the same seeded episodes, whose outcomes are positively correlated, so the
    interval is conservative (wider than a paired one).
    """
    p_a, p_b = successes_a / trials_a, successes_b / trials_b
    low_a, high_a = wilson_interval(successes_a, trials_a, z)
    low_b, high_b = wilson_interval(successes_b, trials_b, z)
    delta = p_a - p_b
    low = delta - np.sqrt((p_a - low_a) ** 2 + (high_b - p_b) ** 2)
    high = delta + np.sqrt((high_a - p_a) ** 2 + (p_b - low_b) ** 2)
    return max(-1.0, float(low)), min(1.0, float(high))


def with_intervals(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows of :func:`evaluation_rows` with 95% Wilson intervals of every outcome rate
    (``<outcome>_low`` / ``<outcome>_high``) and Newcombe's interval of the lean-on-the-filter
    gap (``lean_on_filter_gap_low`` / ``_high``)."""
    by_key = {(r["operator"], r["condition"]): r for r in rows}
    out = []
    for row in rows:
        n = int(row["episodes"])
        extra: dict[str, Any] = {}
        for key in OUTCOMES:
            count = int(round(row[key] * n))
            extra[f"{key}_low"], extra[f"{key}_high"] = wilson_interval(count, n)
        off = by_key[(row["operator"], "filter off")]
        on = by_key[(row["operator"], f"filter on, k_a2={K_A2_ABOVE}")]
        low, high = difference_interval(
            int(round(on["success"] * on["episodes"])),
            int(on["episodes"]),
            int(round(off["success"] * off["episodes"])),
            int(off["episodes"]),
        )
        extra["lean_on_filter_gap_low"], extra["lean_on_filter_gap_high"] = low, high
        out.append({**row, **extra})
    return out


def heldout_rows(
    operators: Mapping[str, tuple[Any, bool]],
    scenarios: list[str],
    trained_on: Mapping[str, list[str]] | None = None,
    episodes: int = 1000,
    seed: int = 200_000,
    progress: bool = True,
    config: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """:func:`evaluation_rows` on every scenario of ``scenarios``, with 95% intervals.

    Each row also carries ``scenario`` and ``held_out``: "scenario" when the operator was not
    trained on that scenario, "seeds" when it was (the seeds ``seed ..`` are far from the
    training envs' seeds), "-" for an operator with no training record (``trained_on`` maps an
    operator name to the scenarios it was trained on).
    """
    trained_on = dict(trained_on or {})
    rows: list[dict[str, Any]] = []
    for scenario in scenarios:
        block = evaluation_rows(operators, episodes, seed, scenario, progress, config)
        for row in with_intervals(block):
            seen = trained_on.get(row["operator"])
            held = "-" if seen is None else ("seeds" if scenario in seen else "scenario")
            rows.append({"scenario": scenario, "held_out": held, **row})
    return rows


def interval_cell(row: Mapping[str, Any], key: str, digits: int = 3) -> str:
    """``value [low, high]`` of a rate with its interval columns."""
    return (
        f"{row[key]:.{digits}f} [{row[key + '_low']:.{digits}f}, {row[key + '_high']:.{digits}f}]"
    )


def heldout_markdown(rows: list[dict[str, Any]]) -> str:
    """The held-out rows as a Markdown table, every rate with its 95% interval."""
    columns = ["scenario", "held_out", "operator", "condition", *OUTCOMES, "lean_on_filter_gap"]
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        cells = [str(row[c]) for c in columns[:4]]
        cells += [interval_cell(row, key) for key in (*OUTCOMES, "lean_on_filter_gap")]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def training_scenarios(record: Mapping[str, Any]) -> list[str]:
    """The scenarios a model's training record says it was trained (or cloned) on."""
    if "scenarios" in record:
        return [str(s) for s in record["scenarios"]]
    spec = record.get("spec", {})
    return [str(spec.get("scenario", "paper-room")), *[str(s) for s in spec.get("mix", [])]]
