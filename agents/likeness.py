"""How human-like an operator's inputs are: bandwidth, jerk, reaction latency, time to target.

Four measures of the operator's rate command u_h (rad/s), sampled every control period dt:

* **bandwidth** (Hz): the frequency below which 90% of the power of u_h lies. Per episode, the
  periodogram |FFT(u_h - mean u_h)|^2 over 0 .. 1/(2 dt) is accumulated and the 90% point of
  its cumulative sum read off; the episode median is reported. People steer with a bandwidth
  of a few tenths of a hertz to about 1 Hz; bang-bang or jittery policies spread power to the
  Nyquist frequency.
* **jerk** (rad/s^3): the RMS of the second difference of u_h over dt^2 (d^2 u_h / dt^2), all
  steps of all episodes pooled.
* **reaction latency** (s): from the step at which the robot enters the hysteresis set M_h of
  an obstacle (the filter's zone leaves "safe") to the first step at which u_h changes by more
  than :data:`CHANGE_THRESHOLD`; entries with no change before leaving M_h are not counted
  (their share is reported as ``no_reaction``). The median over entries is reported.
* **time to target** (s): the episode time of the successful episodes (median, 10th and 90th
  percentiles).

The same measures apply to recorded sessions (their steps carry t, u_h and zone) and to
operators run on the batched env (:func:`operator_signals`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from shared_env.vector import SharedControlVectorEnv

#: |Delta u_h| (rad/s) counted as a change of input when measuring the reaction latency.
CHANGE_THRESHOLD = 0.05
#: Share of the input power below the reported bandwidth.
POWER_SHARE = 0.9


@dataclass
class Signals:
    """One episode's input signal: times t (s), u_h (rad/s), whether the pose is in M_h (or
    M_d), and whether it reached its target."""

    t: np.ndarray
    u_h: np.ndarray
    in_m_h: np.ndarray
    success: bool


def bandwidth(u_h: np.ndarray, dt: float, share: float = POWER_SHARE) -> float:
    """Frequency (Hz) below which ``share`` of the power of u_h - mean(u_h) lies (NaN for a
    constant or too short signal)."""
    u = np.asarray(u_h, dtype=np.float64)
    if u.size < 4:
        return float("nan")
    power = np.abs(np.fft.rfft(u - u.mean())) ** 2
    total = power.sum()
    if total <= 1e-12 * u.size:
        return float("nan")
    freqs = np.fft.rfftfreq(u.size, dt)
    cumulative = np.cumsum(power) / total
    return float(freqs[int(np.searchsorted(cumulative, share))])


def jerk_squares(u_h: np.ndarray, dt: float) -> np.ndarray:
    """(d^2 u_h / dt^2)^2 at each interior step (second differences)."""
    u = np.asarray(u_h, dtype=np.float64)
    if u.size < 3:
        return np.zeros(0)
    return (np.diff(u, 2) / (dt * dt)) ** 2


def reaction_latencies(signals: Signals, threshold: float = CHANGE_THRESHOLD) -> list[float]:
    """Latency (s) of each entry into M_h, NaN where u_h did not change before leaving it."""
    inside = np.asarray(signals.in_m_h, dtype=bool)
    change = np.zeros(inside.size, dtype=bool)
    change[1:] = np.abs(np.diff(signals.u_h)) > threshold
    entries = np.flatnonzero(inside & ~np.concatenate([[False], inside[:-1]]))
    latencies = []
    for k in entries:
        j = k
        while j < inside.size and inside[j] and not change[j]:
            j += 1
        reacted = j < inside.size and inside[j] and change[j]
        latencies.append(float(signals.t[j] - signals.t[k]) if reacted else float("nan"))
    return latencies


def measures(episodes: Iterable[Signals], dt: float) -> dict[str, float]:
    """The four measures over ``episodes`` (see the module docstring)."""
    episodes = list(episodes)
    if not episodes:
        raise ValueError("episodes=[] is invalid: give at least one episode")
    bands = [bandwidth(e.u_h, dt) for e in episodes]
    jerks = np.concatenate([jerk_squares(e.u_h, dt) for e in episodes])
    latencies = np.asarray([x for e in episodes for x in reaction_latencies(e)], dtype=float)
    times = np.asarray([e.t[-1] for e in episodes if e.success and e.t.size], dtype=float)
    reacted = latencies[np.isfinite(latencies)]

    def quantile(values: np.ndarray, q: float) -> float:
        return float(np.quantile(values, q)) if values.size else float("nan")

    return {
        "episodes": len(episodes),
        "success": float(np.mean([e.success for e in episodes])),
        "bandwidth_hz": float(np.nanmedian(bands)) if np.isfinite(bands).any() else float("nan"),
        "jerk_rms": float(np.sqrt(jerks.mean())) if jerks.size else float("nan"),
        "mean_abs_u_h": float(np.mean(np.abs(np.concatenate([e.u_h for e in episodes])))),
        "m_h_entries": int(latencies.size),
        "latency_s": quantile(reacted, 0.5),
        "no_reaction": float(np.mean(~np.isfinite(latencies))) if latencies.size else float("nan"),
        "time_to_target_p10": quantile(times, 0.1),
        "time_to_target_median": quantile(times, 0.5),
        "time_to_target_p90": quantile(times, 0.9),
    }


def _in_m_h(zone: Any) -> np.ndarray:
    zone = np.asarray(zone)
    if zone.dtype.kind in "US" or zone.dtype == object:
        return np.asarray([str(z) != "safe" for z in zone.reshape(-1)])
    return zone.reshape(-1) != 0


def session_signals(steps: list[Mapping[str, Any]]) -> Signals:
    """The signal of a recorded session's steps (each with t, u_h and zone)."""
    for key in ("t", "u_h", "zone"):
        if steps and key not in steps[0]:
            raise ValueError(f"session steps have no {key!r}: record them to measure likeness")
    return Signals(
        t=np.asarray([s["t"] for s in steps], dtype=np.float64),
        u_h=np.asarray([s["u_h"] for s in steps], dtype=np.float64),
        in_m_h=_in_m_h([s["zone"] for s in steps]),
        success=bool(steps[-1].get("success", False)) if steps else False,
    )


