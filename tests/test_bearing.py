"""The observation's bearings: atan2_float32 rounds to the same float32 as math.atan2, always."""

from __future__ import annotations

import math
import struct

import numba
import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from shared_env.sim.bearing import MARGIN, atan2_estimate, atan2_float32


def float32_bits(value: float) -> int:
    """The bit pattern of value rounded to float32 (tells -0.0 from 0.0, and NaNs apart)."""
    return struct.unpack("<I", struct.pack("<f", value))[0]


@numba.njit(cache=False)
def count_disagreements(ys, xs):
    """(float32 results that differ from libm's, estimates that round differently from libm's)."""
    checked = 0
    unchecked = 0
    for k in range(ys.shape[0]):
        exact = np.float32(math.atan2(ys[k], xs[k]))
        if np.float32(atan2_float32(ys[k], xs[k])) != exact:
            checked += 1
        if np.float32(atan2_estimate(ys[k], xs[k])) != exact:
            unchecked += 1
    return checked, unchecked


@numba.njit(cache=False)
def worst_relative_error(ys, xs):
    worst = 0.0
    for k in range(ys.shape[0]):
        exact = math.atan2(ys[k], xs[k])
        worst = max(worst, abs(atan2_estimate(ys[k], xs[k]) - exact) / abs(exact))
    return worst


def polar(angles: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    radii = np.exp(rng.uniform(-8.0, 8.0, angles.size))
    return radii * np.sin(angles), radii * np.cos(angles)


def test_agrees_with_libm_over_the_circle():
    rng = np.random.default_rng(0)
    ys, xs = polar(rng.uniform(-math.pi, math.pi, 400_000), rng)
    assert count_disagreements(ys, xs)[0] == 0


def test_agrees_at_the_reduction_boundaries_and_the_axes():
    rng = np.random.default_rng(1)
    for k in range(-8, 9):
        angles = k * math.pi / 8 + rng.uniform(-1e-7, 1e-7, 20_000)
        ys, xs = polar(angles, rng)
        assert count_disagreements(ys, xs)[0] == 0, k


def test_estimate_error_is_far_inside_the_margin():
    rng = np.random.default_rng(2)
    ys, xs = polar(rng.uniform(-math.pi, math.pi, 400_000), rng)
    worst = worst_relative_error(ys, xs)
    assert worst < 2.0**-46
    assert MARGIN / 64 >= 2.0**-46


def test_check_falls_back_near_float32_midpoints():
    """Angles within 1e-15 of a midpoint between two float32 values: the estimate alone rounds
    the wrong way for some of them (so the check is needed), atan2_float32 never does."""
    rng = np.random.default_rng(3)
    low = rng.uniform(-math.pi, math.pi, 200_000).astype(np.float32)
    high = np.nextafter(low, np.float32(np.inf))
    midpoints = (low.astype(np.float64) + high.astype(np.float64)) / 2
    midpoints *= 1.0 + rng.uniform(-1e-15, 1e-15, midpoints.size)
    ys, xs = polar(midpoints, rng)
    checked, unchecked = count_disagreements(ys, xs)
    assert checked == 0
    assert unchecked > 0


def test_special_values_are_libm_bit_for_bit():
    specials = [0.0, -0.0, 1.0, -1.0, 1e-310, -1e-310, 5e-324, 1e300, -1e308]
    specials += [math.inf, -math.inf, math.nan]
    for y in specials:
        for x in specials:
            assert float32_bits(atan2_float32(y, x)) == float32_bits(math.atan2(y, x)), (y, x)


finite = st.floats(allow_nan=False, allow_infinity=False)


@given(finite, finite)
def test_any_finite_pair_rounds_like_libm(y, x):
    assert float32_bits(atan2_float32(y, x)) == float32_bits(math.atan2(y, x))


@given(st.floats(-math.pi, math.pi), st.floats(1e-6, 1e6))
def test_any_bearing_rounds_like_libm(angle, radius):
    y, x = radius * math.sin(angle), radius * math.cos(angle)
    assert float32_bits(atan2_float32(y, x)) == float32_bits(math.atan2(y, x))


def test_float32_arguments_are_widened_first():
    rng = np.random.default_rng(4)
    for y, x in rng.standard_normal((2000, 2)).astype(np.float32):
        expected = math.atan2(float(y), float(x))
        assert float32_bits(atan2_float32(y, x)) == float32_bits(expected)
