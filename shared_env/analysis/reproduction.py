"""The experiments of Sec. 4 of Ton, Kan & Mehta (2017), run in the environment.

* Table I: R_m (Eq. 29) from the starts Z1, Z2, Z3 of Fig. 11 for beta in {0.01, 0.1, 1}
  (gamma = 1, k_a2 = 1), and the gamma sweep {0.01, 0.1, 1} from Z2 at beta = 1 (Fig. 13).
  The paper gives no operator input for these runs; the operator is ``Idle`` (no key pressed).
* Table II: the persistent adversarial input of Fig. 14: once the robot enters M_d the operator
  holds the left arrow key (a counter-clockwise turn, toward the obstacle from Z2) with the
  paper's ramping keyboard (:class:`agents.KeyboardRamp`), for k_a1 in 0.3 .. 1.7
  (beta = gamma = 1, k_a2 = 1). A collision does not end the episode
  (``terminate_on_collision=False``), so R_m below r_o is measured as in the paper.
* Table III: the same input for k_a2 in 1.0 .. 2.0 at k_a1 = 0.7 (Fig. 15).
* Figures: three trials in the paper's room with scripted key presses (Figs. 7-10), the
  trajectories of Table I (Fig. 11), theta_tilde from Z3 (Fig. 12), the gamma runs (Fig. 13),
  the adversarial runs (Figs. 14, 15) and the overlap cases (Fig. 16).

A *setting* is what the paper leaves unstated: r_d, r_h, the robot's radius, rate limit,
actuator lag, heading noise, dt and the singular-line offset. :data:`DEFAULT_SETTING` is the
environment's default model; :data:`PAPER_ROBOT_SETTING` is the ``paper-robot`` choice found by
:func:`search_paper_robot` (a seeded random search followed by Nelder-Mead, minimising the RMS
difference of R_m over Tables I-III).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from shared_env.analysis.metrics import collided, min_center_distance
from shared_env.analysis.rollout import Trajectory, run_episode
from shared_env.config import ROBOT_PROFILES
from shared_env.env import SharedControlEnv
from shared_env.scenarios import PAPER_R_D, PAPER_R_H, Obstacle, Scenario, make_scenario

#: Table I of the paper: R_m (m) by start (rows) and beta in (0.01, 0.1, 1.0) (columns).
PAPER_TABLE_I: dict[str, tuple[float, float, float]] = {
    "Z1": (0.3756, 0.5577, 0.7281),
    "Z2": (0.5073, 0.6216, 0.7877),
    "Z3": (0.5998, 0.6935, 0.8202),
}
TABLE_I_BETAS = (0.01, 0.1, 1.0)
#: R_m (m) from Z2 at beta = 1 for gamma in (0.01, 0.1, 1.0) (Sec. 4.2, Figs. 13 and 11f).
PAPER_GAMMA: tuple[float, float, float] = (0.7871, 0.7883, 0.7877)
GAMMAS = (0.01, 0.1, 1.0)
#: Table II: R_m (m) for k_a1 in 0.3 .. 1.7 (beta = gamma = 1, k_a2 = 1).
TABLE_II_K_A1 = (0.3, 0.5, 0.7, 0.9, 1.1, 1.3, 1.5, 1.7)
PAPER_TABLE_II = (0.0685, 0.2529, 0.4509, 0.5693, 0.6091, 0.5910, 0.6896, 0.6460)
#: Table III: R_m (m) for k_a2 in 1.0 .. 2.0 (beta = gamma = 1, k_a1 = 0.7).
TABLE_III_K_A2 = (1.0, 1.2, 1.4, 1.6, 1.8, 2.0)
PAPER_TABLE_III = (0.4683, 0.4635, 0.4789, 0.4682, 0.4714, 0.4688)
#: The start of the adversarial runs (the paper's robot entered M_d "from the left").
ADVERSARIAL_START = "Z2"
#: Longest adversarial episode (s): the robot circles under the held key after the first pass.
ADVERSARIAL_DURATION = 30.0
#: Seed of every episode.
SEED = 0


@dataclass(frozen=True)
class Setting:
    """The parameters the paper does not state (Sec. 4), as one named choice.

    Attributes:
        name: label in the report.
        r_d, r_h: danger and hysteresis radii (m) of the obstacle (r_o = 0.37 m).
        radius: robot radius (m), added to r_o, r_d, r_h.
        omega_max: rate limit (rad/s); inf is none.
        actuator_tau: first-order lag on omega (s).
        heading_noise: std of the heading the filter measures (rad).
        dt: control period (s).
        singular_offset: the singular-line heading offset (rad), controller.singular_offset.
    """

    name: str
    r_d: float = PAPER_R_D
    r_h: float = PAPER_R_H
    radius: float = 0.0
    omega_max: float = math.inf
    actuator_tau: float = 0.0
    heading_noise: float = 0.0
    dt: float = 0.05
    singular_offset: float = 0.5

    def config(self, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The env configuration of this setting with the experiment's ``overrides``."""
        config: dict[str, Any] = {
            "dt": self.dt,
            "guarantees": "ignore",
            "terminate_on_collision": False,
            "robot": {
                "radius": self.radius,
                "omega_max": self.omega_max,
                "actuator_tau": self.actuator_tau,
                "heading_noise": self.heading_noise,
            },
            "controller": {"singular_offset": self.singular_offset},
        }
        for key, value in (overrides or {}).items():
            config["controller"][key] = value
        return config

    def scenario(self, start: str) -> Scenario:
        """The single-obstacle scenario of Fig. 11 from ``start`` with this r_d, r_h."""
        base = make_scenario("paper-single", start=start)
        obstacles = tuple(replace(ob, r_d=self.r_d, r_h=self.r_h) for ob in base.obstacles)
        return replace(base, obstacles=obstacles)

    def describe(self) -> str:
        """One line of the values, for the report."""
        return ", ".join(f"{k} = {_fmt(v)}" for k, v in asdict(self).items() if k != "name")


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return "inf" if math.isinf(value) else f"{value:.4g}"
    return str(value)


