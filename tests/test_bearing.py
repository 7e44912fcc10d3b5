"""The observation's bearings: atan2_float32 rounds to the same float32 as math.atan2, always."""

from __future__ import annotations

import math
import struct

import numba
import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from shared_env.sim import kernel as K
from shared_env.sim.bearing import MARGIN, atan2_estimate, atan2_float32, estimate_bearings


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


def batch_bearings(ys: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """The bearings write_bearings puts into the observation for (ys, xs), 4 per env (the
    target's and three obstacles'), from the arguments write_observation leaves for it."""
    n = ys.size // 4
    a = K.allocate(n, 1, 2, 3)
    a.bearings[0] = ys[: 4 * n].reshape(4, n)
    a.bearings[1] = xs[: 4 * n].reshape(4, n)
    for start in range(0, n, 32):  # in chunks, as batch_chunks calls it
        K.write_bearings(start, min(n, start + 32), a)
    return np.stack([a.obs[:, K.bearing_slot(k)] for k in range(4)]).ravel()


def libm_float32(ys: np.ndarray, xs: np.ndarray) -> np.ndarray:
    return np.array([math.atan2(y, x) for y, x in zip(ys, xs, strict=True)], dtype=np.float32)


def test_the_batched_bearings_round_like_libm():
    """write_bearings (the estimates of a chunk of envs in one vectorised loop, then the check)
    agrees with libm bit for bit: over the circle, near float32 midpoints (where the check must
    fall back) and for every pair of special values (zeros, subnormals, huge, inf, NaN)."""
    rng = np.random.default_rng(4)
    ys, xs = polar(rng.uniform(-math.pi, math.pi, 40_000), rng)
    low = rng.uniform(-math.pi, math.pi, 40_000).astype(np.float32)
    midpoints = (low.astype(np.float64) + np.nextafter(low, np.float32(np.inf))) / 2
    mid_ys, mid_xs = polar(midpoints * (1.0 + rng.uniform(-1e-15, 1e-15, midpoints.size)), rng)
    specials = [0.0, -0.0, 1.0, -1.0, 1e-310, -1e-310, 5e-324, 1e300, -1e308]
    specials += [math.inf, -math.inf, math.nan]
    pairs = np.array([(y, x) for y in specials for x in specials] * 4)
    for y_values, x_values in ((ys, xs), (mid_ys, mid_xs), (pairs[:, 0], pairs[:, 1])):
        got = batch_bearings(y_values, x_values)
        expected = libm_float32(y_values, x_values)
        assert got.view(np.uint32).tolist() == expected.view(np.uint32).tolist()


def test_the_batched_estimates_fall_back_where_the_check_fails():
    """estimate_bearings marks with NaN the inputs it cannot answer (out of the estimate's range,
    or an estimate whose float32 is uncertain: exact float32 midpoints) and few others; the
    estimates it keeps round like libm."""
    rng = np.random.default_rng(5)
    low = rng.uniform(-math.pi, math.pi, 2_000).astype(np.float32)
    midpoints = (low.astype(np.float64) + np.nextafter(low, np.float32(np.inf))) / 2
    mid_ys, mid_xs = np.sin(midpoints), np.cos(midpoints)
    ys, xs = polar(rng.uniform(-math.pi, math.pi, 20_000), rng)
    odd_ys, odd_xs = [0.0, 1.0, math.inf, math.nan, 1e-310], [0.0, 0.0, 1.0, 1.0, 1.0]
    ys = np.concatenate([ys, mid_ys, odd_ys])
    xs = np.concatenate([xs, mid_xs, odd_xs])
    estimates = np.empty_like(ys)
    estimate_bearings(ys, xs, estimates)
    uncertain = np.isnan(estimates)
    assert uncertain[20_000:].all()
    assert uncertain[:20_000].sum() < 20
    sure = ~uncertain
    assert np.array_equal(np.float32(estimates[sure]), libm_float32(ys[sure], xs[sure]))
