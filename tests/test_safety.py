"""The singular-line offset and the discrete-time step guard (docs/guarantees.md), with the
counterexamples that show each check can fail without them."""

from __future__ import annotations

import math
import warnings

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import shared_env
from agents import make_operator
from shared_env import Obstacle, Scenario
from shared_env.analysis.rollout import run_episode
from shared_env.config import EnvConfig
from shared_env.model.dynamics import arc_step
from shared_env.model.guard import guard_rate, holding_rate, recoverable
from shared_env.model.theory import check_guarantees, minimum_k_a1

ONE = Scenario(
    "one",
    obstacles=(Obstacle(0.0, 0.0, 0.37, 0.9, 1.1),),
    bounds=(-5.0, 5.0, -5.0, 5.0),
    start=(3.0, 0.0, math.pi),
    target=(-4.5, 4.5),
)
K_A1_CORRECTED = 1.1 * minimum_k_a1(0.3, 0.37, 0.9, 0.5, 0.1)


def make_env(filter_name="harmonic-no-guard", **config):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return shared_env.SharedControlEnv(scenario=ONE, filter=filter_name, config=config)


def constant_after_entry(env, phi, c, start=None):
    """Aim at the centre from 2 m, drive straight until M_d, then hold the deflection c until
    the robot is back in M_s; returns the least clearance along the step arcs."""
    start = start or (2.0 * math.cos(phi), 2.0 * math.sin(phi), phi + math.pi)
    _, info = env.reset(seed=0, options={"start": start})
    least = math.inf
    entered = False
    for _ in range(400):
        entered = entered or info["zone"] == "danger"
        _, _, terminated, truncated, info = env.step(np.array([c if entered else 0.0]))
        least = min(least, info["step_clearance"])
        if terminated or truncated or (entered and info["zone"] == "safe"):
            break
    return least


def test_the_constant_deflection_that_rode_the_singular_line_no_longer_collides():
    """The reproduction: paper-room, aimed at (2.7, 1.5) from (4.2, 1.5), -0.605 held inside
    M_d, k_a1 at 1.1x the corrected Eq. (28). It collided (-9.1 mm) with the former fixed turn."""
    for filter_name in ("harmonic", "harmonic-no-guard"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = shared_env.SharedControlEnv(
                scenario="paper-room",
                filter=filter_name,
                config={"k_a1": 15.659297835569213, "guarantees": "ignore"},
            )
        _, info = env.reset(seed=0, options={"start": (4.2, 1.5, math.pi)})
        least = math.inf
        while True:
            a = -0.605 if info["zone"] == "danger" else 0.0
            _, _, terminated, truncated, info = env.step(np.array([a]))
            least = min(least, info["step_clearance"])
            if terminated or truncated:
                break
        assert not info["collision"] and least > 0.0, filter_name


def test_no_constant_deflection_after_entry_defeats_the_offset():
    """The whole family: 8 approach directions x 21 deflections, at the default gains and at
    the corrected Eq. (28), without the step guard (the offset alone)."""
    for config in ({}, {"k_a1": K_A1_CORRECTED}):
        env = make_env(**config)
        worst = min(
            constant_after_entry(env, phi, c)
            for phi in np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False)
            for c in np.linspace(-1.0, 1.0, 21)
        )
        assert worst > 0.0, config


def test_without_the_offset_the_singular_line_is_a_hole():
    """The check can fail: with singular_offset = 0 the head-on approach collides."""
    env = make_env(singular_offset=0.0)
    worst = min(
        constant_after_entry(env, phi, c) for phi in (0.0, 1.0) for c in np.linspace(-0.2, 0.2, 5)
    )
    assert worst < 0.0


