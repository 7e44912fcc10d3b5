"""The paper's guarantees as properties over random entries and operators, and where they end.

Lemma 1 / Property 3 (finite-time tracking), Theorem 1 with Properties 1 and 2 (no collision
without help and against adversarial input) hold for a point robot with unbounded omega when
k_a2 > U_h/2 (Eq. 23) and k_a1 meets the corrected Eq. (28). Each run enters the danger set of one
obstacle with |theta_tilde_0| <= pi/2 and is checked along the exact arcs of every step. The last
tests show that the check can fail: without the filter, or with a rate limit, the adversary wins.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from agents import Idle, WorstCaseAdversary
from agents.base import BaseOperator
from shared_env import Obstacle, Scenario, SharedControlEnv
from shared_env.model.theory import check_guarantees, convergence_time_bound, minimum_k_a1

R_O, R_D, R_H = 0.37, 0.9, 1.1
V = 0.3
DT = 0.01
K_A1 = 1.1 * minimum_k_a1(V, R_O, R_D, 0.5, 0.1)
K_A2 = 1.2
#: |theta_tilde| allowed after the corrected bound T, from the discretisation at DT.
BAND = 0.1
#: Steps where theta_d itself moved more than this are not held to BAND: near the saddle the
#: field's curvature is unbounded (Sec. 3.2) and no sampled controller tracks it within one step.
REFERENCE_JUMP = 0.5 * BAND


class RandomBounded(BaseOperator):
    """Uniform random deflections in [-1, 1] (any bounded input, |u_h| <= U_h)."""

    def act_batch(self, obs, info):
        return self.rng.uniform(-1.0, 1.0, obs.shape[0])


def make_env(phi, offset, inside, config=None, filter_name="harmonic"):
    radius = R_D - 1e-6 if inside else 0.5 * (R_D + R_H)
    start = (radius * math.cos(phi), radius * math.sin(phi), phi + math.pi + offset)
    scenario = Scenario(
        "entry",
        obstacles=(Obstacle(0.0, 0.0, R_O, R_D, R_H),),
        bounds=(-8.0, 8.0, -8.0, 8.0),
        start=start,
        target=(7.5, 7.5),
    )
    overrides = {"dt": DT, "k_a1": K_A1, "k_a2": K_A2, "max_steps": int(15 / DT), **(config or {})}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return SharedControlEnv(scenario=scenario, config=overrides, filter=filter_name)


def run(env, operator, seed=0):
    """Step until the robot is back in M_s or the episode ends; returns the diagnostics."""
    obs, info = env.reset(seed=seed)
    operator.reset(seed)
    entry_t = None
    theta_tilde_0 = None
    worst_after_bound = 0.0
    least_clearance = math.inf
    bound = math.inf
    previous_theta_d = None
    while True:
        obs, _, terminated, truncated, info = env.step(operator.act(obs, info))
        least_clearance = min(least_clearance, info["step_clearance"])
        if info["zone"] == "danger":
            if entry_t is None:
                entry_t = info["t"] - env.config.dt
                theta_tilde_0 = info["theta_tilde"]
                bound = convergence_time_bound(theta_tilde_0, K_A1, 0.5, 0.1)
            elif info["t"] - entry_t > bound + env.config.dt:
                jump = abs(math.remainder(info["theta_d"] - previous_theta_d, 2 * math.pi))
                if jump <= REFERENCE_JUMP:
                    worst_after_bound = max(worst_after_bound, abs(info["theta_tilde"]))
            previous_theta_d = info["theta_d"]
        if terminated or truncated or (entry_t is not None and info["zone"] == "safe"):
            break
    return {
        "collision": info["collision"],
        "entered": entry_t is not None,
        "theta_tilde_0": theta_tilde_0,
        "worst_after_bound": worst_after_bound,
        "least_clearance": least_clearance,
    }


def test_chosen_gains_meet_the_conditions():
    report = check_guarantees(make_env(0.0, 0.0, True).config, [(R_O, R_D)])
    assert report.holds, report.problems()


OPERATORS = {"idle": Idle, "random": RandomBounded, "worst-case": WorstCaseAdversary}

entries = dict(
    phi=st.floats(-math.pi, math.pi),
    offset=st.floats(-1.5, 1.5),
    inside=st.booleans(),
    seed=st.integers(0, 10_000),
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(sorted(OPERATORS)), **entries)
def test_no_collision_and_finite_time_tracking(kind, phi, offset, inside, seed):
    """Properties 1-3: Idle, any bounded input, the worst-case adversary; theta_tilde converges."""
    result = run(make_env(phi, offset, inside), OPERATORS[kind](), seed)
    assume(result["entered"] and abs(result["theta_tilde_0"]) <= math.pi / 2)
    assert not result["collision"], result
    assert result["least_clearance"] > 0.0
    assert result["worst_after_bound"] <= BAND, result


def test_without_the_filter_the_adversary_collides():
    collisions = [
        run(make_env(phi, 0.0, False, filter_name="none"), WorstCaseAdversary())["collision"]
        for phi in np.linspace(-math.pi, math.pi, 6, endpoint=False)
    ]
    assert all(collisions)


def test_with_the_filter_the_same_entries_are_safe():
    collisions = [
        run(make_env(phi, 0.0, False), WorstCaseAdversary())["collision"]
        for phi in np.linspace(-math.pi, math.pi, 6, endpoint=False)
    ]
    assert not any(collisions)


def test_counterexample_rate_limit_lets_the_adversary_defeat_the_filter():
    """A documented limit of the guarantee: Theorem 1 assumes unbounded omega.

    With |omega| <= 0.3 rad/s at v = 0.3 m/s (turn radius 1 m) a head-on entry cannot turn clear
    of the obstacle from r_d = 0.9 m (the escape radius is 0.94 m), so the worst-case adversary
    collides despite gains that meet Eq. (23) and the corrected Eq. (28).
    """
    env = make_env(0.0, 0.0, False, config={"omega_max": 0.3, "step_guard": False})
    report = check_guarantees(env.config, [(R_O, R_D)])
    assert not report.unbounded_rate and not report.danger_radius
    assert run(env, WorstCaseAdversary())["collision"]