def operator_signals(
    operator: Any,
    episodes: int = 200,
    seed: int = 300_000,
    scenario: str = "paper-room",
    filter: str = "harmonic",  # noqa: A002 - the env's keyword
    config: Mapping[str, Any] | None = None,
) -> list[Signals]:
    """The signals of ``episodes`` seeded episodes of ``operator`` (episode i: seed + i)."""
    env = SharedControlVectorEnv(
        episodes, scenario=scenario, filter=filter, config=config, autoreset_mode="SameStep"
    )
    obs, info = env.reset(seed=seed)
    if hasattr(operator, "reset"):
        operator.reset(seed)
    running = np.ones(episodes, dtype=bool)
    rows: list[list[tuple[float, float, bool]]] = [[] for _ in range(episodes)]
    success = np.zeros(episodes, dtype=bool)
    while running.any():
        actions = operator.act(obs, info)
        obs, _, terminated, truncated, info = env.step(actions)
        ended = terminated | truncated
        t, u_h, inside = info["t"], info["u_h"], _in_m_h(info["zone"])
        if ended.any():
            final = info["final_info"]
            t = np.where(ended, final["t"], t)
            u_h = np.where(ended, final["u_h"], u_h)
            inside = np.where(ended, _in_m_h(final["zone"]), inside)
            success = np.where(ended & running, np.asarray(final["success"], bool), success)
        for i in np.flatnonzero(running):
            rows[i].append((float(t[i]), float(u_h[i]), bool(inside[i])))
        running &= ~ended
    env.close()
    return [
        Signals(
            t=np.asarray([r[0] for r in row]),
            u_h=np.asarray([r[1] for r in row]),
            in_m_h=np.asarray([r[2] for r in row]),
            success=bool(success[i]),
        )
        for i, row in enumerate(rows)
    ]


def closest(table: list[dict[str, Any]], reference: Mapping[str, Any]) -> list[tuple[str, float]]:
    """Rows of ``table`` by their distance to ``reference`` in (log bandwidth, log jerk,
    latency, log median time to target), nearest first: pick the surrogate closest to a
    group of recorded participants."""
    keys = [("bandwidth_hz", True), ("jerk_rms", True), ("latency_s", False)]
    keys.append(("time_to_target_median", True))

    def value(row: Mapping[str, Any], key: str, log: bool) -> float:
        x = float(row[key])
        return float(np.log(max(x, 1e-6))) if log else x

    scored = []
    for row in table:
        parts = [
            (value(row, k, log) - value(reference, k, log)) ** 2
            for k, log in keys
            if np.isfinite(row[k]) and np.isfinite(reference[k])
        ]
        scored.append((str(row["operator"]), float(np.sqrt(sum(parts))) if parts else np.inf))
    return sorted(scored, key=lambda item: item[1])


