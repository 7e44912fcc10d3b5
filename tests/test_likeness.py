"""Human-likeness measures of input signals, and the likeness command."""

from __future__ import annotations

import numpy as np
import pytest

from agents import GoalSeeking
from agents.likeness import (
    Signals,
    bandwidth,
    closest,
    jerk_squares,
    measures,
    operator_signals,
    reaction_latencies,
)

DT = 0.05


def test_bandwidth_of_a_sine_is_its_frequency():
    t = np.arange(400) * DT
    assert bandwidth(np.sin(2 * np.pi * 0.5 * t), DT) == pytest.approx(0.5, abs=0.06)
    assert bandwidth(np.sin(2 * np.pi * 3.0 * t), DT) == pytest.approx(3.0, abs=0.06)


def test_bandwidth_of_white_noise_is_near_nine_tenths_of_nyquist():
    noise = np.random.default_rng(0).normal(size=4000)
    assert bandwidth(noise, DT) == pytest.approx(0.9 * 0.5 / DT, rel=0.05)


def test_bandwidth_of_a_constant_is_undefined():
    assert np.isnan(bandwidth(np.ones(50), DT))


def test_jerk_is_the_second_derivative():
    t = np.arange(50) * DT
    np.testing.assert_allclose(jerk_squares(3 * t + 1, DT), 0, atol=1e-9)
    np.testing.assert_allclose(jerk_squares(2 * t**2, DT), 16.0, rtol=1e-6)


def test_reaction_latency_counts_from_entry_to_first_change():
    t = np.arange(10) * DT + DT
    u_h = np.array([0, 0, 0, 0, 0, 1, 1, 1, 1, 1.0])
    inside = np.array([0, 0, 1, 1, 1, 1, 0, 0, 1, 1], dtype=bool)
    latencies = reaction_latencies(Signals(t, u_h, inside, True))
    assert latencies[0] == pytest.approx(3 * DT)
    assert np.isnan(latencies[1])  # the second entry sees no change before the episode ends


def test_measures_report_every_quantity():
    t = np.arange(100) * DT + DT
    episode = Signals(t, np.sin(t), t > 2.0, True)
    result = measures([episode, Signals(t, np.cos(t), t > 4.0, False)], DT)
    assert result["episodes"] == 2 and result["success"] == 0.5
    assert result["time_to_target_median"] == pytest.approx(t[-1])
    assert result["m_h_entries"] == 2
    with pytest.raises(ValueError, match="episodes"):
        measures([], DT)


def test_operator_signals_follow_seeded_episodes():
    signals = operator_signals(
        GoalSeeking(), episodes=3, seed=11, config={"guarantees": "ignore", "max_steps": 80}
    )
    again = operator_signals(
        GoalSeeking(), episodes=3, seed=11, config={"guarantees": "ignore", "max_steps": 80}
    )
    assert len(signals) == 3
    for a, b in zip(signals, again, strict=True):
        np.testing.assert_array_equal(a.u_h, b.u_h)
        assert a.t[0] == pytest.approx(0.05) and np.all(np.diff(a.t) > 0)


def test_closest_ranks_by_distance():
    ref = {"bandwidth_hz": 0.5, "jerk_rms": 10.0, "latency_s": 0.4, "time_to_target_median": 9}
    near = {"operator": "near", **ref, "latency_s": 0.5}
    far = {"operator": "far", **ref, "jerk_rms": 1000.0}
    assert [name for name, _ in closest([far, near], ref)] == ["near", "far"]


def test_calibrate_naturalness_interpolates_a_bracketed_match():
    from agents.likeness import calibrate_naturalness

    reference = {"bandwidth_hz": 0.5, "jerk_rms": 10.0}
    rows = [
        {"bandwidth_hz": 2.0, "jerk_rms": 40.0},  # w = 0: far rougher
        {"bandwidth_hz": 0.25, "jerk_rms": 5.0},  # w = 2: smoother
    ]
    result = calibrate_naturalness([0.0, 2.0], rows, reference)
    assert result["bracketed"] is True
    assert result["weight"] == pytest.approx(2 * 2 / 3)  # signed mismatch 2.77 and -1.39
    unbracketed = calibrate_naturalness([0.0, 0.5], [rows[0], rows[0]], reference)
    assert unbracketed["bracketed"] is False and unbracketed["weight"] in (0.0, 0.5)
