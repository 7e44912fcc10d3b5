"""Bearings for the float32 observation: ``math.atan2`` to the precision the observation keeps.

The observation (float32) holds four angles per step: the target's bearing and those of the
nearest obstacles. libm's ``atan2`` gives each to double precision, at about 21 ns a call here,
which was over a third of an env-step. :func:`atan2_float32` returns a double that rounds to
**the same float32** as ``math.atan2(y, x)``, bit for bit, in under half the time (8 ns
against 18 ns a call, measured in a compiled loop):

1. Range reduction to ``|t| <= tan(pi/8)`` with one division: ``t = |y|/|x|``, ``-|x|/|y|``
   (plus pi/2) or ``(|y| - |x|)/(|y| + |x|)`` (plus pi/4), then the quadrant from the signs.
2. ``atan(t) = t + t z Q(z)``, ``z = t^2``, with ``Q`` a degree-8 least-squares polynomial on
   Chebyshev nodes of ``[0, tan^2(pi/8)]``. The polynomial's relative error is below 1.2e-15,
   and with the reduction and the quadrant the whole estimate stays below 2^-49 against libm
   (tests/test_bearing.py asserts 2^-46).
3. The check: the result ``a`` and libm's value both lie within ``a (1 +- 2^-40)`` (a margin
   over 500 times the two errors together). Float32 rounding is monotone, so when both ends of
   that interval round to the same float32, libm's value rounds to it too and ``a`` is returned.
   Otherwise (about 1 input in 50,000, where the true angle lies near the midpoint of two
   float32 values) the function returns ``math.atan2(y, x)`` itself.

Zeros, infinities, NaN and magnitudes outside (1e-300, 1e300) go to ``math.atan2`` directly,
so the signed zeros and the +-pi of a negative x are libm's own.

A batch step does the same for a chunk of envs at once (:func:`estimate_bearings`, called by
:func:`shared_env.sim.kernel.write_bearings`): steps 1-3 in one loop without branches, which the
compiler vectorises (four bearings per instruction with AVX2), then ``math.atan2`` for the
inputs that loop marked. The float32 values are the same; the kernel's step at N = 1024 took
16% less time than with one :func:`atan2_float32` call per bearing. The dynamics and the filters
keep the exact ``math.atan2``: only values stored in float32 use this.
"""

from __future__ import annotations

import math

import numpy as np

from shared_env.sim.jit import jit

#: tan(pi/8): the reduction's bound on |t|.
TAN_PI_8 = 0.41421356237309503
#: Q(z) = (atan(t) - t)/t^3 at z = t^2, coefficients of z^0 .. z^8.
Q0 = -0.3333333333325694
Q1 = 0.19999999982197675
Q2 = -0.14285712845351098
Q3 = 0.11111053624866116
Q4 = -0.09089602411310793
Q5 = 0.07674198017125529
Q6 = -0.06509573635493372
Q7 = 0.05035379235619779
Q8 = -0.02544841914941644
#: Relative margin of the check (3. above): 2^-40.
MARGIN = 2.0**-40
#: Inputs whose magnitudes lie outside [TINY, HUGE] are left to math.atan2.
TINY = 1e-300
HUGE = 1e300


@jit
def atan2_estimate(y: float, x: float) -> float:
    """atan2(y, x) by range reduction and polynomial (steps 1-2 of the module docstring), for
    |x| and |y| in (TINY, HUGE); relative error below 2^-46."""
    ax = abs(x)
    ay = abs(y)
    # Written with conditional selects rather than branches: the octant of a bearing changes
    # from one env to the next, and a mispredicted branch costs as much as the polynomial.
    low = ay <= TAN_PI_8 * ax
    high = ax <= TAN_PI_8 * ay
    numerator = ay if low else (-ax if high else ay - ax)
    denominator = ax if low else (ay if high else ay + ax)
    base = 0.0 if low else (0.5 * math.pi if high else 0.25 * math.pi)
    t = numerator / denominator
    z = t * t
    z2 = z * z
    z4 = z2 * z2
    q = (Q0 + Q1 * z) + z2 * (Q2 + Q3 * z) + z4 * ((Q4 + Q5 * z) + z2 * (Q6 + Q7 * z) + z4 * Q8)
    angle = base + (t + t * z * q)
    angle = math.pi - angle if x < 0.0 else angle
    return -angle if y < 0.0 else angle


@jit
def in_estimate_range(y: float, x: float) -> bool:
    """Whether |x| and |y| lie in (TINY, HUGE), where :func:`atan2_estimate` applies (with ``&``
    rather than ``and``, so that it adds no branch to a loop that vectorises)."""
    ax = abs(x)
    ay = abs(y)
    return (ax > TINY) & (ax < HUGE) & (ay > TINY) & (ay < HUGE)


@jit
def rounds_alike(angle: float) -> bool:
    """Step 3 of the module docstring: whether both ends of ``angle (1 +- MARGIN)`` round to the
    same float32, so that an estimate ``angle`` rounds as libm's atan2 does."""
    margin = abs(angle) * MARGIN
    return np.float32(angle - margin) == np.float32(angle + margin)


@jit
def checked_estimate(y: float, x: float) -> float:
    """:func:`atan2_estimate` of ``(y, x)`` where the inputs are in its range and it passes the
    check (:func:`rounds_alike`), else NaN: ``math.atan2`` is then to be called. Without
    branches (``&``, and selects the compiler turns into blends), so that a loop of it
    vectorises; inputs outside the estimate's range are replaced by (1, 1) first, so no division
    by zero happens (nothing raises under ``NUMBA_DISABLE_JIT``)."""
    usable = in_estimate_range(y, x)
    angle = atan2_estimate(y if usable else 1.0, x if usable else 1.0)
    return angle if usable & rounds_alike(angle) else math.nan


@jit
def atan2_float32(y: float, x: float) -> float:
    """A double equal to ``math.atan2(y, x)`` after rounding to float32 (module docstring);
    float32 arguments are widened to double first, as ``math.atan2`` does in Python. One
    bearing as the kernel's chunked path computes it (:func:`estimate_bearings`, then
    ``math.atan2`` where it gave NaN)."""
    # np.float64, not float(): numba keeps a float32 as float32 in float(), and would type a
    # rebound argument as the argument's own type.
    wide_y = np.float64(y)
    wide_x = np.float64(x)
    angle = checked_estimate(wide_y, wide_x)
    return angle if angle == angle else math.atan2(wide_y, wide_x)


@jit
def estimate_bearings(ys, xs, estimates) -> None:
    """``estimates[i]``: :func:`checked_estimate` of ``(ys[i], xs[i])``. Written without
    branches or calls that stay calls (the helpers are inlined), and indexed from 0 (an index of
    unknown sign would need numba's wraparound test), so that the compiler vectorises it: the
    estimates and checks of four bearings cost less than one call of :func:`atan2_float32`."""
    for i in range(ys.shape[0]):
        estimates[i] = checked_estimate(ys[i], xs[i])
