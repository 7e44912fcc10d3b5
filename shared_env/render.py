"""pygame drawing of SharedControl-v0: a window (``"human"``) or offscreen frames (``"rgb_array"``).

pygame is imported when a :class:`Renderer` is created, never at package import. The drawing
follows the paper's figures (Figs. 7-10): obstacles filled, the danger and hysteresis
boundaries dotted, the trajectory, the operator's target and the robot.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from shared_env import kernel as K
from shared_env.allocation import OB_RD, OB_RH, OB_RO, OB_X, OB_Y

#: Colours (RGB).
BACKGROUND = (255, 255, 255)
OBSTACLE = (230, 190, 40)
BOUNDARY = (40, 150, 60)
TRAJECTORY = (30, 70, 200)
ROBOT = (20, 40, 120)
TARGET = (200, 30, 30)
WALL = (90, 90, 90)

#: Size of the drawing surface (pixels).
SCREEN_SIZE = 600


class Renderer:
    """Draws one SharedControlEnv; keeps the trajectory of the current episode."""

    def __init__(self, env: Any) -> None:
        import pygame

        self.pygame = pygame
        self.render_mode = env.render_mode
        self.screen_size = SCREEN_SIZE
        self.window = None
        self.clock = None
        self.trajectory: list[tuple[float, float]] = []
        if self.render_mode == "human":
            pygame.display.init()
            self.window = pygame.display.set_mode((self.screen_size, self.screen_size))
            pygame.display.set_caption("SharedControl-v0")
            self.clock = pygame.time.Clock()

    # --- bookkeeping ------------------------------------------------------------------------
    def reset(self, env: Any) -> None:
        """Start a new trajectory at the episode's start pose."""
        x, y, _ = env.episode.start
        self.trajectory = [(x, y)]

    def record(self, env: Any, info: dict[str, Any]) -> None:
        """Append the pose reached by the last step."""
        x, y, _ = info["pose"]
        self.trajectory.append((x, y))

    # --- drawing ------------------------------------------------------------------------------
    def _transform(self, bounds: tuple[float, float, float, float]):
        x_min, x_max, y_min, y_max = bounds
        span = max(x_max - x_min, y_max - y_min)
        scale = (self.screen_size - 20) / span

        def to_px(x: float, y: float) -> tuple[int, int]:
            return int(10 + (x - x_min) * scale), int(self.screen_size - 10 - (y - y_min) * scale)

        return to_px, scale

    def _dotted_circle(self, surface, centre, radius: float, colour) -> None:
        n = max(24, int(radius / 3))
        for k in range(0, n, 2):
            a0 = 2 * math.pi * k / n
            a1 = 2 * math.pi * (k + 1) / n
            p0 = (centre[0] + radius * math.cos(a0), centre[1] - radius * math.sin(a0))
            p1 = (centre[0] + radius * math.cos(a1), centre[1] - radius * math.sin(a1))
            self.pygame.draw.line(surface, colour, p0, p1, 1)

    def draw(self, env: Any):
        """The current frame as a pygame Surface."""
        pygame = self.pygame
        episode = env.episode
        surface = pygame.Surface((self.screen_size, self.screen_size))
        surface.fill(BACKGROUND)
        to_px, scale = self._transform(episode.bounds)
        x_min, x_max, y_min, y_max = episode.bounds
        corners = [
            to_px(x_min, y_min),
            to_px(x_max, y_min),
            to_px(x_max, y_max),
            to_px(x_min, y_max),
        ]
        pygame.draw.lines(surface, WALL, True, corners, 2)
        for row in episode.obstacles:
            centre = to_px(row[OB_X], row[OB_Y])
            pygame.draw.circle(surface, OBSTACLE, centre, max(1, int(row[OB_RO] * scale)))
            self._dotted_circle(surface, centre, row[OB_RD] * scale, BOUNDARY)
            self._dotted_circle(surface, centre, row[OB_RH] * scale, BOUNDARY)
        tx, ty = episode.target
        pygame.draw.circle(
            surface, TARGET, to_px(tx, ty), max(3, int(env.config.target_radius * scale)), 2
        )
        if len(self.trajectory) > 1:
            pygame.draw.lines(
                surface, TRAJECTORY, False, [to_px(x, y) for x, y in self.trajectory], 2
            )
        f = env.state.fstate[0]
        x, y, theta = f[K.S_X], f[K.S_Y], f[K.S_THETA]
        centre = to_px(x, y)
        pygame.draw.circle(
            surface, ROBOT, centre, max(4, int(max(env.config.robot.radius, 0.08) * scale))
        )
        nose = to_px(x + 0.25 * math.cos(theta), y + 0.25 * math.sin(theta))
        pygame.draw.line(surface, ROBOT, centre, nose, 2)
        return surface

    def render(self, env: Any) -> np.ndarray | None:
        """Show the frame (human) or return it as an (H, W, 3) uint8 array (rgb_array)."""
        surface = self.draw(env)
        if self.render_mode == "human":
            self.pygame.event.pump()
            self.window.blit(surface, (0, 0))
            self.pygame.display.flip()
            self.clock.tick(env.metadata["render_fps"])
            return None
        return np.transpose(np.array(self.pygame.surfarray.pixels3d(surface)), axes=(1, 0, 2))

    def close(self) -> None:
        """Close the window, if one was opened."""
        if self.window is not None:
            self.pygame.display.quit()
            self.window = None