#: Columns of the likeness table, in order.
TABLE_COLUMNS = (
    "operator",
    "source",
    "episodes",
    "success",
    "bandwidth_hz",
    "jerk_rms",
    "mean_abs_u_h",
    "latency_s",
    "no_reaction",
    "m_h_entries",
    "time_to_target_p10",
    "time_to_target_median",
    "time_to_target_p90",
)


def likeness_figure(table: list[dict[str, Any]], path: Any) -> Any:
    """One PNG: bandwidth, jerk, reaction latency and time to target of every row."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from shared_env.analysis.io import atomic_write_bytes

    names = [str(row["operator"]) for row in table]
    colours = ["tab:orange" if row["source"] != "simulated" else "tab:blue" for row in table]
    y = np.arange(len(names))
    fig, axes = plt.subplots(1, 4, figsize=(15, 0.42 * len(names) + 1.6), sharey=True)
    panels = [
        ("bandwidth_hz", "input bandwidth (Hz, 90% power)", False),
        ("jerk_rms", "RMS jerk d²u_h/dt² (rad/s³)", True),
        ("latency_s", "reaction latency after entering M_h (s)", False),
    ]
    for ax, (key, label, log) in zip(axes[:3], panels, strict=True):
        ax.barh(y, [row[key] for row in table], color=colours)
        ax.set_xlabel(label)
        if log:
            ax.set_xscale("log")
        ax.grid(axis="x", alpha=0.3)
    ax = axes[3]
    for k, row in enumerate(table):
        lo, mid, hi = (row[f"time_to_target_{q}"] for q in ("p10", "median", "p90"))
        ax.plot([lo, hi], [k, k], color=colours[k], lw=2)
        ax.plot([mid], [k], "o", color=colours[k])
    ax.set_xlabel("time to target (s): median, p10-p90")
    ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(y, names)
    axes[0].invert_yaxis()
    fig.suptitle("Human-likeness of the operators' inputs (blue: simulated; orange: sessions)")
    fig.tight_layout()
    import io

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    return atomic_write_bytes(path, buffer.getvalue())


def calibrate_naturalness(
    weights: list[float], rows: list[Mapping[str, Any]], reference: Mapping[str, Any]
) -> dict[str, Any]:
    """The naturalness weight at which an adversary's inputs look like ``reference``'s.

    ``rows[k]`` are the likeness measures of the adversary trained with naturalness
    ``weights[k]``. For bandwidth and jerk (in logs) the mismatch
    ``|log(x_k / x_ref)|`` is summed per weight; the weight returned is where the sum is least,
    refined by linear interpolation of the signed bandwidth-plus-jerk mismatch between the two
    neighbouring weights whose signs differ (then the reference is bracketed). When it is not
    bracketed, ``bracketed`` is False and the nearest weight is returned: train adversaries at
    larger (or smaller) weights to bracket it.
    """
    if len(weights) != len(rows) or not rows:
        raise ValueError("weights and rows must pair up and be non-empty")
    order = np.argsort(weights)
    w = np.asarray(weights, dtype=float)[order]
    signed, absolute = [], []
    for k in order:
        parts = [
            np.log(max(float(rows[k][key]), 1e-9) / max(float(reference[key]), 1e-9))
            for key in ("bandwidth_hz", "jerk_rms")
        ]
        signed.append(float(sum(parts)))
        absolute.append(float(sum(abs(p) for p in parts)))
    best = int(np.argmin(absolute))
    result = {"weight": float(w[best]), "bracketed": False, "mismatch": absolute[best]}
    for k in range(len(w) - 1):
        if signed[k] == 0 or signed[k] * signed[k + 1] < 0:
            a, b = signed[k], signed[k + 1]
            fraction = 0.0 if a == b else a / (a - b)
            result.update(weight=float(w[k] + fraction * (w[k + 1] - w[k])), bracketed=True)
            break
    result["signed_mismatch"] = dict(zip(map(float, w), signed, strict=True))
    return result
