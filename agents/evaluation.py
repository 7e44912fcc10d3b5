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
