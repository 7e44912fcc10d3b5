"""The paper's experiments (Sec. 4): the trends of Table I and the overlap cases of Fig. 16."""

from __future__ import annotations

import math
import warnings

import pytest

from agents import GoalSeeking, Idle, WorstCaseAdversary
from shared_env import SharedControlEnv, make_scenario
from shared_env.analysis.metrics import episode_summary
from shared_env.analysis.rollout import run_episode


def r_m(start: str, **overrides) -> float:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = SharedControlEnv(
            scenario=make_scenario("paper-single", start=start), config=overrides
        )
    summary = episode_summary(run_episode(env, Idle(), seed=0), env.config.dt)
    assert not summary["collision"]
    return summary["R_m"]


def test_table_1_r_m_grows_with_the_offset_from_the_singular_line():
    for beta in (0.01, 1.0):
        z1, z2, z3 = (r_m(z, beta=beta) for z in ("Z1", "Z2", "Z3"))
        assert z1 < z2 < z3


def test_table_1_r_m_grows_with_beta_off_the_singular_line():
    for start in ("Z2", "Z3"):
        assert r_m(start, beta=0.01) < r_m(start, beta=0.1) < r_m(start, beta=1.0)


def test_on_the_singular_line_the_offset_is_what_avoids_the_saddle():
    """From Z1 the field leads straight into the saddle on the boundary (Sec. 3.2): without the
    singular-line offset (and the step guard) the robot collides; with the offset it passes
    closest of the three starts."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = SharedControlEnv(
            scenario=make_scenario("paper-single", start="Z1"),
            config={"singular_offset": 0, "step_guard": False},
        )
    assert episode_summary(run_episode(env, Idle(), seed=0), env.config.dt)["collision"]
    with_perturbation = r_m("Z1")
    assert 0.37 < with_perturbation < 0.47
    assert with_perturbation < r_m("Z2")


def test_gamma_hardly_matters():
    values = [r_m("Z2", gamma=g) for g in (0.01, 0.1, 1.0)]
    assert max(values) - min(values) < 0.02


@pytest.mark.parametrize(
    "scenario", ["overlap-hysteresis", "overlap-hysteresis-danger", "overlap-danger"]
)
@pytest.mark.parametrize("operator", [Idle, GoalSeeking, WorstCaseAdversary])
def test_overlap_scenarios_have_no_collision(scenario, operator):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = SharedControlEnv(scenario=scenario)
    summary = episode_summary(run_episode(env, operator(), seed=0), env.config.dt)
    assert not summary["collision"]
    assert summary["min_clearance"] > 0.0


def test_the_robot_never_reaches_the_sink_while_the_field_is_on():
    """With the goal point kept outside M_h the commanded rate stays bounded (Sec. 3.3, Eq. 8).

    On the M_h boundary the goal is where a field-tracking robot leaves M_h: it would arrive at
    the sink with the field still on, where theta_d_dot ~ v/|p - g| (seed 0 reached 2000 rad/s).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = SharedControlEnv(scenario="paper-room")
    for seed in range(5):
        trajectory = run_episode(env, WorstCaseAdversary(), seed=seed)
        assert max(abs(w) for w in trajectory.column("omega")) < 20.0


def test_table_1_r_m_grows_with_beta_on_the_singular_line():
    """From Z1 (on the singular line) the default model keeps the paper's beta trend."""
    assert r_m("Z1", beta=0.01) < r_m("Z1", beta=0.1) < r_m("Z1", beta=1.0)


def _overlap_run(name: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = SharedControlEnv(scenario=name)
    trajectory = run_episode(env, Idle(), seed=0)
    assert not episode_summary(trajectory, env.config.dt)["collision"]
    return trajectory


def _distances(trajectory, x, y):
    return [math.hypot(x - ob[0], y - ob[1]) for ob in trajectory.obstacles]


def test_overlap_hysteresis_crosses_both_hysteresis_sets_with_a_field_on():
    """Fig. 5b / 16a: the field of one obstacle is on while the robot is in both M_h; it then
    enters the other's M_d and the field switches there."""
    trajectory = _overlap_run("overlap-hysteresis")
    events = trajectory.goal_events
    assert [e["obstacle"] for e in events] == [0, 1]
    assert trajectory.column("goal_switched").sum() == 2
    obstacles = trajectory.obstacles
    in_both_with_field = 0
    for record in trajectory.records:
        d = _distances(trajectory, record["x"], record["y"])
        in_h = [ob[3] < dj <= ob[4] for ob, dj in zip(obstacles, d, strict=True)]
        if all(in_h) and record["active_obstacle"] == 0:
            in_both_with_field += 1
    assert in_both_with_field > 0
    entry = events[1]
    d = _distances(trajectory, entry["entry_x"], entry["entry_y"])
    assert d[1] <= obstacles[1][3] + 0.01 and d[0] > obstacles[0][3]


def test_overlap_hysteresis_danger_switches_on_inside_the_other_hysteresis_set():
    """Fig. 5c / 16b: the robot enters one obstacle's M_d while inside the other's M_h."""
    trajectory = _overlap_run("overlap-hysteresis-danger")
    assert trajectory.goal_events
    assert (trajectory.column("active_obstacle") >= 0).any()
    entry = trajectory.goal_events[0]
    j = entry["obstacle"]
    other = trajectory.obstacles[1 - j]
    d = _distances(trajectory, entry["entry_x"], entry["entry_y"])
    assert d[j] <= trajectory.obstacles[j][3] + 0.01
    assert other[3] < d[1 - j] <= other[4]