#: The environment's default model (the paper's ideal unicycle, Eq. 1).
DEFAULT_SETTING = Setting("default")

#: The ``paper-robot`` choice: the result of ``search_paper_robot()`` (``python
#: scripts/reproduce_paper.py --search``), rounded to 3 digits; its robot part is
#: ``ROBOT_PROFILES["paper-robot"]``.
PAPER_ROBOT_SETTING = Setting(
    "paper-robot",
    r_d=PAPER_R_D,
    r_h=PAPER_R_H,
    dt=0.05,
    singular_offset=0.5,
    **ROBOT_PROFILES["paper-robot"],
)

#: Parameters of the search and their bounds (the lower bound of r_h is r_d + 0.05).
SEARCH_BOUNDS: dict[str, tuple[float, float]] = {
    "r_d": (0.85, 1.3),
    "r_h_margin": (0.05, 0.5),
    "radius": (0.0, 0.2),
    "omega_rate": (0.0, 1.0),  # 1 / omega_max: 0 is no limit, 1 is 1 rad/s
    "actuator_tau": (0.0, 0.4),
    "heading_noise": (0.0, 0.1),
    "dt": (0.02, 0.1),
    "singular_offset": (0.02, 1.0),
}


def setting_from_vector(values: Sequence[float], name: str = "candidate") -> Setting:
    """The :class:`Setting` of a point of :data:`SEARCH_BOUNDS` (clipped to the bounds)."""
    v = {
        k: float(np.clip(x, lo, hi))
        for (k, (lo, hi)), x in zip(SEARCH_BOUNDS.items(), values, strict=True)
    }
    return Setting(
        name,
        r_d=v["r_d"],
        r_h=v["r_d"] + v["r_h_margin"],
        radius=v["radius"],
        omega_max=math.inf if v["omega_rate"] < 1e-3 else 1.0 / v["omega_rate"],
        actuator_tau=v["actuator_tau"],
        heading_noise=v["heading_noise"],
        dt=v["dt"],
        singular_offset=v["singular_offset"],
    )


