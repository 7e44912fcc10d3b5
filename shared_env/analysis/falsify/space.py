"""Search space of the falsifier: unit-cube points decoded into starts and input parameters."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from shared_env.analysis.falsify.families import FAMILIES, family_parameters
from shared_env.config import EnvConfig
from shared_env.scenarios import Obstacle, Scenario

#: Start kinds: heading at the centre plus a searched offset, or exactly at the centre.
START_KINDS = ("aimed", "singular")
#: Start coordinates of a candidate: (u, phi, rho) plus the heading offset of an aimed start.
START_DIMENSIONS = {"aimed": 4, "singular": 3}
#: Largest heading offset (rad) of an ``aimed`` start.
HEADING_OFFSET = 0.5
#: Starts lie between START_GAP and START_REACH (m) outside the obstacle's hysteresis disc.
START_GAP = 0.02
START_REACH = 1.0
#: Scenario samples searched for a scenario with random obstacles (fixed ones have one).
RANDOM_SAMPLES = 8


@dataclass(frozen=True)
class Candidate:
    """One decoded point of the search: where the robot starts and what the operator does.

    Attributes:
        family: input family (a key of :data:`FAMILIES`).
        start_kind: "aimed" or "singular".
        vector: the point in the unit cube the optimiser proposed.
        parameters: the family's parameters (deflections, c, or (g, b)).
        sample: index of the scenario sample; ``seed`` is the env seed that draws it.
        seed: env seed of the episode.
        obstacle: index of the obstacle the start is aimed at.
        start: start pose (x, y, theta), or None when the candidate has no start in M_s.
    """

    family: str
    start_kind: str
    vector: tuple[float, ...]
    parameters: tuple[float, ...]
    sample: int
    seed: int
    obstacle: int
    start: tuple[float, float, float] | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "family": self.family,
            "start_kind": self.start_kind,
            "vector": list(self.vector),
            "parameters": list(self.parameters),
            "sample": self.sample,
            "seed": self.seed,
            "obstacle": self.obstacle,
            "start": None if self.start is None else list(self.start),
        }


def concrete_scenario(scenario: Scenario, seed: int, robot_radius: float) -> Scenario:
    """The episode a seed draws from ``scenario``, as a scenario with fixed obstacles and target.

    Random obstacles are drawn by the env's sampler (:meth:`Scenario.sample`); the result keeps
    the bounds and margins and fixes the target the seed drew, so any start can be set on it.
    """
    episode = scenario.sample(seed, robot_radius=robot_radius)
    obstacles = tuple(
        Obstacle(
            float(row[0]),
            float(row[1]),
            float(row[2]) - robot_radius,
            float(row[3]) - robot_radius,
            float(row[4]) - robot_radius,
        )
        for row in episode.obstacles
    )
    return Scenario(
        name=f"{scenario.name}-sample{seed}",
        obstacles=obstacles,
        bounds=scenario.bounds,
        target=episode.target,
        wall_margin=scenario.wall_margin,
        min_target_distance=scenario.min_target_distance,
        description=f"episode drawn from {scenario.name!r} with seed {seed}",
    )


class SearchSpace:
    """Decodes unit-cube points into candidates for one scenario and configuration.

    Args:
        scenario: the scenario searched.
        config: the env configuration (its robot radius inflates the obstacles).
        seed: env seed of the first scenario sample.
        samples: number of scenario samples (seeds ``seed`` ... ``seed + samples - 1``); None
            for RANDOM_SAMPLES with random obstacles, else 1.
    """

    def __init__(
        self, scenario: Scenario, config: EnvConfig, seed: int, samples: int | None = None
    ) -> None:
        self.scenario = scenario
        radius = config.robot.radius
        if samples is None:
            samples = RANDOM_SAMPLES if scenario.random_obstacles else 1
        if not isinstance(samples, int) or samples < 1:
            raise ValueError(f"samples={samples!r} is invalid: must be an integer >= 1")
        self.seeds = [int(seed) + k for k in range(samples)]
        if scenario.random_obstacles:
            self.samples = [concrete_scenario(scenario, s, radius) for s in self.seeds]
        else:
            self.samples = [scenario] * samples
        self.rows = [
            np.array([ob.as_row(radius) for ob in sample.obstacles], dtype=np.float64).reshape(
                -1, 5
            )
            for sample in self.samples
        ]
        self.targets = [(k, j) for k, rows in enumerate(self.rows) for j in range(len(rows))]
        if not self.targets:
            raise ValueError(f"scenario {scenario.name!r} has no obstacle to aim at")

    def dimension(self, family: str, start_kind: str) -> int:
        return START_DIMENSIONS[start_kind] + FAMILIES[family]

    def start_pose(
        self, sample: int, obstacle: int, phi: float, rho_fraction: float, offset: float
    ) -> tuple[float, float, float] | None:
        """A start in M_s on the ray at angle phi from the obstacle's centre, or None."""
        rows = self.rows[sample]
        cx, cy, _, _, r_h = rows[obstacle]
        ux, uy = math.cos(phi), math.sin(phi)
        near = r_h + START_GAP
        far = r_h + START_REACH
        x_min, x_max, y_min, y_max = self.samples[sample].bounds
        margin = self.samples[sample].wall_margin
        for low, high, c, u in ((x_min, x_max, cx, ux), (y_min, y_max, cy, uy)):
            if u > 0:
                far = min(far, (high - margin - c) / u)
            elif u < 0:
                far = min(far, (low + margin - c) / u)
        for k, (ox, oy, _, _, o_h) in enumerate(rows):
            if k == obstacle:
                continue
            # |c + t u - o| = o_h: t^2 + 2 t (u . (c - o)) + |c - o|^2 - o_h^2 = 0
            dx, dy = cx - ox, cy - oy
            half_b = ux * dx + uy * dy
            disc = half_b * half_b - (dx * dx + dy * dy - o_h * o_h)
            if disc <= 0:
                continue
            root = math.sqrt(disc)
            t_in, t_out = -half_b - root, -half_b + root
            if t_in <= near <= t_out:
                return None
            if t_in > near:
                far = min(far, t_in)
        if far < near:
            return None
        rho = near + rho_fraction * (far - near)
        heading = math.atan2(-uy, -ux) + offset
        heading = math.atan2(math.sin(heading), math.cos(heading))
        return (float(cx + rho * ux), float(cy + rho * uy), float(heading))

    def decode(self, family: str, start_kind: str, z: np.ndarray) -> Candidate:
        """The candidate of the unit-cube point ``z``."""
        z = np.clip(np.asarray(z, dtype=np.float64), 0.0, 1.0)
        n_start = START_DIMENSIONS[start_kind]
        index = min(int(z[0] * len(self.targets)), len(self.targets) - 1)
        sample, obstacle = self.targets[index]
        offset = (2.0 * z[3] - 1.0) * HEADING_OFFSET if start_kind == "aimed" else 0.0
        start = self.start_pose(sample, obstacle, 2.0 * math.pi * z[1], float(z[2]), offset)
        return Candidate(
            family=family,
            start_kind=start_kind,
            vector=tuple(float(v) for v in z),
            parameters=family_parameters(family, z[n_start:]),
            sample=sample,
            seed=self.seeds[sample],
            obstacle=obstacle,
            start=start,
        )
