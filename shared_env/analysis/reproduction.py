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
from shared_env.scenarios import PAPER_R_D, PAPER_R_H, Scenario, make_scenario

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
        step_guard: the discrete-time step guard (controller.step_guard; not in the paper).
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
    step_guard: bool = True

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
            "controller": {
                "singular_offset": self.singular_offset,
                "step_guard": self.step_guard,
            },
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

#: The ``paper-robot`` choice: the best point of ``search_paper_robot()`` (``python
#: scripts/reproduce_paper.py --search``; every evaluation is in
#: docs/reproduction/paper_robot_search.csv) to 6 digits (rounding further changes the noise
#: realisation and with it the RMS); its robot part is ``ROBOT_PROFILES["paper-robot"]``.
PAPER_ROBOT_SETTING = Setting(
    "paper-robot",
    r_d=1.24965,
    r_h=1.40129,
    dt=0.0847769,
    singular_offset=0.569266,
    step_guard=False,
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
    "step_guard": (0.0, 1.0),  # on above 0.5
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
        step_guard=v["step_guard"] > 0.5,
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
    return Tables(setting, table_i, gamma, table_ii, table_ii_collision, table_iii, trajectories)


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
        (
            "gamma hardly matters (spread of R_m over gamma < 0.02 m)",
            max(t.gamma) - min(t.gamma) < 0.02,
        ),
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


def write_search(history: list[dict[str, float]], folder: str | Path) -> Path:
    """Every evaluation of :func:`search_paper_robot` as CSV in ``folder``."""
    from shared_env.analysis.io import write_csv

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return write_csv(folder / "paper_robot_search.csv", history)


# --- figures -------------------------------------------------------------------------------
#: The three trials of Figs. 7-10 in the paper's room: (start, target, key presses). The paper
#: gives no trial's keys; these press the keys the paper describes: in trial 1 a long
#: counter-clockwise press that turns the robot back toward obstacle 3 after it leaves M_h, in
#: trial 2 a clockwise press against the field inside M_d of obstacle 3, in trial 3 a pass
#: near the singular line of obstacle 1.
TRIALS: dict[str, tuple[tuple[float, float, float], tuple[float, float], tuple[Any, ...]]] = {
    "trial1": ((0.5, 1.3, 0.0), (5.0, 0.5), ((4.0, 16.0, "left"),)),
    "trial2": ((5.0, 0.5, 2.5), (0.5, 2.5), ((3.0, 4.0, "left"), (6.0, 11.0, "right"))),
    "trial3": ((0.4, 3.98, 0.0), (5.0, 5.0), ((9.0, 10.0, "left"),)),
}
#: Overlap cases of Fig. 16 (scenario names).
OVERLAPS = {"a": "overlap-hysteresis", "b": "overlap-hysteresis-danger", "c": "overlap-danger"}
FIGURE_DPI = 72


def run_trial(name: str) -> Trajectory:
    """One trial of Figs. 7-10 (default model, :data:`TRIALS`)."""
    from agents import KeyboardRamp

    start, target, presses = TRIALS[name]
    scenario = replace(make_scenario("paper-room"), start=start, target=target)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = SharedControlEnv(scenario=scenario, config={"max_steps": 800})
    try:
        return run_episode(env, KeyboardRamp(schedule=presses, dt=0.05), seed=SEED)
    finally:
        env.close()


def run_overlap(name: str) -> Trajectory:
    """The overlap scenario ``name`` (Fig. 16) with the idle operator, default model."""
    from agents import Idle

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = SharedControlEnv(scenario=name)
    try:
        return run_episode(env, Idle(), seed=SEED)
    finally:
        env.close()


def _save(fig: Any, folder: Path, stem: str) -> str:
    from shared_env.viz.figures import save_figure

    save_figure(fig, folder / stem, formats=("png",), dpi=FIGURE_DPI)
    return f"{folder.name}/{stem}.png"


def write_figures(tables: Tables, folder: Path) -> list[tuple[str, str, list[str]]]:
    """Every figure of Sec. 4 as PNG in ``folder``; (paper figure, what it shows, files)."""
    from shared_env.viz.figures import theta_tilde_figure, trajectory_figure

    folder.mkdir(parents=True, exist_ok=True)
    out: list[tuple[str, str, list[str]]] = []
    trials = {name: run_trial(name) for name in TRIALS}
    for k, name in enumerate(TRIALS):
        fig = trajectory_figure(trials[name], 2.0, title=f"Trial {k + 1} (Fig. {7 + k})")
        out.append(
            (
                f"Fig. {7 + k}",
                f"trial {k + 1}, keyboard input",
                [_save(fig, folder, f"fig{7 + k}_{name}")],
            )
        )
    files = [
        _save(
            trajectory_figure(
                trials[n], 2.0, arrows=False, goal_points=True, title=f"{n}: goal points"
            ),
            folder,
            f"fig10_{n}_goal_points",
        )
        for n in TRIALS
    ]
    out.append(("Fig. 10", "goal points (cyan) and entries into M_d (purple)", files))
    trs = tables.trajectories
    files = []
    for start in PAPER_TABLE_I:
        for beta in TABLE_I_BETAS:
            title = f"{start}, beta = {beta:g}"
            fig = trajectory_figure(trs[f"I_{start}_beta{beta:g}"], 2.0, title=title)
            files.append(_save(fig, folder, f"fig11_{start}_beta{beta:g}"))
    out.append(("Fig. 11", "Table I runs, idle operator", files))
    files = [
        _save(
            theta_tilde_figure(trs[f"I_Z3_beta{beta:g}"], title=f"Z3, beta = {beta:g}"),
            folder,
            f"fig12_Z3_beta{beta:g}",
        )
        for beta in TABLE_I_BETAS
    ]
    out.append(("Fig. 12", "theta_tilde inside M_d from Z3", files))
    files = [
        _save(
            trajectory_figure(trs[f"gamma_{g:g}"], 2.0, title=f"Z2, gamma = {g:g}"),
            folder,
            f"fig13_gamma{g:g}",
        )
        for g in GAMMAS
        if g != 1.0
    ]
    out.append(("Fig. 13", "Z2, beta = 1, gamma 0.01 and 0.1", files))
    files = [
        _save(
            trajectory_figure(trs[f"II_k_a1_{k:g}"], 2.0, title=f"k_a1 = {k:g}"),
            folder,
            f"fig14_k_a1_{k:g}",
        )
        for k in TABLE_II_K_A1
    ]
    out.append(("Fig. 14", "Table II runs, left key held from the entry into M_d", files))
    files = [
        _save(
            trajectory_figure(trs[f"III_k_a2_{k:g}"], 2.0, title=f"k_a2 = {k:g}"),
            folder,
            f"fig15_k_a2_{k:g}",
        )
        for k in TABLE_III_K_A2
    ]
    out.append(("Fig. 15", "Table III runs, left key held from the entry into M_d", files))
    files = []
    for case, name in OVERLAPS.items():
        fig = trajectory_figure(
            run_overlap(name), 2.0, arrows=False, goal_points=True, title=f"Fig. 16{case}: {name}"
        )
        files.append(_save(fig, folder, f"fig16{case}_{name}"))
    out.append(("Fig. 16", "the overlap cases, idle operator", files))
    return out


# --- the report ----------------------------------------------------------------------------
def _row(cells: Sequence[Any]) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _num(value: float) -> str:
    return f"{value:.4f}"


def _diff(value: float) -> str:
    return f"{value:+.4f}"


def _yes(flag: bool) -> str:
    return "yes" if flag else "no"


def _rms_line(what: str, default: Tables, robot: Tables, part: str) -> str:
    return (
        f"RMS difference over {what}: default {_num(default.rms(part))} m, "
        f"paper-robot {_num(robot.rms(part))} m."
    )


def evidence_variants() -> list[Setting]:
    """The settings of the evidence table: each changes one thing of the two choices."""
    p = PAPER_ROBOT_SETTING
    d = DEFAULT_SETTING
    return [
        replace(d, name="default without the step guard", step_guard=False),
        replace(d, name="default with the paper-robot r_d, r_h", r_d=p.r_d, r_h=p.r_h),
        replace(p, name="paper-robot without the rate limit", omega_max=math.inf),
        replace(p, name="paper-robot without the actuator lag", actuator_tau=0.0),
        replace(p, name="paper-robot without heading noise", heading_noise=0.0),
        replace(p, name="paper-robot with the step guard flipped", step_guard=not p.step_guard),
    ]


def report_text(
    default: Tables,
    robot: Tables,
    evidence: list[Tables],
    figures: list[tuple[str, str, list[str]]],
) -> str:
    """The Markdown of docs/reproduction.md."""
    lines: list[str] = []
    add = lines.append
    add("# Reproducing Sec. 4 of the paper")
    add("")
    add("Generated by `python scripts/reproduce_paper.py`; do not edit by hand (a test checks")
    add("that this file equals the script's output). R_m is Eq. (29), the least distance from")
    add("the robot to the obstacle centre over the exact arc of every step (m); every episode is")
    add(f"seeded ({SEED}). 'default' is the environment's default model (the paper's ideal")
    add("unicycle); 'paper-robot' is the choice of the parameters the paper leaves unstated that")
    add("comes closest to its tables (the search below).")
    add("")
    add("| setting | values |")
    add("|---|---|")
    for t in (default, robot):
        add(_row([t.setting.name, t.setting.describe()]))
    add("")
    add("Every run uses `terminate_on_collision=False` (a contact does not end the episode, so")
    add('R_m below r_o = 0.37 m is measured) and `guarantees="ignore"` (Table II\'s k_a2 = 1 =')
    add("U_h/2 is on the boundary of Eq. 23). Table I and the gamma sweep use the idle operator:")
    add("the paper states no key press for them. Tables II and III hold the left arrow key with")
    add("the paper's ramping keyboard (`keyboard-ramp`, 4 rad/s^2 up to U_h = 2 rad/s) from the")
    add(f"step the robot first enters M_d, starting from {ADVERSARIAL_START} (the paper's robot")
    add('entered M_d "from the left" and the left key turns it toward the obstacle), for')
    add(f"{ADVERSARIAL_DURATION:g} s.")
    add("")
    # Table I
    add("## Table I: R_m by start and beta (gamma = 1, k_a2 = 1)")
    add("")
    add(_row(["start", "beta", "paper", "default", "difference", "paper-robot", "difference"]))
    add("|---|---|---|---|---|---|---|")
    for z, paper_row in PAPER_TABLE_I.items():
        for k, beta in enumerate(TABLE_I_BETAS):
            a, b = default.table_i[z][k], robot.table_i[z][k]
            add(
                _row(
                    [
                        z,
                        f"{beta:g}",
                        _num(paper_row[k]),
                        _num(a),
                        _diff(a - paper_row[k]),
                        _num(b),
                        _diff(b - paper_row[k]),
                    ]
                )
            )
    add("")
    add(_rms_line("Table I", default, robot, "I"))
    add("")
    add("### gamma from Z2 (beta = 1; Figs. 13 and 11f)")
    add("")
    add(_row(["gamma", "paper", "default", "difference", "paper-robot", "difference"]))
    add("|---|---|---|---|---|---|")
    for k, g in enumerate(GAMMAS):
        a, b = default.gamma[k], robot.gamma[k]
        add(
            _row(
                [
                    f"{g:g}",
                    _num(PAPER_GAMMA[k]),
                    _num(a),
                    _diff(a - PAPER_GAMMA[k]),
                    _num(b),
                    _diff(b - PAPER_GAMMA[k]),
                ]
            )
        )
    add("")
    # Table II
    add(
        "## Table II: R_m by k_a1 under the persistent adversarial key (beta = gamma = 1, k_a2 = 1)"
    )
    add("")
    add(
        _row(
            [
                "k_a1",
                "paper",
                "default",
                "difference",
                "contact",
                "paper-robot",
                "difference",
                "contact",
            ]
        )
    )
    add("|---|---|---|---|---|---|---|---|")
    for k, gain in enumerate(TABLE_II_K_A1):
        p = PAPER_TABLE_II[k]
        a, b = default.table_ii[k], robot.table_ii[k]
        add(
            _row(
                [
                    f"{gain:g}",
                    _num(p),
                    _num(a),
                    _diff(a - p),
                    _yes(default.table_ii_collision[k]),
                    _num(b),
                    _diff(b - p),
                    _yes(robot.table_ii_collision[k]),
                ]
            )
        )
    add("")
    add(_rms_line("Table II", default, robot, "II"))
    add("")
    # Table III
    add("## Table III: R_m by k_a2 under the persistent adversarial key")
    add("")
    add("beta = gamma = 1, k_a1 = 0.7.")
    add("")
    add(_row(["k_a2", "paper", "default", "difference", "paper-robot", "difference"]))
    add("|---|---|---|---|---|---|")
    for k, gain in enumerate(TABLE_III_K_A2):
        p = PAPER_TABLE_III[k]
        a, b = default.table_iii[k], robot.table_iii[k]
        add(_row([f"{gain:g}", _num(p), _num(a), _diff(a - p), _num(b), _diff(b - p)]))
    add("")
    add(_rms_line("Table III", default, robot, "III"))
    add(_rms_line("Tables I-III", default, robot, "all"))
    add("")
    # trends
    add("## The trends the paper states")
    add("")
    add(_row(["trend (Sec. 4.2)", "paper", "default", "paper-robot"]))
    add("|---|---|---|---|")
    for (name, a), (_, b) in zip(trends(default), trends(robot), strict=True):
        add(_row([name, "yes", _yes(a), _yes(b)]))
    add("")
    # evidence
    add("## Why our numbers differ: one change at a time")
    add("")
    add(
        _row(
            [
                "setting",
                "RMS I",
                "RMS II",
                "RMS III",
                "RMS all",
                "rise of R_m, beta 0.01 to 1 (Z1, Z2, Z3)",
                "Table II contacts",
                "Table III spread",
                "trends held",
            ]
        )
    )
    add("|---|---|---|---|---|---|---|---|---|")
    paper_rise = ", ".join(f"{v[2] - v[0]:.3f}" for v in PAPER_TABLE_I.values())
    paper_spread = max(PAPER_TABLE_III) - min(PAPER_TABLE_III)
    add(_row(["the paper", "", "", "", "", paper_rise, 2, f"{paper_spread:.3f}", "10 of 10"]))
    for t in [default, robot, *evidence]:
        held = sum(flag for _, flag in trends(t))
        rise = ", ".join(f"{v[2] - v[0]:.3f}" for v in t.table_i.values())
        spread = max(t.table_iii) - min(t.table_iii)
        add(
            _row(
                [
                    t.setting.name,
                    _num(t.rms("I")),
                    _num(t.rms("II")),
                    _num(t.rms("III")),
                    _num(t.rms()),
                    rise,
                    sum(t.table_ii_collision),
                    f"{spread:.3f}",
                    f"{held} of {len(trends(t))}",
                ]
            )
        )
    add("")
    add(EXPLANATION)
    add("")
    # search
    add("## The search for paper-robot")
    add("")
    add(SEARCH_TEXT)
    add("")
    add("Residuals of paper-robot (ours - paper, m):")
    add("")
    r = robot.residuals()
    labels = [f"I {z} beta {b:g}" for z in PAPER_TABLE_I for b in TABLE_I_BETAS]
    labels += [f"II k_a1 {k:g}" for k in TABLE_II_K_A1] + [
        f"III k_a2 {k:g}" for k in TABLE_III_K_A2
    ]
    add(_row(["row", "residual"]))
    add("|---|---|")
    for label, value in zip(labels, r, strict=True):
        add(_row([label, _diff(float(value))]))
    add("")
    # figures
    add("## Figures (default model)")
    add("")
    add(_row(["paper", "what", "ours"]))
    add("|---|---|---|")
    for number, what, files in figures:
        links = " ".join(f"[{Path(f).stem}]({f})" for f in files)
        add(_row([number, what, links]))
    add("")
    for number, _, files in figures:
        add(f"### {number}")
        add("")
        add(" ".join(f"![{Path(f).stem}]({f})" for f in files))
        add("")
    return "\n".join(lines)


EXPLANATION = """\
Each row after the paper's and the two choices changes one thing; the reasons below are read
off these rows.

* **Table I, beta.** Every setting keeps the paper's order (R_m grows with beta and with the
  offset from the singular line), but the rise from beta = 0.01 to 1 is a few centimetres
  where the paper's is 0.22-0.35 m (the "rise" column). None of the unstated parameters
  widens it: not r_d and r_h, not the rate limit, lag or noise, not the step guard (its
  rows), nor the combination the search found (paper-robot's row). These runs use the idle
  operator (the paper states no key press), so Eq. (2) gives omega = k_s u_a and beta acts
  only through k_s scaling u_a; what the paper's operator did in these trials is not given,
  and an input during the approach is the one input this reproduction cannot recover.
* **Table I, Z1.** On the singular line the singular-line offset (default 0.5 rad) turns the
  robot off the line. With the default model and with paper-robot R_m from Z1 grows with beta
  (a test checks the default model), so the offset no longer reverses the paper's trend; with
  the paper-robot r_d, r_h alone it does (-0.005 m in the rise column): the Z1 trend is a few
  millimetres either way, where the paper's is 0.35 m.
* **gamma.** gamma changes no digit in any setting: with the idle operator u_h = 0, and k_s2
  (Eq. 16) only weighs u_h.
* **Table II.** No setting reproduces the paper's contacts at k_a1 = 0.3 and 0.5 (the
  "contacts" column; the runs keep stepping after contact, so a contact would show as R_m
  below r_o): the held key loses to the field for every k_a1. Neither a rate limit, an
  actuator lag, heading noise, a larger r_d nor the step guard changes that (removing the
  guard from the default model changes no number). The actuator lag is what brings
  paper-robot's Table II closer (without it the Table II RMS rises from 0.167 to 0.255 m), by
  lowering R_m at the large gains, not by producing contacts. The real robot's delays between
  the key and the wheels (the ROS link of Sec. 4.1) are modelled here only as that lag.
* **Table III.** Flat in k_a2 with the default model within 0.06 m (the "spread" column), but
  0.06-0.12 m higher than the paper. paper-robot is closer on average but not flat (spread
  0.21 m); without its actuator lag the spread falls to 0.04 m: the lag that brings Table II
  closer is what breaks Table III's flatness."""

SEARCH_TEXT = """\
`search_paper_robot()` (`python scripts/reproduce_paper.py --search`) minimises the RMS of
the 23 R_m differences of Tables I-III over r_d in [0.85, 1.3] m, r_h - r_d in [0.05, 0.5] m,
the robot radius in [0, 0.2] m, 1/omega_max in [0, 1] s/rad (0: no rate limit), the actuator
lag in [0, 0.4] s, heading noise in [0, 0.1] rad, dt in [0.02, 0.1] s, the singular-line offset
in [0.02, 1] rad and the step guard (on or off): 24 seeded uniform random points, then
Nelder-Mead (scipy) from the best for 30 evaluations. Every evaluation is in
[paper_robot_search.csv](reproduction/paper_robot_search.csv). paper-robot is its best point;
its robot part is `ROBOT_PROFILES["paper-robot"]` (`config={"robot": "paper-robot"}`), the rest
(r_d, r_h, dt, the singular-line offset, the step guard) is
`shared_env.analysis.reproduction.PAPER_ROBOT_SETTING`. The objective is noisy (heading noise
is seeded, so a small change of dt draws other noise at other places): nearby points of the
search differ by 0.02-0.04 m of RMS, which is as large as paper-robot's gain over the default
model. The defaults stay the paper's ideal model."""


def write_report(out: str | Path) -> Path:
    """Run everything and write ``out/reproduction.md`` and ``out/reproduction/*.png``."""
    from shared_env.analysis.io import atomic_write_bytes

    out = Path(out)
    default = run_tables(DEFAULT_SETTING, keep=True)
    robot = run_tables(PAPER_ROBOT_SETTING)
    evidence = [run_tables(s) for s in evidence_variants()]
    figures = write_figures(default, out / "reproduction")
    text = report_text(default, robot, evidence, figures)
    return atomic_write_bytes(out / "reproduction.md", text.encode())