# --- running one case ------------------------------------------------------------------------
def run_case(
    setting: Setting,
    start: str,
    overrides: Mapping[str, Any] | None = None,
    operator: Any = None,
    duration: float | None = None,
) -> Trajectory:
    """One episode of ``operator`` (default Idle) from ``start`` under ``setting``."""
    from agents import Idle

    config = setting.config(overrides)
    if duration is not None:
        config["max_steps"] = int(round(duration / setting.dt))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = SharedControlEnv(scenario=setting.scenario(start), config=config)
    try:
        return run_episode(env, operator if operator is not None else Idle(), seed=SEED)
    finally:
        env.close()


def danger_entry_time(trajectory: Trajectory) -> float:
    """Time (s) of the first step decided inside M_d; inf if the robot never entered it."""
    zones = trajectory.column("zone")
    hits = np.flatnonzero(zones == "danger")
    if hits.size == 0:
        return math.inf
    return float(trajectory.records[int(hits[0])]["t"] - trajectory.records[0]["t"])


def adversarial_case(setting: Setting, overrides: Mapping[str, Any]) -> Trajectory:
    """The persistent left key of Figs. 14/15, pressed when the robot first enters M_d.

    The entry time is that of the idle run (both operators are idle until then).
    """
    from agents import KeyboardRamp

    idle = run_case(setting, ADVERSARIAL_START, overrides)
    entry = danger_entry_time(idle)
    operator = KeyboardRamp(schedule=[(entry, 1e6, "left")], u_h_max=2.0, dt=setting.dt)
    return run_case(setting, ADVERSARIAL_START, overrides, operator, ADVERSARIAL_DURATION)


# --- the tables ------------------------------------------------------------------------------
@dataclass
class Tables:
    """Every R_m of Tables I-III (and the gamma sweep) for one setting, with the runs."""

    setting: Setting
    table_i: dict[str, list[float]]
    gamma: list[float]
    table_ii: list[float]
    table_ii_collision: list[bool]
    table_iii: list[float]
    trajectories: dict[str, Trajectory]

    def residuals(self) -> np.ndarray:
        """Ours - paper over Tables I, II and III (the gamma sweep repeats Table I's Z2)."""
        ours = [v for z in PAPER_TABLE_I for v in self.table_i[z]]
        ours += list(self.table_ii) + list(self.table_iii)
        paper = [v for z in PAPER_TABLE_I for v in PAPER_TABLE_I[z]]
        paper += list(PAPER_TABLE_II) + list(PAPER_TABLE_III)
        return np.asarray(ours) - np.asarray(paper)

    def rms(self, part: str = "all") -> float:
        """RMS of the R_m differences over "all", "I", "II" or "III"."""
        r = self.residuals()
        parts = {"I": r[:9], "II": r[9:17], "III": r[17:], "all": r}
        return float(np.sqrt(np.mean(parts[part] ** 2)))


def run_tables(setting: Setting, keep: bool = False) -> Tables:
    """Run Tables I-III under ``setting`` (``keep``: store the trajectories for figures)."""
    trajectories: dict[str, Trajectory] = {}
    table_i: dict[str, list[float]] = {}
    for start in PAPER_TABLE_I:
        row = []
        for beta in TABLE_I_BETAS:
            tr = run_case(setting, start, {"beta": beta, "k_a2": 1.0})
            row.append(min_center_distance(tr))
            if keep:
                trajectories[f"I_{start}_beta{beta:g}"] = tr
        table_i[start] = row
    gamma = []
    for g in GAMMAS:
        if g == 1.0:
            gamma.append(table_i["Z2"][2])
            continue
        tr = run_case(setting, "Z2", {"beta": 1.0, "gamma": g, "k_a2": 1.0})
        gamma.append(min_center_distance(tr))
        if keep:
            trajectories[f"gamma_{g:g}"] = tr
    table_ii, table_ii_collision = [], []
    for k in TABLE_II_K_A1:
        tr = adversarial_case(setting, {"k_a1": k, "k_a2": 1.0})
        table_ii.append(min_center_distance(tr))
        table_ii_collision.append(collided(tr))
        if keep:
            trajectories[f"II_k_a1_{k:g}"] = tr
    table_iii = []
    for k in TABLE_III_K_A2:
        tr = adversarial_case(setting, {"k_a1": 0.7, "k_a2": k})
        table_iii.append(min_center_distance(tr))
        if keep:
            trajectories[f"III_k_a2_{k:g}"] = tr
    return Tables(
        setting, table_i, gamma, table_ii, table_ii_collision, table_iii, trajectories
    )


