"""pygame drawing of SharedControl-v1: a window (``"human"``) or offscreen frames (``"rgb_array"``).

pygame is imported when a :class:`Renderer` is created, never at package import. A frame is
``FRAME_HEIGHT x FRAME_WIDTH`` pixels: the map on the left, a status panel on the right. The map
follows the paper's figures (Ton, Kan & Mehta 2017):

* obstacles filled yellow, the boundaries of the danger set M_d (r_d) and of the hysteresis set
  M_h (r_h) dotted green (Figs. 7-9); the active obstacle's boundaries drawn bolder;
* the trajectory in blue, its start a hollow circle; the operator's input u_h as black arrows
  across the path, to the left for a counter-clockwise command, of length proportional to
  |u_h| (Figs. 7-9);
* the goal points (cyan boxes, numbered) generated on entering M_d, joined by a dotted black
  line to the point where they were generated (purple boxes), as in Fig. 10;
* the operator's target (red ring and cross), which the filter never sees;
* optionally (:attr:`Renderer.show_streamlines`) the field lines of the active obstacle's
  harmonic field (Eq. 3-5) toward the current goal point.

The panel shows the time, the zone (M_s / M_h / M_d), a gauge of the allocation k_s
(Eq. 13-16), signed gauges of u_h and of the applied omega (Eq. 2), the active obstacle and the
outcome. ``render_fps = 1/dt`` (the env's metadata) paces the window.
"""

from __future__ import annotations

import io
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from shared_env.analysis.io import atomic_write_bytes
from shared_env.model.allocation import OB_RD, OB_RH, OB_RO, OB_X, OB_Y
from shared_env.viz.drawing import arrow_stride, dash_segments, input_arrows, streamlines

#: Colours (RGB).
BACKGROUND = (255, 255, 255)
PANEL = (244, 244, 246)
OBSTACLE = (240, 200, 30)
BOUNDARY = (40, 150, 60)
TRAJECTORY = (30, 70, 200)
ROBOT = (20, 40, 120)
TARGET = (200, 30, 30)
WALL = (90, 90, 90)
ARROW = (0, 0, 0)
GOAL = (0, 190, 210)
ENTRY = (140, 40, 170)
STREAMLINE = (150, 175, 215)
TEXT = (30, 30, 30)
GAUGE = (200, 200, 205)
ZONE_COLOURS = {"safe": (60, 160, 80), "hysteresis": (230, 140, 20), "danger": (210, 40, 40)}
OUTCOME_COLOURS = {"collision": (210, 40, 40), "reached": (40, 150, 60), "out of bounds": WALL}

#: Size of the map (a square, pixels) and of the status panel to its right.
MAP_SIZE = 640
PANEL_WIDTH = 160
FRAME_WIDTH = MAP_SIZE + PANEL_WIDTH
FRAME_HEIGHT = MAP_SIZE
#: Free border around the map (pixels).
MAP_MARGIN = 12
#: Input arrows: length (m) of an arrow at |u_h| = U_h, and spacing (m) along the path.
ARROW_LENGTH = 0.22
ARROW_SPACING = 0.12


def renderer_of(env: Any) -> Renderer:
    """The :class:`Renderer` of a SharedControlEnv (wrapped or not), created if needed.

    Use it to change drawing options, e.g. ``renderer_of(env).show_streamlines = True``.
    """
    base = env.unwrapped
    if base.render_mode is None:
        raise ValueError("render_mode=None is invalid for drawing: use 'human' or 'rgb_array'")
    return base._ensure_renderer()


