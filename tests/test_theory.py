"""Gain conditions and bounds (Eq. 23, 27, 28), corrected in docs/guarantees.md, vs simulation."""

from __future__ import annotations

import math
import warnings

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import shared_env
from shared_env.config import ConfigError, EnvConfig
from shared_env.model.dynamics import arc_step
from shared_env.model.theory import (
    GuaranteeWarning,
    check_guarantees,
    convergence_time_bound,
    escape_radius,
    minimum_k_a1,
    printed_convergence_bound,
    robust_gain_holds,
)


def time_to_zero(theta0, k, alpha, h=1e-5):
    """Integrate tt' = -k sgn(tt)|tt|^alpha (the equality case of V' <= -k |tt|^(alpha+1))."""
    tt, t = abs(theta0), 0.0
    while tt > 0.0:
        tt -= h * k * tt**alpha
        t += h
    return t


@settings(max_examples=15, deadline=None)
@given(st.floats(0.05, math.pi / 2), st.floats(0.5, 5.0), st.floats(0.2, 0.8), st.floats(0.05, 1.0))
def test_corrected_bound_equals_the_worst_case_convergence_time(theta0, k_a1, alpha, eps):
    k = k_a1 * math.tanh(eps)
    simulated = time_to_zero(theta0, k, alpha, h=min(1e-4, 1e-3 / k))
    bound = convergence_time_bound(theta0, k_a1, alpha, eps)
    assert simulated <= bound * (1 + 1e-3) + 1e-3
    assert simulated >= bound * 0.98


def test_printed_eq_27_is_not_an_upper_bound_for_small_errors():
    """docs/guarantees.md: alpha = 0.5, |tt_0| = 0.5: printed 0.30/k vs true 1.41/k."""
    k_a1, eps = 1.0, 0.1
    k = k_a1 * math.tanh(eps)
    printed = printed_convergence_bound(0.5, k_a1, 0.5, eps) * k
    true = convergence_time_bound(0.5, k_a1, 0.5, eps) * k
    assert printed == pytest.approx(0.30, abs=0.01)
    assert true == pytest.approx(1.41, abs=0.01)
    assert time_to_zero(0.5, k, 0.5, h=1e-3) > printed_convergence_bound(0.5, k_a1, 0.5, eps)


def test_corrected_eq_28_numbers():
    """About 7.5 / (r_d - r_o) at v = 0.3, alpha = 0.5, eps = 0.1."""
    assert minimum_k_a1(0.3, 0.37, 0.87, 0.5, 0.1) * 0.5 == pytest.approx(7.5, rel=0.01)
    # Meeting it means converging before crossing M_d at v_max.
    k_a1 = minimum_k_a1(0.3, 0.37, 0.87, 0.5, 0.1)
    assert convergence_time_bound(math.pi / 2, k_a1, 0.5, 0.1) == pytest.approx(0.5 / 0.3)


def test_robust_gain_condition_eq_23():
    assert robust_gain_holds(1.01, 2.0) and not robust_gain_holds(1.0, 2.0)


@settings(max_examples=30, deadline=None)
@given(st.floats(0.1, 1.0), st.floats(0.1, 1.0), st.floats(0.2, 5.0))
def test_escape_radius_is_where_a_full_turn_grazes_the_obstacle(r_o, v, omega_max):
    """Head-on from r_d = escape radius, turning at omega_max, the closest approach is r_o."""
    r_d = escape_radius(r_o, v, omega_max)
    x, y, theta = -r_d, 0.0, 0.0
    dt = 1e-3
    closest = r_d
    for _ in range(int(math.pi / omega_max / dt) + 2):
        x, y, theta = arc_step(x, y, theta, v, omega_max, dt)
        closest = min(closest, math.hypot(x, y))
    assert closest == pytest.approx(r_o, rel=1e-3)


def test_report_lists_what_fails():
    config = EnvConfig.from_mapping({"k_a2": 0.5, "omega_max": 1.0})
    report = check_guarantees(config, [(0.37, 0.9)])
    assert not report.robust_gain and not report.convergence_gain and not report.unbounded_rate
    assert len(report.problems()) == 3
    strong = EnvConfig.from_mapping({"k_a1": 20.0})
    assert check_guarantees(strong, [(0.37, 0.9)]).holds


def test_env_warns_raises_or_stays_silent_as_configured():
    with pytest.warns(GuaranteeWarning, match="Eq. \\(23\\)"):
        shared_env.SharedControlEnv(config={"k_a2": 0.3, "k_a1": 30.0})
    with pytest.raises(ConfigError, match="Eq. \\(23\\)"):
        shared_env.SharedControlEnv(config={"k_a2": 0.3, "guarantees": "raise"})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        shared_env.SharedControlEnv(config={"k_a2": 0.3, "guarantees": "ignore"})