# --- the trends the paper states --------------------------------------------------------------
def trends(t: Tables) -> list[tuple[str, bool]]:
    """Each trend Sec. 4.2 states, and whether ``t`` shows it."""
    rows = t.table_i
    grows_beta = {z: rows[z][0] < rows[z][1] < rows[z][2] for z in rows}
    offset = all(rows["Z1"][k] < rows["Z2"][k] < rows["Z3"][k] for k in range(3))
    r_o = 0.37 + t.setting.radius
    ii = t.table_ii
    return [
        ("Table I: R_m grows with beta from Z1", grows_beta["Z1"]),
        ("Table I: R_m grows with beta from Z2", grows_beta["Z2"]),
        ("Table I: R_m grows with beta from Z3", grows_beta["Z3"]),
        ("Table I: R_m grows with the offset from the singular line (Z1 < Z2 < Z3)", offset),
        ("gamma hardly matters (spread of R_m over gamma < 0.02 m)", max(t.gamma) - min(t.gamma)
         < 0.02),
        (
            "Table II: collision (R_m < r_o) at k_a1 = 0.3 and 0.5",
            ii[0] < r_o and ii[1] < r_o,
        ),
        ("Table II: no collision for k_a1 >= 0.7", all(v >= r_o for v in ii[2:])),
        ("Table II: R_m rises from k_a1 = 0.3 to 1.1", ii[0] < ii[1] < ii[2] < ii[3] < ii[4]),
        (
            "Table II: little change for k_a1 = 1.3 .. 1.7 (spread < 0.1 m)",
            max(ii[5:]) - min(ii[5:]) < 0.1,
        ),
        (
            "Table III: flat in k_a2 (spread < 0.02 m)",
            max(t.table_iii) - min(t.table_iii) < 0.02,
        ),
    ]


# --- the search for paper-robot -----------------------------------------------------------------
def search_paper_robot(
    samples: int = 48, iterations: int = 60, seed: int = 0, log: Callable[[str], None] = print
) -> tuple[Setting, list[dict[str, float]]]:
    """Minimise the RMS of R_m differences over Tables I-III over :data:`SEARCH_BOUNDS`.

    A seeded uniform random search of ``samples`` points, then Nelder-Mead
    (``scipy.optimize.minimize``, at most ``iterations`` evaluations) from the best of them.
    Returns the best setting and every evaluation (the parameters and the RMS).
    """
    from scipy.optimize import minimize

    lows = np.array([b[0] for b in SEARCH_BOUNDS.values()])
    highs = np.array([b[1] for b in SEARCH_BOUNDS.values()])
    rng = np.random.default_rng(seed)
    history: list[dict[str, float]] = []

    def objective(x: np.ndarray) -> float:
        value = run_tables(setting_from_vector(x)).rms()
        history.append({**dict(zip(SEARCH_BOUNDS, map(float, x), strict=True)), "rms": value})
        log(f"{len(history):4d}  rms {value:.4f}  " + " ".join(f"{v:.3f}" for v in x))
        return value

    points = [lows + (highs - lows) * rng.random(len(lows)) for _ in range(samples)]
    values = [objective(p) for p in points]
    best = points[int(np.argmin(values))]
    result = minimize(
        objective,
        best,
        method="Nelder-Mead",
        bounds=list(zip(lows, highs, strict=True)),
        options={"maxfev": iterations, "xatol": 1e-3, "fatol": 1e-4},
    )
    x = result.x if result.fun <= min(values) else best
    return setting_from_vector(x, "paper-robot"), history
