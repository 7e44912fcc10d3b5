"""Every named filter behind one interface; the ablations do what their names say; the CBF."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents import make_operator
from shared_env import SharedControlEnv
from shared_env.analysis.metrics import fallback_counts
from shared_env.analysis.rollout import run_episode
from shared_env.config import EnvConfig
from shared_env.filters import FILTERS, CBFFilter, FilterStep, RobotState, make_filter
from shared_env.model.allocation import k_s2
from shared_env.model.cbf import (
    FALLBACK_NEAREST,
    FALLBACK_OPERATOR,
    FALLBACK_TURN,
    barrier_terms,
    safe_rate,
)
from shared_env.scenarios import Episode, Obstacle, Scenario

CONFIG = EnvConfig.from_mapping({"guarantees": "ignore", "max_steps": 300})
FILTER_STEP_FIELDS = {f.name for f in dataclasses.fields(FilterStep)}
ONE_OBSTACLE = np.array([[0.0, 0.0, 0.37, 0.9, 1.1]])


def env_for(name: str, **kwargs) -> SharedControlEnv:
    return SharedControlEnv(filter=name, config=CONFIG, **kwargs)


def filter_on(name: str, obstacles: np.ndarray, pose=(-2.0, 0.1, 0.0), config=CONFIG):
    """A directly called filter reset on a map, at a start pose."""
    safety_filter = make_filter(name, config)
    episode = Episode(obstacles, tuple(pose), (5.0, 0.0), (-10.0, 10.0, -10.0, 10.0))
    safety_filter.reset(episode, RobotState(*pose, config.robot.v, 0.0, 0.0), None)
    return safety_filter


def drive(safety_filter, poses, u_h=0.0):
    """Call the filter at each pose (x, y, theta) in turn; returns the last (omega, step)."""
    result = None
    for k, (x, y, theta) in enumerate(poses):
        result = safety_filter(RobotState(x, y, theta, 0.3, 0.0, k * CONFIG.dt), u_h, CONFIG.dt)
    return result


APPROACH = [(-1.6, 0.1, 0.0), (-1.4, 0.1, 0.0), (-1.2, 0.1, 0.0), (-0.8, 0.1, 0.0)]


# --- one interface ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(FILTERS))
def test_every_filter_speaks_the_same_interface(name):
    reference_keys = set(env_for("harmonic").reset(seed=0)[1])
    env = env_for(name)
    trajectory = run_episode(env, make_operator("worst-case"), seed=4)
    assert set(env.state.info(0)) == reference_keys
    assert len(trajectory) > 20
    # the env's per-step diagnostics obey Eq. (2): omega = k_s u_a + (1 - k_s) u_h, except on
    # steps where the step guard replaced the command
    for r in trajectory.records:
        assert 0.0 <= r["k_s"] <= 1.0
        if r["step_guard"]:
            continue
        expected = r["k_s"] * r["u_a"] + (1.0 - r["k_s"]) * r["u_h"]
        assert r["omega_command"] == pytest.approx(expected, abs=1e-9)
    # the same filter called directly on the same poses decides the same
    direct = make_filter(name, env.config)
    episode = Episode(trajectory.obstacles, trajectory.start, trajectory.target, trajectory.bounds)
    x, y, theta = trajectory.start
    direct.reset(episode, RobotState(x, y, theta, env.config.robot.v, 0.0, 0.0), None)
    t = 0.0
    for r in trajectory.records:
        omega, step = direct(RobotState(x, y, theta, env.config.robot.v, 0.0, t), r["u_h"], 0.05)
        assert isinstance(step, FilterStep)
        assert {f.name for f in dataclasses.fields(step)} == FILTER_STEP_FIELDS
        assert omega == pytest.approx(r["omega_command"], abs=1e-12)
        assert step.k_s == pytest.approx(r["k_s"], abs=1e-12)
        assert step.zone == r["zone"]
        assert step.active_obstacle == r["active_obstacle"]
        assert step.feasible == r["feasible"] and step.fallback == r["fallback"]
        x, y, theta, t = r["x"], r["y"], r["theta"], r["t"]


def test_unknown_filter_names_the_value():
    with pytest.raises(ValueError, match="filter='nope'"):
        make_filter("nope")


# --- the ablations ------------------------------------------------------------------------------
def test_no_hysteresis_switches_the_field_off_on_leaving_danger():
    ctrl = CONFIG.controller
    poses = [*APPROACH, (-1.0, 0.1, math.pi)]  # back out into M_h (0.9 < d < 1.1)
    _, paper = drive(filter_on("harmonic", ONE_OBSTACLE), poses)
    _, ablated = drive(filter_on("harmonic-no-hysteresis", ONE_OBSTACLE), poses)
    d = math.hypot(1.0, 0.1)
    assert paper.zone == ablated.zone == "hysteresis"
    assert paper.active_obstacle == 0
    assert paper.k_s == pytest.approx(k_s2(d, 0.9, 1.1, ctrl.gamma, ctrl.eps))
    assert paper.k_s == pytest.approx(math.tanh(ctrl.eps) * math.tanh(ctrl.gamma * (1.1 - d) / 0.2))
    assert ablated.active_obstacle == -1 and ablated.k_s == 0.0


def test_no_robust_drops_exactly_the_robust_term():
    k_a2 = CONFIG.controller.k_a2
    _, probe = drive(filter_on("harmonic", ONE_OBSTACLE), APPROACH)
    sign = math.copysign(1.0, probe.theta_tilde)
    adversarial = CONFIG.U_h * sign
    omega_paper, step = drive(filter_on("harmonic", ONE_OBSTACLE), APPROACH, adversarial)
    omega_ablated, _ = drive(filter_on("harmonic-no-robust", ONE_OBSTACLE), APPROACH, adversarial)
    assert step.adversarial
    assert omega_paper - omega_ablated == pytest.approx(-2.0 * k_a2 * sign)
    cooperative = -adversarial
    omega_paper, _ = drive(filter_on("harmonic", ONE_OBSTACLE), APPROACH, cooperative)
    omega_ablated, _ = drive(filter_on("harmonic-no-robust", ONE_OBSTACLE), APPROACH, cooperative)
    assert omega_paper == pytest.approx(omega_ablated)


def test_fixed_allocation_is_constant_wherever_the_field_is_on():
    for pose in (APPROACH[-1], (-0.5, 0.1, 0.0)):
        _, step = drive(filter_on("harmonic-fixed-allocation", ONE_OBSTACLE), [*APPROACH, pose])
        assert step.zone == "danger" and step.k_s == 0.5
    _, step = drive(
        filter_on("harmonic-fixed-allocation", ONE_OBSTACLE), [*APPROACH, (-1.0, 0.1, math.pi)]
    )
    assert step.zone == "hysteresis" and step.k_s == 0.5
    _, step = drive(filter_on("harmonic-fixed-allocation", ONE_OBSTACLE), APPROACH[:2])
    assert step.zone == "safe" and step.k_s == 0.0


def _field_heading(p, goal, obstacles) -> float:
    """theta_d of Eq. (5) from a sink at the goal and sources at the given obstacles (numpy)."""
    p, goal = np.asarray(p), np.asarray(goal)
    force = (goal - p) / np.sum((goal - p) ** 2)
    for row in obstacles:
        c = row[:2]
        q = row[2] / (row[2] + np.linalg.norm(c - goal))
        force = force + q * (p - c) / np.sum((p - c) ** 2)
    return math.atan2(force[1], force[0])


def test_superposed_field_sums_every_obstacle_and_the_paper_uses_the_active_one():
    obstacles = np.array([[0.0, 0.0, 0.37, 0.9, 1.1], [1.5, 1.2, 0.37, 0.9, 1.1]])
    pose = APPROACH[-1]
    for name, used in (("harmonic-superposed", obstacles), ("harmonic", obstacles[:1])):
        _, step = drive(filter_on(name, obstacles), APPROACH)
        assert step.active_obstacle == 0
        expected = _field_heading(pose[:2], step.goal_point, used)
        assert step.theta_d == pytest.approx(expected, abs=1e-12)


def test_traded_control_gives_full_authority_inside_danger_only():
    omegas = set()
    for u_h in (-2.0, 0.0, 2.0):
        omega, step = drive(filter_on("traded", ONE_OBSTACLE), APPROACH, u_h)
        assert step.zone == "danger" and step.k_s == 1.0
        omegas.add(round(omega, 12))
    assert len(omegas) == 1  # the operator's command does not enter inside M_d
    for pose in ((-1.0, 0.1, math.pi), (-1.5, 0.1, math.pi)):  # M_h after M_d, then M_s
        omega, step = drive(filter_on("traded", ONE_OBSTACLE), [*APPROACH, pose], 1.3)
        assert step.k_s == 0.0 and omega == 1.3


def test_none_passes_the_operator_through():
    omega, step = drive(filter_on("none", ONE_OBSTACLE), APPROACH, 0.7)
    assert omega == 0.7 and step.k_s == 0.0 and step.zone == "danger"


# --- the CBF ------------------------------------------------------------------------------------
def _brute_force(px, py, theta, v, u_h, obstacles, lookahead, gain, margin, bound, grid=200001):
    """The QP by search: the feasible grid point nearest u_h, from the barrier written afresh."""
    omega = np.linspace(-bound, bound, grid)
    e = np.array([math.cos(theta), math.sin(theta)])
    e_perp = np.array([-math.sin(theta), math.cos(theta)])
    point = np.array([px, py]) + lookahead * e
    ok = np.ones_like(omega, dtype=bool)
    for row in obstacles:
        r = point - row[:2]
        h = r @ r - (row[2] + lookahead + margin) ** 2
        h_dot = 2.0 * r @ (v * e) + 2.0 * (r @ (lookahead * e_perp)) * omega
        ok &= h_dot + gain * h >= 0.0
    if not ok.any():
        return None, omega[1] - omega[0]
    candidates = omega[ok]
    return candidates[np.argmin(np.abs(candidates - u_h))], omega[1] - omega[0]


obstacle_rows = st.lists(
    st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(0.1, 0.6)),
    min_size=1,
    max_size=4,
)


@settings(max_examples=150, deadline=None)
@given(
    rows=obstacle_rows,
    theta=st.floats(-math.pi, math.pi),
    u_h=st.floats(-2.0, 2.0),
    bound=st.floats(0.5, 4.0),
    gain=st.floats(0.2, 5.0),
)
def test_cbf_closed_form_equals_brute_force_search(rows, theta, u_h, bound, gain):
    obstacles = np.array([[x, y, r, r + 0.5, r + 0.7] for x, y, r in rows])
    px, py, v, lookahead, margin = 0.0, 0.0, 0.3, 0.2, 0.02
    omega, feasible, fallback, _ = safe_rate(
        px,
        py,
        theta,
        v,
        u_h,
        obstacles,
        len(rows),
        lookahead,
        gain,
        margin,
        bound,
        FALLBACK_NEAREST,
        2.0,
    )
    best, step = _brute_force(px, py, theta, v, u_h, obstacles, lookahead, gain, margin, bound)
    if best is None:
        # infeasible, or a feasible interval narrower than the grid
        if feasible:
            return
        assert fallback
        return
    assert feasible and not fallback
    assert abs(omega - u_h) <= abs(best - u_h) + 1e-12  # closed form is optimal
    assert abs(omega - best) <= step  # and it is the grid's optimum up to one grid step


def test_cbf_barrier_derivative_matches_finite_differences():
    rng = np.random.default_rng(0)
    for _ in range(50):
        px, py, cx, cy = rng.uniform(-2, 2, 4)
        theta, omega = rng.uniform(-math.pi, math.pi), rng.uniform(-3, 3)
        v, r_o, lookahead, margin = 0.3, 0.37, 0.2, 0.02
        h0, a, b = barrier_terms(px, py, theta, v, cx, cy, r_o, lookahead, margin)
        eps = 1e-6
        # advance the unicycle exactly by eps under (v, omega)
        th1 = theta + omega * eps
        if abs(omega) > 1e-12:
            x1 = px + v / omega * (math.sin(th1) - math.sin(theta))
            y1 = py - v / omega * (math.cos(th1) - math.cos(theta))
        else:
            x1, y1 = px + v * eps * math.cos(theta), py + v * eps * math.sin(theta)
        h1, _, _ = barrier_terms(x1, y1, th1, v, cx, cy, r_o, lookahead, margin)
        assert (h1 - h0) / eps == pytest.approx(a + b * omega, abs=1e-5)


def test_cbf_barrier_keeps_the_robot_clear():
    # h >= 0 implies |p - c| >= r_o + margin; the simulated robot never collides.
    for seed in range(3):
        env = SharedControlEnv(scenario="random", filter="cbf", config=CONFIG)
        trajectory = run_episode(env, make_operator("worst-case"), seed=seed)
        assert not trajectory.last_info["collision"]
        assert min(r["step_clearance"] for r in trajectory.records) > 0.0


GAP = (
    Obstacle(0.6, 0.45, r_o=0.3, r_d=0.5, r_h=0.6),
    Obstacle(0.6, -0.45, r_o=0.3, r_d=0.5, r_h=0.6),
)


def _gap_rate(fallback: int, u_h: float = 0.5):
    obstacles = np.array([ob.as_row() for ob in GAP])
    return safe_rate(0.0, 0.0, 0.0, 0.3, u_h, obstacles, 2, 0.2, 1.0, 0.02, 4.0, fallback, 2.0)


def test_cbf_reports_infeasibility_and_applies_the_chosen_fallback():
    # Heading into a gap narrower than the barrier: one obstacle asks omega <= -0.82, the
    # other omega >= 0.82 (hand-computed from the barrier terms).
    omega, feasible, fallback, _ = _gap_rate(FALLBACK_OPERATOR, 0.5)
    assert (omega, feasible, fallback) == (0.5, False, True)
    omega, feasible, fallback, _ = _gap_rate(FALLBACK_TURN)
    assert not feasible and fallback and abs(omega) == 2.0
    omega, feasible, fallback, critical = _gap_rate(FALLBACK_NEAREST)
    assert not feasible and fallback
    h, a, b = barrier_terms(0.0, 0.0, 0.0, 0.3, *GAP[critical].as_row()[:3], 0.2, 0.02)
    assert a + b * omega + 1.0 * h >= -1e-12  # the most critical obstacle's condition holds


@pytest.mark.parametrize("rule", ["nearest", "operator", "turn"])
def test_cbf_fallback_is_counted_in_the_env(rule):
    scenario = Scenario("gap", obstacles=GAP, bounds=(-2, 4, -2, 2), start=(0, 0, 0), target=(3, 0))
    safety_filter = CBFFilter(CONFIG, fallback=rule)
    env = SharedControlEnv(scenario=scenario, filter=safety_filter, config=CONFIG)
    trajectory = run_episode(env, make_operator("idle"), seed=0, max_steps=5)
    first = trajectory.records[0]
    assert first["fallback"] and not first["feasible"]
    assert fallback_counts(trajectory)["fallback_steps"] >= 1
    if rule == "operator":
        assert first["omega_command"] == 0.0


@pytest.mark.parametrize(
    ("field", "value"),
    [("lookahead", 0.0), ("gain", -1.0), ("margin", -0.1), ("rate_limit", math.inf)],
)
def test_cbf_rejects_bad_settings(field, value):
    with pytest.raises(ValueError, match=field):
        CBFFilter(CONFIG, **{field: value})
    with pytest.raises(ValueError, match="fallback"):
        CBFFilter(CONFIG, fallback="brake")