def test_the_step_guard_keeps_every_arc_clear_at_large_dt():
    """At dt = 1 s the worst-case adversary beats the continuous-time design (no guard) and
    never the guarded filter."""
    outcomes = {}
    for filter_name in ("harmonic-no-guard", "harmonic"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = shared_env.SharedControlEnv(
                scenario="paper-room", filter=filter_name, config={"dt": 1.0, "max_steps": 40}
            )
        least = [
            run_episode(env, make_operator("worst-case"), seed=seed).column("step_clearance").min()
            for seed in range(32)
        ]
        outcomes[filter_name] = min(least)
    assert outcomes["harmonic-no-guard"] < 0.0
    assert outcomes["harmonic"] >= 0.0


def _dense_arc_clearance(x, y, theta, v, omega, dt, obstacles, samples=400):
    """Independent check: the arc sampled at many points (not the closed form)."""
    best = math.inf
    for s in np.linspace(0.0, dt, samples):
        px, py, _ = arc_step(x, y, theta, v, omega, s)
        for cx, cy, r_o, _, _ in obstacles:
            best = min(best, math.hypot(px - cx, py - cy) - r_o)
    return best


@settings(max_examples=150)
@given(
    st.floats(-math.pi, math.pi),
    st.floats(0.0, 0.6),
    st.floats(-math.pi, math.pi),
    st.floats(-20.0, 20.0),
    st.sampled_from([0.05, 0.2, 1.0]),
    st.sampled_from([math.inf, 1.5]),
)
def test_the_guard_picks_an_admissible_rate_from_a_recoverable_pose(
    bearing, clearance, heading_offset, omega, dt, omega_max
):
    obstacles = np.array([[0.0, 0.0, 0.37, 0.9, 1.1], [1.6, 0.3, 0.3, 0.8, 1.0]])
    x = (0.37 + clearance) * math.cos(bearing)
    y = (0.37 + clearance) * math.sin(bearing)
    theta = bearing + math.pi + heading_offset
    v = 0.3
    radius = v / holding_rate(omega_max, dt)
    if not recoverable(x, y, theta, radius, obstacles, 2):
        return
    rate, _ = guard_rate(x, y, theta, v, omega, dt, omega_max, obstacles, 2)
    assert abs(rate) <= min(omega_max, 2 * math.pi / dt) + 1e-12
    assert _dense_arc_clearance(x, y, theta, v, rate, dt, obstacles) >= -1e-9
    ex, ey, etheta = arc_step(x, y, theta, v, rate, dt)
    assert recoverable(ex, ey, etheta, radius, obstacles, 2)


def test_the_guard_leaves_an_admissible_command_unchanged():
    obstacles = np.array([[0.0, 0.0, 0.37, 0.9, 1.1]])
    rate, replaced = guard_rate(2.0, 0.0, 0.0, 0.3, 0.7, 0.05, math.inf, obstacles, 1)
    assert rate == 0.7 and not replaced


def test_the_report_names_what_voids_the_discrete_time_guarantee():
    base = EnvConfig()
    assert check_guarantees(base, [(0.37, 0.9)], [0.73]).discrete_time
    for overrides, phrase in (
        ({"controller.step_guard": False}, "step guard is off"),
        ({"robot.position_noise": 0.01}, "position_noise"),
        ({"robot.actuator_tau": 0.1}, "actuator_tau"),
        ({"robot.omega_max": 0.3}, "turning circle"),
    ):
        report = check_guarantees(base.replace(overrides), [(0.37, 0.9)], [0.73])
        assert not report.discrete_time and not report.holds
        assert any(phrase in p for p in report.problems()), overrides
    assert not check_guarantees(base.replace({"controller.singular_offset": 0.0})).singular_line


def test_an_arc_that_bulges_past_a_wall_and_returns_is_out_of_bounds():
    """At dt = 1 s a tight turn near the top wall leaves the workspace within the step and ends
    inside it again: flagged along the arc, not only at the end point."""
    box = Scenario(
        "box",
        obstacles=(Obstacle(-2.0, -2.0, 0.3, 0.6, 0.8),),
        bounds=(-3.0, 3.0, -3.0, 3.0),
        start=(0.0, 2.95, 0.0),
        target=(2.5, -2.5),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = shared_env.SharedControlEnv(
            scenario=box, filter="none", config={"dt": 1.0, "U_h": 6.0}
        )
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(np.array([5.5 / 6.0]))
    x, y, _ = info["pose"]
    assert -3.0 < x < 3.0 and -3.0 < y < 3.0  # the end point is inside
    assert info["out_of_bounds"] and terminated


def test_a_non_finite_state_ends_the_episode_with_a_flag():
    env = make_env()
    env.reset(seed=0)
    env.state.fstate[0, 0] = math.nan  # a corrupted pose (S.X)
    _, _, terminated, _, info = env.step(np.array([0.0]))
    assert info["invalid_state"] and terminated
