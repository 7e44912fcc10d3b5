"""Geometry shared by the pygame renderer and the matplotlib figures (no drawing library here).

* :func:`input_arrows`: the operator's input drawn along the path as in Figs. 7-9 of the paper
  (Ton, Kan & Mehta 2017): at a pose (x, y, theta) an arrow perpendicular to the direction of
  motion, to the left for a counter-clockwise command (u_h > 0) and to the right for a clockwise
  one, of length proportional to |u_h|.
* :func:`streamlines`: field lines of one obstacle's harmonic field (Eq. 3-5), i.e. curves whose
  tangent is F = -grad phi everywhere; every field line ends at the sink (the goal point), so they
  are traced backwards from a small circle around it.
* :func:`dash_segments`: a straight dotted line as a list of short segments.
"""

from __future__ import annotations

import math

import numpy as np

from shared_env.model.field import field_and_jacobian


def arrow_stride(spacing: float, v: float, dt: float) -> int:
    """Steps between two input arrows so that they lie about ``spacing`` metres apart."""
    for name, value in (("spacing", spacing), ("v", v), ("dt", dt)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name}={value!r} is invalid: must be a finite number > 0")
    return max(1, int(round(spacing / (v * dt))))


def input_arrows(
    x: np.ndarray,
    y: np.ndarray,
    theta: np.ndarray,
    u_h: np.ndarray,
    u_h_max: float,
    max_length: float,
    every: int = 1,
    min_fraction: float = 0.02,
) -> np.ndarray:
    """Arrows of the operator's input along a path (Figs. 7-9).

    Every ``every``-th pose k (starting at 0) with |u_h[k]| >= ``min_fraction`` * ``u_h_max``
    gets an arrow from (x_k, y_k) along the unit normal ``sgn(u_h) (-sin theta, cos theta)`` (left
    of the direction of motion for u_h > 0, right for u_h < 0) of length
    ``max_length * min(|u_h| / u_h_max, 1)``.

    Returns:
        Array (M, 4) of rows (x0, y0, dx, dy).
    """
    if not (math.isfinite(u_h_max) and u_h_max > 0):
        raise ValueError(f"u_h_max={u_h_max!r} is invalid: must be a finite number > 0")
    if not (math.isfinite(max_length) and max_length > 0):
        raise ValueError(f"max_length={max_length!r} is invalid: must be a finite number > 0")
    if not isinstance(every, (int, np.integer)) or every < 1:
        raise ValueError(f"every={every!r} is invalid: must be an integer >= 1")
    x, y, theta, u_h = (np.asarray(a, dtype=np.float64).ravel() for a in (x, y, theta, u_h))
    if not (x.shape == y.shape == theta.shape == u_h.shape):
        raise ValueError(
            f"x, y, theta, u_h shapes {x.shape}, {y.shape}, {theta.shape}, {u_h.shape} "
            "are invalid: must be equal"
        )
    picked = np.arange(0, x.size, every)
    picked = picked[np.abs(u_h[picked]) >= min_fraction * u_h_max]
    length = max_length * np.minimum(np.abs(u_h[picked]) / u_h_max, 1.0)
    side = np.sign(u_h[picked])
    dx = -np.sin(theta[picked]) * side * length
    dy = np.cos(theta[picked]) * side * length
    return np.column_stack([x[picked], y[picked], dx, dy])


def streamlines(
    goal: tuple[float, float],
    centre: tuple[float, float],
    r_o: float,
    bounds: tuple[float, float, float, float],
    n_lines: int = 24,
    step: float | None = None,
    max_steps: int = 600,
) -> list[np.ndarray]:
    """Field lines of the harmonic field of one obstacle and a goal point (Eq. 3-5).

    Each line starts on a small circle around the goal (the sink, where every field line ends)
    and is traced against F with midpoint (RK2) steps of fixed length ``step`` along the unit
    direction -F/|F|, until it reaches the obstacle (|p - c| <= r_o: it came from the source at
    the centre), leaves ``bounds`` enlarged by 5 %, stalls where |F| vanishes (the saddle) or
    takes ``max_steps`` steps. Points are returned in the direction of travel of the field (from
    the obstacle or the edge of the map toward the goal).

    Returns:
        A list of arrays (M_k, 2), one per field line with at least two points.
    """
    gx, gy = float(goal[0]), float(goal[1])
    cx, cy = float(centre[0]), float(centre[1])
    x_min, x_max, y_min, y_max = bounds
    span = max(x_max - x_min, y_max - y_min)
    if step is None:
        step = span / 300.0
    if not (math.isfinite(step) and step > 0):
        raise ValueError(f"step={step!r} is invalid: must be a finite number > 0")
    if n_lines < 1:
        raise ValueError(f"n_lines={n_lines!r} is invalid: must be >= 1")
    margin = 0.05 * span
    start_radius = min(0.5 * math.hypot(cx - gx, cy - gy), 2.0 * step)

    def direction(px: float, py: float) -> tuple[float, float] | None:
        fx, fy, _, _, _ = field_and_jacobian(px, py, gx, gy, cx, cy, r_o)
        norm = math.hypot(fx, fy)
        if norm < 1e-9:
            return None
        return -fx / norm, -fy / norm

    lines: list[np.ndarray] = []
    for k in range(n_lines):
        angle = 2.0 * math.pi * (k + 0.5) / n_lines
        px, py = gx + start_radius * math.cos(angle), gy + start_radius * math.sin(angle)
        points = [(px, py)]
        for _ in range(max_steps):
            d0 = direction(px, py)
            if d0 is None:
                break
            mid = direction(px + 0.5 * step * d0[0], py + 0.5 * step * d0[1])
            if mid is None:
                break
            px, py = px + step * mid[0], py + step * mid[1]
            points.append((px, py))
            if math.hypot(px - cx, py - cy) <= r_o:
                break
            if not (
                x_min - margin <= px <= x_max + margin and y_min - margin <= py <= y_max + margin
            ):
                break
        if len(points) >= 2:
            lines.append(np.asarray(points[::-1]))
    return lines


def dash_segments(
    p0: tuple[float, float], p1: tuple[float, float], dash: float
) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """A dotted line from p0 to p1: segments of length ``dash`` separated by gaps of ``dash``."""
    if not (math.isfinite(dash) and dash > 0):
        raise ValueError(f"dash={dash!r} is invalid: must be a finite number > 0")
    length = math.hypot(p1[0] - p0[0], p1[1] - p0[1])
    if length == 0.0:
        return []
    ux, uy = (p1[0] - p0[0]) / length, (p1[1] - p0[1]) / length
    segments = []
    s = 0.0
    while s < length:
        e = min(s + dash, length)
        segments.append(((p0[0] + s * ux, p0[1] + s * uy), (p0[0] + e * ux, p0[1] + e * uy)))
        s += 2.0 * dash
    return segments
