"""The paper's experiments (Sec. 4): the trends of Table I and the overlap cases of Fig. 16."""

from __future__ import annotations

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
