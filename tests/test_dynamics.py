"""The plant (Eq. 1 under zero-order hold) and its imperfections, vs independent computations."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from shared_env.model.dynamics import (
    actuator_lag,
    arc_extent,
    arc_min_distance,
    arc_step,
    arc_step_rotated,
    arc_step_turned,
    next_normal,
    next_uniform,
    saturate,
    sinc,
)

angles = st.floats(-math.pi, math.pi)
rates = st.floats(-5.0, 5.0)
speeds = st.floats(0.01, 1.0)
periods = st.floats(0.001, 0.5)


def euler(x, y, theta, v, omega, dt, n=20000):
    """Fine forward-Euler integration of Eq. (1) with constant (v, omega)."""
    h = dt / n
    for _ in range(n):
        x += h * v * math.cos(theta)
        y += h * v * math.sin(theta)
        theta += h * omega
    return x, y, theta


@settings(max_examples=40, deadline=None)
@given(st.floats(-5, 5), st.floats(-5, 5), angles, speeds, rates, periods)
def test_exact_arc_matches_fine_euler_integration(x, y, theta, v, omega, dt):
    exact = arc_step(x, y, theta, v, omega, dt)
    approx = euler(x, y, theta, v, omega, dt)
    # Euler's global error is O(h) = O(dt / n); v dt |omega| dt / n bounds it generously.
    tol = 1e-9 + 2 * v * dt * abs(omega) * dt / 20000
    assert abs(exact[0] - approx[0]) <= tol
    assert abs(exact[1] - approx[1]) <= tol
    assert abs(exact[2] - approx[2]) <= 1e-9


def test_straight_line_when_omega_is_zero():
    assert arc_step(1.0, 2.0, 0.5, 0.3, 0.0, 2.0) == (
        1.0 + 0.6 * math.cos(0.5),
        2.0 + 0.6 * math.sin(0.5),
        0.5,
    )


@given(st.floats(-1e-3, 1e-3))
def test_sinc_is_continuous_at_zero(a):
    expected = 1.0 if a == 0 else math.sin(a) / a
    assert abs(sinc(a) - expected) < 1e-12


@settings(max_examples=150, deadline=None)
@given(angles, speeds, rates, periods, st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))
# A nearly straight arc (R = 4.2e6 m): |to_c - R| as a plain difference was 1.2e-10 m too large.
@example(theta=0.0, v=0.5, omega=1.192092896e-07, dt=0.5, cx=0.15625, cy=1.0)
def test_arc_min_distance_matches_dense_sampling(theta, v, omega, dt, cx, cy):
    x, y = 0.0, 0.0
    best = min(
        math.hypot(px - cx, py - cy)
        for px, py, _ in (arc_step(x, y, theta, v, omega, dt * s) for s in np.linspace(0, 1, 4001))
    )
    computed = arc_min_distance(x, y, theta, v, omega, dt, cx, cy)
    assert computed <= best + 1e-12
    # Sampling at 4001 points misses the true minimum by at most half a sample spacing.
    assert best - computed <= v * dt / 4000 + 1e-12


def test_arc_min_distance_over_full_turns():
    # A full circle of radius 0.5 around (0, 0.5): the centre is at distance 0.5 all along.
    d = arc_min_distance(0.0, 0.0, 0.0, 0.5, 1.0, 2 * math.pi + 0.1, 0.0, 0.5)
    assert math.isclose(d, 0.5, rel_tol=1e-12)


@given(st.floats(0.01, 2.0), st.floats(0.001, 0.2), st.floats(-3, 3), st.integers(1, 50))
def test_actuator_lag_is_the_exact_first_order_response(tau, dt, command, steps):
    omega = 0.0
    for _ in range(steps):
        omega = actuator_lag(omega, command, tau, dt)
    assert math.isclose(
        omega, command * (1 - math.exp(-steps * dt / tau)), rel_tol=1e-9, abs_tol=1e-12
    )


def test_no_lag_and_saturation():
    assert actuator_lag(0.3, 1.7, 0.0, 0.05) == 1.7
    assert (
        saturate(3.0, 1.5) == 1.5 and saturate(-3.0, 1.5) == -1.5 and saturate(0.2, math.inf) == 0.2
    )


def test_noise_streams_are_reproducible_and_standard():
    state = np.array([12345, 12345], dtype=np.uint64)
    a = [next_uniform(state, 0) for _ in range(5)]
    b = [next_uniform(state, 1) for _ in range(5)]
    assert a == b
    state = np.array([7], dtype=np.uint64)
    uniforms = np.array([next_uniform(state, 0) for _ in range(20000)])
    assert uniforms.min() >= 0.0 and uniforms.max() < 1.0
    assert abs(uniforms.mean() - 0.5) < 0.01
    normals = np.array([next_normal(state, 0) for _ in range(20000)])
    assert abs(normals.mean()) < 0.03 and abs(normals.std() - 1.0) < 0.03


@settings(max_examples=200, deadline=None)
@given(st.floats(-5, 5), st.floats(-5, 5), angles, speeds, st.floats(-50.0, 50.0), periods)
def test_rotated_arc_step_equals_arc_step(x, y, theta, v, omega, dt):
    reference = arc_step(x, y, theta, v, omega, dt)
    rotated = arc_step_rotated(x, y, theta, math.cos(theta), math.sin(theta), v, omega, dt)
    for a, b in zip(reference, rotated[:3], strict=True):
        assert abs(a - b) <= 1e-12 * (1 + abs(a))
    assert abs(rotated[3] - math.cos(reference[2])) < 1e-12
    assert abs(rotated[4] - math.sin(reference[2])) < 1e-12


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-5, 5),
    st.floats(-5, 5),
    st.one_of(angles, st.sampled_from([0.0, -0.0, math.pi, -math.pi, 0.5 * math.pi])),
    st.one_of(speeds, st.just(0.0)),
    st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 5e-324]),
    periods,
)
def test_a_straight_step_is_the_trigonometric_step_bit_for_bit(x, y, theta, v, omega, dt):
    """A half-turn of +-0 (omega = +-0, or a tiny rate whose half-turn underflows) skips cos and
    sin (cos(+-0) = 1, sin(+-0) = +-0): every returned value, the sign of a zero included, is the
    one the calls give; the other tiny rates take the calls."""
    cos_t, sin_t = math.cos(theta), math.sin(theta)
    half_turn = 0.5 * omega * dt
    fast = arc_step_rotated(x, y, theta, cos_t, sin_t, v, omega, dt)
    reference = arc_step_turned(
        x, y, theta, cos_t, sin_t, v, omega, dt, math.cos(half_turn), math.sin(half_turn)
    )
    for got, want in zip(fast, reference, strict=True):
        assert np.float64(got).tobytes() == np.float64(want).tobytes(), (got, want)


@settings(max_examples=200)
@given(angles, st.floats(-20.0, 20.0), speeds, st.floats(0.01, 1.0))
def test_arc_extent_bounds_the_densely_sampled_arc(theta, omega, v, dt):
    """The arc's bounding box against 2000 sampled points of it (an independent computation)."""
    x_lo, x_hi, y_lo, y_hi = arc_extent(0.3, -0.2, theta, v, omega, dt)
    points = np.array(
        [arc_step(0.3, -0.2, theta, v, omega, s)[:2] for s in np.linspace(0, dt, 2000)]
    )
    tol = 1e-9
    assert x_lo - tol <= points[:, 0].min() and points[:, 0].max() <= x_hi + tol
    assert y_lo - tol <= points[:, 1].min() and points[:, 1].max() <= y_hi + tol
    # and it is tight: the sampled extremes come within the sampling resolution
    step = v * dt / 2000
    assert points[:, 0].min() - x_lo <= step + tol and x_hi - points[:, 0].max() <= step + tol
    assert points[:, 1].min() - y_lo <= step + tol and y_hi - points[:, 1].max() <= step + tol
