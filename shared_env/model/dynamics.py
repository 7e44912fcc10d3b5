"""The unicycle plant under zero-order hold (Ton, Kan & Mehta 2017, Eq. 1), and its imperfections.

Eq. (1): x' = v cos(theta), y' = v sin(theta), theta' = omega. A digital controller holds
(v, omega) constant over one control period dt, so the robot moves on an exact circular arc
(a straight segment when omega = 0). :func:`arc_step` integrates it in closed form using the
chord of the arc::

    x(dt) = x + v dt sinc(a) cos(theta + a),  y(dt) = y + v dt sinc(a) sin(theta + a),
    theta(dt) = theta + omega dt,             a = omega dt / 2,  sinc(a) = sin(a)/a

which is exact and well conditioned as omega -> 0.

What the ideal model lacks, each off by default: a bound |omega| <= omega_max (saturation), a
first-order actuator lag with time constant tau (discretised exactly at the samples), and
Gaussian noise on the pose that the filter measures. A small counter-based generator
(splitmix64) gives each environment its own reproducible noise stream inside the kernel.
"""

from __future__ import annotations

import math

import numpy as np

from shared_env.sim.jit import jit

#: Below this |omega dt| the arc is treated as its chord for the clearance computation.
STRAIGHT_TURN = 1e-9


@jit
def sinc(a: float) -> float:
    """sin(a)/a with the removable singularity at 0 filled in (Taylor series below 1e-4)."""
    if abs(a) < 1e-4:
        return 1.0 - a * a / 6.0
    return math.sin(a) / a


@jit
def arc_step(x: float, y: float, theta: float, v: float, omega: float, dt: float):
    """Exact solution of Eq. (1) over dt for constant (v, omega); returns (x, y, theta)."""
    half_turn = 0.5 * omega * dt
    chord = v * dt * sinc(half_turn)
    heading = theta + half_turn
    return x + chord * math.cos(heading), y + chord * math.sin(heading), theta + omega * dt


@jit
def arc_step_rotated(
    x: float, y: float, theta: float, cos_t: float, sin_t: float, v: float, omega: float, dt: float
):
    """:func:`arc_step` given cos/sin of the heading; also returns cos/sin of the new heading.

    The same chord formula, with the half-turn applied by rotation (two trigonometric calls
    instead of five per step, none for a straight step, omega = 0): returns
    ``(x, y, theta, cos(theta), sin(theta))`` after dt (:func:`arc_step_turned`).
    """
    half_turn = 0.5 * omega * dt
    if half_turn == 0.0:
        # A straight step: cos(+-0) = 1 and sin(+-0) = +-0 exactly, without the calls.
        return arc_step_turned(x, y, theta, cos_t, sin_t, v, omega, dt, 1.0, half_turn)
    return arc_step_turned(
        x, y, theta, cos_t, sin_t, v, omega, dt, math.cos(half_turn), math.sin(half_turn)
    )


@jit
def arc_step_turned(
    x: float,
    y: float,
    theta: float,
    cos_t: float,
    sin_t: float,
    v: float,
    omega: float,
    dt: float,
    cos_a: float,
    sin_a: float,
):
    """:func:`arc_step_rotated`'s step given also ``cos_a``, ``sin_a``: cosine and sine of the
    half-turn a = omega dt / 2. The chord v dt sinc(a) is laid along theta + a, and the heading
    turned by a twice, each time by rotation."""
    half_turn = 0.5 * omega * dt
    chord = v * dt * (sin_a / half_turn if abs(half_turn) >= 1e-4 else sinc(half_turn))
    cos_mid = cos_t * cos_a - sin_t * sin_a
    sin_mid = sin_t * cos_a + cos_t * sin_a
    cos_new = cos_mid * cos_a - sin_mid * sin_a
    sin_new = sin_mid * cos_a + cos_mid * sin_a
    return x + chord * cos_mid, y + chord * sin_mid, theta + omega * dt, cos_new, sin_new


@jit
def _segment_distance(px: float, py: float, qx: float, qy: float, cx: float, cy: float) -> float:
    """Distance from c to the segment p-q."""
    dx = qx - px
    dy = qy - py
    length2 = dx * dx + dy * dy
    if length2 <= 0.0:
        return math.hypot(cx - px, cy - py)
    s = ((cx - px) * dx + (cy - py) * dy) / length2
    s = min(1.0, max(0.0, s))
    return math.hypot(cx - px - s * dx, cy - py - s * dy)