class Renderer:
    """Draws one SharedControlEnv and keeps what the current episode has left behind.

    Attributes:
        show_streamlines: draw the active obstacle's field lines (off by default).
        arrow_length: length (m) of an input arrow at |u_h| = U_h.
        arrow_spacing: distance (m) along the path between two input arrows.
    """

    def __init__(self, env: Any) -> None:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import pygame

        self.pygame = pygame
        self.render_mode = env.render_mode
        self.show_streamlines = False
        self.arrow_length = ARROW_LENGTH
        self.arrow_spacing = ARROW_SPACING
        self.window = None
        self.clock = None
        pygame.font.init()
        self.font = pygame.font.Font(None, 22)
        self.small_font = pygame.font.Font(None, 18)
        self.poses: list[tuple[float, float, float]] = []
        self.inputs: list[float] = []
        self.goal_events: list[tuple[float, float, float, float, int]] = []
        self.last_info: dict[str, Any] = {}
        self._streamline_cache: tuple[tuple[int, float, float], list[np.ndarray]] | None = None
        if self.render_mode == "human":
            pygame.display.init()
            self.window = pygame.display.set_mode((FRAME_WIDTH, FRAME_HEIGHT))
            pygame.display.set_caption("SharedControl-v1")
            self.clock = pygame.time.Clock()

    # --- bookkeeping ------------------------------------------------------------------------
    def reset(self, env: Any) -> None:
        """Start a new episode at its start pose."""
        self.poses = [tuple(float(v) for v in env.episode.start)]
        self.inputs = []
        self.goal_events = []
        self.last_info = {}
        self._streamline_cache = None

    def record(self, env: Any, info: dict[str, Any]) -> None:
        """Keep the pose reached by the last step, the input that led there, and goal events."""
        previous = self.poses[-1] if self.poses else None
        self.inputs.append(float(info["u_h"]))
        self.poses.append(tuple(float(v) for v in info["pose"]))
        if info.get("goal_switched") and info.get("goal_point") is not None:
            entry_x, entry_y = env.state.entry_point(0)
            if not math.isfinite(entry_x) and previous is not None:
                entry_x, entry_y = previous[0], previous[1]
            gx, gy = info["goal_point"]
            self.goal_events.append((entry_x, entry_y, gx, gy, int(info["active_obstacle"])))
        self.last_info = info

    # --- geometry ---------------------------------------------------------------------------
    @staticmethod
    def transform(bounds: tuple[float, float, float, float]):
        """World (m) to map pixels: the bounds scaled uniformly and centred in the map square."""
        x_min, x_max, y_min, y_max = bounds
        scale = (MAP_SIZE - 2 * MAP_MARGIN) / max(x_max - x_min, y_max - y_min)
        off_x = 0.5 * (MAP_SIZE - (x_max - x_min) * scale)
        off_y = 0.5 * (MAP_SIZE - (y_max - y_min) * scale)

        def to_px(x: float, y: float) -> tuple[int, int]:
            return (
                int(round(off_x + (x - x_min) * scale)),
                int(round(MAP_SIZE - off_y - (y - y_min) * scale)),
            )

        return to_px, scale

    @staticmethod
    def points_to_px(bounds: tuple[float, float, float, float], points: np.ndarray) -> np.ndarray:
        """:meth:`transform` for an (M, 2) array of world points: (M, 2) integer pixels."""
        x_min, x_max, y_min, y_max = bounds
        scale = (MAP_SIZE - 2 * MAP_MARGIN) / max(x_max - x_min, y_max - y_min)
        off_x = 0.5 * (MAP_SIZE - (x_max - x_min) * scale)
        off_y = 0.5 * (MAP_SIZE - (y_max - y_min) * scale)
        points = np.asarray(points, dtype=np.float64)
        px = np.rint(off_x + (points[:, 0] - x_min) * scale)
        py = np.rint(MAP_SIZE - off_y - (points[:, 1] - y_min) * scale)
        return np.column_stack([px, py]).astype(np.int64)

    # --- drawing helpers ----------------------------------------------------------------------
    def _dotted_circle(self, surface, centre, radius: float, colour, width: int = 1) -> None:
        n = 2 * max(12, int(math.pi * radius / 5))  # dots and gaps of about 5 px
        for k in range(0, n, 2):
            a0 = 2 * math.pi * k / n
            a1 = 2 * math.pi * (k + 1) / n
            p0 = (centre[0] + radius * math.cos(a0), centre[1] - radius * math.sin(a0))
            p1 = (centre[0] + radius * math.cos(a1), centre[1] - radius * math.sin(a1))
            self.pygame.draw.line(surface, colour, p0, p1, width)

    def _arrow(self, surface, p0, p1, colour, width: int = 1, head: float = 5.0) -> None:
        pygame = self.pygame
        pygame.draw.line(surface, colour, p0, p1, width)
        dx, dy = p1[0] - p0[0], p1[1] - p0[1]
        length = math.hypot(dx, dy)
        if length < 1.0:
            return
        ux, uy = dx / length, dy / length
        size = min(head, 0.5 * length)
        left = (p1[0] - size * (ux - 0.6 * uy), p1[1] - size * (uy + 0.6 * ux))
        right = (p1[0] - size * (ux + 0.6 * uy), p1[1] - size * (uy - 0.6 * ux))
        pygame.draw.polygon(surface, colour, [p1, left, right])

    def _box(self, surface, centre, colour, label: str) -> None:
        pygame = self.pygame
        text = self.small_font.render(label, True, TEXT)
        w, h = max(14, text.get_width() + 6), 14
        rect = pygame.Rect(0, 0, w, h)
        rect.center = centre
        pygame.draw.rect(surface, colour, rect)
        pygame.draw.rect(surface, TEXT, rect, 1)
        surface.blit(text, text.get_rect(center=rect.center))

    def _field_lines(self, env: Any) -> list[np.ndarray]:
        info = self.last_info
        active = int(info.get("active_obstacle", -1))
        goal = info.get("goal_point")
        if active < 0 or goal is None:
            return []
        key = (active, float(goal[0]), float(goal[1]))
        if self._streamline_cache is None or self._streamline_cache[0] != key:
            row = env.episode.obstacles[active]
            lines = streamlines(goal, (row[OB_X], row[OB_Y]), float(row[OB_RO]), env.episode.bounds)
            self._streamline_cache = (key, lines)
        return self._streamline_cache[1]

    # --- the frame ------------------------------------------------------------------------------
    def draw(self, env: Any):
        """The current frame as a pygame Surface of FRAME_WIDTH x FRAME_HEIGHT."""
        pygame = self.pygame
        episode = env.episode
        surface = pygame.Surface((FRAME_WIDTH, FRAME_HEIGHT))
        surface.fill(BACKGROUND)
        to_px, scale = self.transform(episode.bounds)
        x_min, x_max, y_min, y_max = episode.bounds
        active = int(self.last_info.get("active_obstacle", -1))

        if self.show_streamlines:
            left, top = to_px(x_min, y_max)
            right, bottom = to_px(x_max, y_min)
            surface.set_clip(pygame.Rect(left, top, right - left, bottom - top))
            for line in self._field_lines(env):
                points = self.points_to_px(episode.bounds, line).tolist()
                pygame.draw.lines(surface, STREAMLINE, False, points, 1)
            surface.set_clip(None)

        corners = [to_px(x_min, y_min), to_px(x_max, y_min), to_px(x_max, y_max)]
        corners.append(to_px(x_min, y_max))
        pygame.draw.lines(surface, WALL, True, corners, 2)
        for j, row in enumerate(episode.obstacles):
            centre = to_px(row[OB_X], row[OB_Y])
            pygame.draw.circle(surface, OBSTACLE, centre, max(1, int(round(row[OB_RO] * scale))))
            width = 2 if j == active else 1
            self._dotted_circle(surface, centre, row[OB_RD] * scale, BOUNDARY, width)
            self._dotted_circle(surface, centre, row[OB_RH] * scale, BOUNDARY, width)
            label = self.small_font.render(str(j + 1), True, WALL)
            corner = row[OB_RO] * scale * 0.75
            surface.blit(label, (centre[0] + corner, centre[1] - corner - label.get_height()))

        tx, ty = episode.target
        target = to_px(tx, ty)
        radius = max(4, int(round(env.config.target_radius * scale)))
        pygame.draw.circle(surface, TARGET, target, radius, 2)
        pygame.draw.line(surface, TARGET, (target[0] - 4, target[1]), (target[0] + 4, target[1]))
        pygame.draw.line(surface, TARGET, (target[0], target[1] - 4), (target[0], target[1] + 4))

        if len(self.poses) > 1:
            path = self.points_to_px(episode.bounds, np.asarray(self.poses)[:, :2]).tolist()
            pygame.draw.lines(surface, TRAJECTORY, False, path, 2)
        self._draw_inputs(surface, env, to_px, scale)
        for n, (ex, ey, gx, gy, _) in enumerate(self.goal_events, start=1):
            for a, b in dash_segments((ex, ey), (gx, gy), 4.0 / scale):
                pygame.draw.line(surface, TEXT, to_px(*a), to_px(*b), 1)
            self._box(surface, to_px(ex, ey), ENTRY, str(n))
            self._box(surface, to_px(gx, gy), GOAL, str(n))

        sx, sy, _ = self.poses[0] if self.poses else episode.start
        pygame.draw.circle(surface, TRAJECTORY, to_px(sx, sy), 6, 2)
        x, y, theta = env.state.pose(0)
        centre = to_px(x, y)
        body = max(7, int(round(env.config.robot.radius * scale)))
        colour = ZONE_COLOURS.get(self.last_info.get("zone", "safe"), ROBOT)
        pygame.draw.circle(surface, ROBOT, centre, body)
        pygame.draw.circle(surface, colour, centre, body, 2)
        nose = to_px(x + 0.22 * math.cos(theta), y + 0.22 * math.sin(theta))
        self._arrow(surface, centre, nose, ROBOT, 2, head=6.0)
        self._draw_panel(surface, env)
        return surface

    def _draw_inputs(self, surface, env: Any, to_px, scale: float) -> None:
        """u_h arrows across the path (Figs. 7-9), at the pose each input was applied from."""
        if not self.inputs:
            return
        poses = np.asarray(self.poses[: len(self.inputs)])
        every = arrow_stride(self.arrow_spacing, env.config.robot.v, env.config.dt)
        arrows = input_arrows(
            poses[:, 0],
            poses[:, 1],
            poses[:, 2],
            np.asarray(self.inputs),
            env.config.U_h,
            self.arrow_length,
            every,
        )
        for x0, y0, dx, dy in arrows:
            self._arrow(surface, to_px(x0, y0), to_px(x0 + dx, y0 + dy), ARROW, 1, head=4.0)

    def _gauge(self, surface, top: int, label: str, value: float, low: float, high: float):
        """A horizontal bar gauge in the panel; signed when low < 0 (filled from zero)."""
        pygame = self.pygame
        left, width, height = MAP_SIZE + 14, PANEL_WIDTH - 28, 14
        text = self.small_font.render(f"{label} = {value:+.2f}", True, TEXT)
        surface.blit(text, (left, top))
        bar = pygame.Rect(left, top + 16, width, height)
        pygame.draw.rect(surface, GAUGE, bar)

        def px(v: float) -> int:
            fraction = (min(max(v, low), high) - low) / (high - low)
            return left + int(round(fraction * width))

        zero = px(0.0)
        end = px(value)
        fill = pygame.Rect(min(zero, end), top + 16, abs(end - zero), height)
        pygame.draw.rect(surface, TRAJECTORY, fill)
        if low < 0:
            pygame.draw.line(surface, TEXT, (zero, top + 14), (zero, top + 16 + height + 1), 1)
        pygame.draw.rect(surface, TEXT, bar, 1)
        return top + 16 + height + 12

    def _draw_panel(self, surface, env: Any) -> None:
        pygame = self.pygame
        pygame.draw.rect(surface, PANEL, pygame.Rect(MAP_SIZE, 0, PANEL_WIDTH, FRAME_HEIGHT))
        pygame.draw.line(surface, GAUGE, (MAP_SIZE, 0), (MAP_SIZE, FRAME_HEIGHT), 1)
        info = self.last_info
        left = MAP_SIZE + 14
        top = 14
        t = env.state.time(0)
        surface.blit(self.font.render(f"t = {t:6.2f} s", True, TEXT), (left, top))
        top += 30
        zone = info.get("zone", "safe")
        rect = pygame.Rect(left, top, PANEL_WIDTH - 28, 24)
        pygame.draw.rect(surface, ZONE_COLOURS.get(zone, WALL), rect)
        name = {"safe": "M_s  safe", "hysteresis": "M_h  hysteresis", "danger": "M_d  danger"}
        text = self.font.render(name.get(zone, zone), True, BACKGROUND)
        surface.blit(text, text.get_rect(center=rect.center))
        top += 38
        top = self._gauge(surface, top, "k_s", float(info.get("k_s", 0.0)), 0.0, 1.0)
        u_max = env.config.U_h
        top = self._gauge(surface, top, "u_h", float(info.get("u_h", 0.0)), -u_max, u_max)
        top = self._gauge(surface, top, "omega", float(info.get("omega", 0.0)), -u_max, u_max)
        active = int(info.get("active_obstacle", -1))
        field = f"field: obstacle {active + 1}" if active >= 0 else "field: off"
        surface.blit(self.small_font.render(field, True, TEXT), (left, top))
        top += 20
        if active >= 0:
            tt = float(info.get("theta_tilde", 0.0))
            text = self.small_font.render(f"theta~ = {tt:+.2f} rad", True, TEXT)
            surface.blit(text, (left, top))
            top += 20
            if info.get("adversarial"):
                surface.blit(self.small_font.render("adversarial u_h", True, TARGET), (left, top))
            top += 20
        else:
            top += 40
        outcome = None
        if info.get("collision"):
            outcome = "collision"
        elif info.get("success"):
            outcome = "reached"
        elif info.get("out_of_bounds"):
            outcome = "out of bounds"
        if outcome is not None:
            rect = pygame.Rect(left, top, PANEL_WIDTH - 28, 24)
            pygame.draw.rect(surface, OUTCOME_COLOURS[outcome], rect)
            text = self.font.render(outcome, True, BACKGROUND)
            surface.blit(text, text.get_rect(center=rect.center))
        self._draw_legend(surface, FRAME_HEIGHT - 150)

    def _draw_legend(self, surface, top: int) -> None:
        pygame = self.pygame
        left = MAP_SIZE + 14
        entries = [
            ("obstacle", OBSTACLE, "disc"),
            ("M_d, M_h bounds", BOUNDARY, "dots"),
            ("trajectory", TRAJECTORY, "line"),
            ("u_h (left = ccw)", ARROW, "arrow"),
            ("goal point", GOAL, "box"),
            ("where generated", ENTRY, "box"),
            ("target", TARGET, "ring"),
        ]
        for n, (label, colour, kind) in enumerate(entries):
            y = top + 20 * n + 8
            if kind == "disc":
                pygame.draw.circle(surface, colour, (left + 8, y), 6)
            elif kind == "dots":
                for k in range(3):
                    pygame.draw.line(surface, colour, (left + 6 * k, y), (left + 6 * k + 3, y))
            elif kind == "line":
                pygame.draw.line(surface, colour, (left, y), (left + 16, y), 2)
            elif kind == "arrow":
                self._arrow(surface, (left + 8, y + 6), (left + 8, y - 6), colour, 1, head=4.0)
            elif kind == "box":
                pygame.draw.rect(surface, colour, pygame.Rect(left + 2, y - 6, 12, 12))
                pygame.draw.rect(surface, TEXT, pygame.Rect(left + 2, y - 6, 12, 12), 1)
            else:
                pygame.draw.circle(surface, colour, (left + 8, y), 6, 2)
            surface.blit(self.small_font.render(label, True, TEXT), (left + 24, y - 6))

    # --- output ---------------------------------------------------------------------------------
    def render(self, env: Any) -> np.ndarray | None:
        """Show the frame (human) or return it as an (H, W, 3) uint8 array (rgb_array)."""
        surface = self.draw(env)
        if self.render_mode == "human":
            self.pygame.event.pump()
            self.window.blit(surface, (0, 0))
            self.pygame.display.flip()
            self.clock.tick(env.metadata["render_fps"])
            return None
        data = self.pygame.image.tobytes(surface, "RGB")
        return np.frombuffer(data, dtype=np.uint8).reshape(FRAME_HEIGHT, FRAME_WIDTH, 3).copy()

    def close(self) -> None:
        """Close the window, if one was opened."""
        if self.window is not None:
            self.pygame.display.quit()
            self.window = None


def save_frame_png(frame: np.ndarray, path: str | Path) -> Path:
    """Write an (H, W, 3) uint8 frame (e.g. ``env.render()``) as a PNG file, atomically."""
    frame = np.asarray(frame)
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(
            f"frame shape {frame.shape} dtype {frame.dtype} is invalid: expected (H, W, 3) uint8"
        )
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    import pygame

    surface = pygame.surfarray.make_surface(np.ascontiguousarray(frame.transpose(1, 0, 2)))
    buffer = io.BytesIO()
    pygame.image.save(surface, buffer, "png")
    return atomic_write_bytes(path, buffer.getvalue())