@jit
def arc_min_distance(
    x: float, y: float, theta: float, v: float, omega: float, dt: float, cx: float, cy: float
) -> float:
    """Smallest distance from the point c to the arc that :func:`arc_step` travels.

    The nearest point of the whole circle lies on the ray from the arc's centre through c; it is
    used when the arc sweeps past that ray, otherwise the nearer end point. Its distance
    |to_c - R| is computed as (|d|^2 - 2 R d.n) / (to_c + |R|), with d = c - p and n the unit
    normal from the start p towards the centre, which equals it exactly: the plain difference of
    two lengths of the order of R cancels, and on a nearly straight arc (R of 10^6 m) it was
    1e-10 m too large.
    """
    x1, y1, _ = arc_step(x, y, theta, v, omega, dt)
    turn = omega * dt
    if abs(turn) < STRAIGHT_TURN:
        return _segment_distance(x, y, x1, y1, cx, cy)
    radius = v / omega
    nx = -math.sin(theta)
    ny = math.cos(theta)
    ox = x + radius * nx
    oy = y + radius * ny
    dx = cx - x
    dy = cy - y
    end_min = min(math.hypot(dx, dy), math.hypot(cx - x1, cy - y1))
    to_c = math.hypot(cx - ox, cy - oy)
    if to_c == 0.0:
        return abs(radius)
    circle = abs((dx * dx + dy * dy - 2.0 * radius * (dx * nx + dy * ny)) / (to_c + abs(radius)))
    if abs(turn) >= 2.0 * math.pi:
        return circle
    phase_start = math.atan2(y - oy, x - ox)
    phase_c = math.atan2(cy - oy, cx - ox)
    swept = (phase_c - phase_start) if turn > 0.0 else (phase_start - phase_c)
    swept = swept % (2.0 * math.pi)
    if swept <= abs(turn):
        return min(end_min, circle)
    return end_min


@jit
def arc_extent(x: float, y: float, theta: float, v: float, omega: float, dt: float):
    """(x_min, x_max, y_min, y_max) of the arc that :func:`arc_step` travels (Eq. 1).

    On a circular arc of centre o and radius R the coordinates are extreme at the end points or
    where the arc passes the circle's leftmost, rightmost, lowest or highest point (phases pi, 0,
    -pi/2, pi/2 from o); those are included when the arc sweeps past them.
    """
    x1, y1, _ = arc_step(x, y, theta, v, omega, dt)
    x_lo = min(x, x1)
    x_hi = max(x, x1)
    y_lo = min(y, y1)
    y_hi = max(y, y1)
    turn = omega * dt
    if abs(turn) < STRAIGHT_TURN:
        return x_lo, x_hi, y_lo, y_hi
    radius = v / omega
    ox = x - radius * math.sin(theta)
    oy = y + radius * math.cos(theta)
    r = abs(radius)
    phase_start = math.atan2(y - oy, x - ox)
    for k in range(4):
        phase = 0.5 * math.pi * k
        swept = (phase - phase_start) if turn > 0.0 else (phase_start - phase)
        swept = swept % (2.0 * math.pi)
        if swept <= abs(turn):
            px = ox + r * math.cos(phase)
            py = oy + r * math.sin(phase)
            x_lo = min(x_lo, px)
            x_hi = max(x_hi, px)
            y_lo = min(y_lo, py)
            y_hi = max(y_hi, py)
    return x_lo, x_hi, y_lo, y_hi


@jit
def saturate(omega: float, omega_max: float) -> float:
    """Clip omega to [-omega_max, omega_max] (no-op for omega_max = inf)."""
    return min(omega_max, max(-omega_max, omega))


@jit
def actuator_lag(omega_applied: float, omega_command: float, tau: float, dt: float) -> float:
    """First-order lag tau omega' = cmd - omega, sampled exactly: the rate held over the next dt."""
    if tau <= 0.0:
        return omega_command
    return omega_applied + (1.0 - math.exp(-dt / tau)) * (omega_command - omega_applied)


_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)


@jit
def next_uniform(rng_state, index: int) -> float:
    """Advance the splitmix64 stream ``rng_state[index]`` and return a uniform in [0, 1)."""
    z = rng_state[index] + _GOLDEN
    rng_state[index] = z
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    z = z ^ (z >> _S31)
    return float(z >> _S11) * (1.0 / 9007199254740992.0)


@jit
def next_normal(rng_state, index: int) -> float:
    """A standard normal sample from two uniforms of the stream (Box-Muller)."""
    u1 = 1.0 - next_uniform(rng_state, index)
    u2 = next_uniform(rng_state, index)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)
