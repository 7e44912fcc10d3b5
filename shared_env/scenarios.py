"""Named scenarios: the paper's set-ups, the overlap cases of Fig. 5/16, and random fields.

A :class:`Scenario` is a value (frozen, hashable, printable, ``to_dict``-able). Each episode is
drawn from it by the compiled sampler :func:`shared_env.sim.kernel.sample_episode`, which fills in
whatever the scenario leaves open (the start pose, the operator's target, randomly placed
obstacles) from the environment's own random stream and adds the robot radius to every obstacle
radius (Sec. 3.1); :meth:`Scenario.sample` runs the same sampler outside an environment.

The paper gives the obstacle radius (0.37 m), the room (5.5 m x 5.5 m) and the starts Z1-Z3 of
Fig. 11, but not r_d, r_h or the obstacle positions; the values chosen here are r_d = 0.9 m and
r_h = 1.1 m (R_m up to 0.82 m is reported inside M_d in Table I, so r_d > 0.82 m), and the
positions below.
"""

from __future__ import annotations

import inspect
import math
import warnings
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from shared_env.config import ScenarioError, is_real_number
from shared_env.sim import layout as L
from shared_env.sim.layout import SP, I, S

#: Obstacle radius of the paper's experiments (Sec. 4.1).
PAPER_RADIUS = 0.37
#: Danger and hysteresis radii chosen for the paper's obstacles (not given in the paper).
PAPER_R_D = 0.9
PAPER_R_H = 1.1
#: Starts of Fig. 11 / Table I: (x, y, theta).
PAPER_STARTS: dict[str, tuple[float, float, float]] = {
    "Z1": (0.785, 0.925, -0.2569),
    "Z2": (0.735, 0.712, -0.2569),
    "Z3": (0.689, 0.502, -0.2569),
}
#: Distance from Z1 to the obstacle centre along Z1's heading (not given in the paper).
PAPER_SINGLE_DISTANCE = 2.0

#: Largest |coordinate| (m) of a workspace bound, obstacle centre, start or target (the
#: observation clamps positions to the same value).
MAX_COORDINATE = 1e4
#: Largest obstacle radius, margin or gap (m).
MAX_RADIUS = 1e3
#: Least obstacle radius and least width (m) of the danger and hysteresis bands r_d - r_o and
#: r_h - r_d: narrower bands vanish in rounding once the robot radius is added, and the theory's
#: bounds (Eq. 28) divide by them.
MIN_BAND = 1e-3
#: Most obstacles sampled per episode (the sampler places each clear of all the others).
MAX_RANDOM_OBSTACLES = 100


class ScenarioWarning(UserWarning):
    """A scenario is valid but probably not what was meant (a target inside an obstacle, an
    obstacle that lies wholly outside the workspace)."""


def _number(name: str, value: Any, low: float, high: float) -> None:
    """ValueError naming ``name`` unless ``value`` is a finite number in [low, high]."""
    if not is_real_number(value) or not math.isfinite(value):
        raise ScenarioError(f"{name}={value!r} is invalid: must be a finite number")
    if not low <= value <= high:
        raise ScenarioError(f"{name}={value!r} is invalid: must lie in [{low:g}, {high:g}]")


def _numbers(name: str, value: Any, size: int, low: float, high: float) -> None:
    """ValueError unless ``value`` is a tuple of ``size`` finite numbers in [low, high]."""
    if not isinstance(value, tuple) or len(value) != size:
        raise ScenarioError(f"{name}={value!r} is invalid: expected a tuple of {size} numbers")
    for item in value:
        _number(name, item, low, high)


@dataclass(frozen=True)
class Obstacle:
    """A circular obstacle: centre, radius r_o, danger radius r_d and hysteresis radius r_h."""

    x: float
    y: float
    r_o: float = PAPER_RADIUS
    r_d: float = PAPER_R_D
    r_h: float = PAPER_R_H

    def validate(self, name: str = "obstacle") -> None:
        """Raise ValueError naming the field when a value is not a finite number within
        :data:`MAX_COORDINATE` / :data:`MAX_RADIUS`, r_o <= 0, r_d <= r_o or r_h <= r_d."""
        for key in ("x", "y"):
            _number(f"{name}.{key}", getattr(self, key), -MAX_COORDINATE, MAX_COORDINATE)
        for key in ("r_o", "r_d", "r_h"):
            _number(f"{name}.{key}", getattr(self, key), -MAX_RADIUS, MAX_RADIUS)
        if self.r_o < MIN_BAND:
            raise ScenarioError(f"{name}.r_o={self.r_o!r} is invalid: must be >= {MIN_BAND:g}")
        if self.r_d < self.r_o + MIN_BAND:
            raise ScenarioError(
                f"{name}.r_d={self.r_d!r} is invalid: must be > r_o={self.r_o!r} "
                f"(by at least {MIN_BAND:g})"
            )
        if self.r_h < self.r_d + MIN_BAND:
            raise ScenarioError(
                f"{name}.r_h={self.r_h!r} is invalid: must be > r_d={self.r_d!r} "
                f"(by at least {MIN_BAND:g})"
            )

    def as_row(self, robot_radius: float = 0.0) -> list[float]:
        """Kernel row (x, y, r_o, r_d, r_h) with the robot radius added to the three radii."""
        return [
            self.x,
            self.y,
            self.r_o + robot_radius,
            self.r_d + robot_radius,
            self.r_h + robot_radius,
        ]


@dataclass(frozen=True)
class Episode:
    """One concrete episode: obstacle rows (radii inflated), start pose, target and bounds."""

    obstacles: np.ndarray
    start: tuple[float, float, float]
    target: tuple[float, float]
    bounds: tuple[float, float, float, float]


@dataclass(frozen=True)
class Scenario:
    """A family of episodes.

    Attributes:
        name: identifier.
        obstacles: fixed obstacles.
        bounds: workspace (x_min, x_max, y_min, y_max); leaving it ends the episode.
        start: fixed start pose (x, y, theta), or None to sample one in M_s.
        target: the operator's fixed target (x, y), or None to sample one.
        random_obstacles: number of extra obstacles sampled per episode.
        radius_range: (min, max) r_o of sampled obstacles.
        danger_margin: r_d - r_o of sampled obstacles.
        hysteresis_margin: r_h - r_d of sampled obstacles.
        wall_margin: sampled starts, targets and obstacles keep this far from the walls.
        min_target_distance: sampled targets lie at least this far from the start.
        obstacle_gap: least free gap between the boundaries of sampled obstacles.
        named_starts: starts selectable by name in ``reset(options={"start": name})``.
        description: one line for listings.
    """

    name: str
    obstacles: tuple[Obstacle, ...] = ()
    bounds: tuple[float, float, float, float] = (0.0, 10.0, 0.0, 10.0)
    start: tuple[float, float, float] | None = None
    target: tuple[float, float] | None = None
    random_obstacles: int = 0
    radius_range: tuple[float, float] = (0.2, 0.5)
    danger_margin: float = 0.5
    hysteresis_margin: float = 0.2
    wall_margin: float = 0.4
    min_target_distance: float = 2.0
    obstacle_gap: float = 0.3
    named_starts: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    description: str = ""

    def __post_init__(self) -> None:
        """Validate every field (ValueError naming the scenario, the field and the value) and
        warn (:class:`ScenarioWarning`) about a fixed target inside an obstacle or an obstacle
        wholly outside the workspace."""
        prefix = f"scenario {self.name!r}: "
        try:
            self._validate()
        except ValueError as error:
            raise ScenarioError(prefix + str(error)) from None
        target = self.target
        for j, ob in enumerate(self.obstacles):
            if target is not None and math.dist(target, (ob.x, ob.y)) < ob.r_o:
                warnings.warn(
                    f"{prefix}target={target!r} lies inside obstacles[{j}] (d < r_o={ob.r_o!r}): "
                    "it cannot be reached",
                    ScenarioWarning,
                    stacklevel=3,
                )
            x_min, x_max, y_min, y_max = self.bounds
            nearest = (min(max(ob.x, x_min), x_max), min(max(ob.y, y_min), y_max))
            if math.dist(nearest, (ob.x, ob.y)) >= ob.r_o:
                warnings.warn(
                    f"{prefix}obstacles[{j}] at ({ob.x!r}, {ob.y!r}) lies wholly outside "
                    f"bounds={self.bounds!r}",
                    ScenarioWarning,
                    stacklevel=3,
                )

    def _validate(self) -> None:
        if not isinstance(self.name, str):
            raise ScenarioError(f"name={self.name!r} is invalid: must be a string")
        if not isinstance(self.description, str):
            raise ScenarioError(f"description={self.description!r} is invalid: must be a string")
        if not isinstance(self.obstacles, tuple) or not all(
            isinstance(ob, Obstacle) for ob in self.obstacles
        ):
            raise ScenarioError(f"obstacles={self.obstacles!r} is invalid: expected Obstacles")
        for j, obstacle in enumerate(self.obstacles):
            obstacle.validate(f"obstacles[{j}]")
        _numbers("bounds", self.bounds, 4, -MAX_COORDINATE, MAX_COORDINATE)
        x_min, x_max, y_min, y_max = self.bounds
        if not (x_min < x_max and y_min < y_max):
            raise ScenarioError(
                f"bounds={self.bounds!r} is invalid: expected x_min < x_max and y_min < y_max"
            )
        if (
            isinstance(self.random_obstacles, bool)
            or not isinstance(self.random_obstacles, int)
            or not 0 <= self.random_obstacles <= MAX_RANDOM_OBSTACLES
        ):
            raise ScenarioError(
                f"random_obstacles={self.random_obstacles!r} is invalid: must be an integer in "
                f"[0, {MAX_RANDOM_OBSTACLES}]"
            )
        _numbers("radius_range", self.radius_range, 2, 0.0, MAX_RADIUS)
        low, high = self.radius_range
        if not MIN_BAND <= low <= high:
            raise ScenarioError(
                f"radius_range={self.radius_range!r} is invalid: "
                f"expected {MIN_BAND:g} <= min <= max"
            )
        for key in ("danger_margin", "hysteresis_margin"):
            value = getattr(self, key)
            _number(key, value, 0.0, MAX_RADIUS)
            if value < MIN_BAND:
                raise ScenarioError(f"{key}={value!r} is invalid: must be >= {MIN_BAND:g}")
        for key in ("wall_margin", "min_target_distance", "obstacle_gap"):
            _number(key, getattr(self, key), 0.0, MAX_RADIUS)
        spare = min(x_max - x_min, y_max - y_min) - 2 * self.wall_margin
        if spare <= (2 * high if self.random_obstacles else 0.0):
            raise ScenarioError(
                f"bounds={self.bounds!r} leave no room inside wall_margin={self.wall_margin!r}"
            )
        if self.start is not None:
            self._check_pose("start", self.start)
        if self.target is not None:
            self._check_point("target", self.target)
        if not isinstance(self.named_starts, tuple):
            raise ScenarioError(f"named_starts={self.named_starts!r} is invalid: expected a tuple")
        for entry in self.named_starts:
            if not (isinstance(entry, tuple) and len(entry) == 2 and isinstance(entry[0], str)):
                raise ScenarioError(
                    f"named_starts entry {entry!r} is invalid: expected (name, (x, y, theta))"
                )
            self._check_pose(f"named_starts[{entry[0]!r}]", entry[1])

    def _check_point(self, name: str, point: Any) -> None:
        """ValueError unless ``point`` is a finite (x, y) inside the workspace."""
        _numbers(name, point, 2, -MAX_COORDINATE, MAX_COORDINATE)
        x_min, x_max, y_min, y_max = self.bounds
        if not (x_min <= point[0] <= x_max and y_min <= point[1] <= y_max):
            raise ScenarioError(
                f"{name}={point!r} is invalid: it lies outside bounds={self.bounds!r}"
            )

    def _check_pose(self, name: str, pose: Any) -> None:
        """ValueError unless ``pose`` is a finite (x, y, theta) with (x, y) in the workspace."""
        _numbers(name, pose, 3, -MAX_COORDINATE, MAX_COORDINATE)
        self._check_point(name, pose[:2])

    @property
    def max_obstacles(self) -> int:
        """Largest number of obstacles an episode of this scenario can have."""
        return len(self.obstacles) + self.random_obstacles

    def with_start(self, start: str | tuple[float, float, float] | None) -> Scenario:
        """A copy with a fixed start (a pose, or a name from ``named_starts``)."""
        return replace(self, start=self.resolve_start(start))

    def resolve_start(self, start: Any) -> tuple[float, float, float] | None:
        """A start pose from a pose or one of ``named_starts``; ValueError naming it otherwise."""
        if start is None:
            return None
        if isinstance(start, str):
            names = dict(self.named_starts)
            if start not in names:
                raise ScenarioError(
                    f"start={start!r} is invalid for scenario {self.name!r}: "
                    f"named starts are {sorted(names)}"
                )
            return names[start]
        values = _float_tuple(start)
        if values is None or len(values) != 3 or not all(math.isfinite(v) for v in values):
            raise ScenarioError(f"start={start!r} is invalid: expected finite (x, y, theta)")
        return values  # type: ignore[return-value]

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form, for files next to results."""
        return asdict(self)

    @classmethod
    def from_file(cls, path: str | Path) -> Scenario:
        """A scenario from a ``.toml``, ``.yaml``/``.yml`` or ``.json`` file (see ``scenarios/``).

        The file holds the fields of :class:`Scenario` at its top level (``name``, ``bounds``,
        ``[[obstacles]]`` tables, ``start``, ``target``, the sampling settings); a field left
        out takes its default. A missing or unreadable file, a syntax error, an unknown key and
        an invalid value raise ValueError naming the file.
        """
        from shared_env.scenario_files import read_scenario_file

        return scenario_from_mapping(read_scenario_file(path), source=str(path))

    def to_file(self, path: str | Path) -> Path:
        """Write the scenario as ``.toml``, ``.yaml``/``.yml`` or ``.json`` (by the suffix),
        atomically; :meth:`from_file` reads it back equal."""
        from shared_env.scenario_files import write_scenario_file

        return write_scenario_file(self.to_dict(), path)

    # --- sampling ------------------------------------------------------------------------------
    def write_spec(
        self,
        spec_row: np.ndarray,
        fixed_rows: np.ndarray,
        robot_radius: float = 0.0,
        start: Any = None,
        target: Any = None,
    ) -> None:
        """Write this scenario (with per-episode ``start``/``target`` overrides) for the kernel.

        Args:
            spec_row: one row of the kernel's episode specification (``shared_env.sim.layout.SP``).
            fixed_rows: array (>= len(obstacles), 5) receiving the fixed obstacles (radii as
                given; the kernel adds the robot radius).
            robot_radius: added to every obstacle radius (Sec. 3.1).
            start, target: overrides for this episode (a pose or start name; a point).
        """
        start_pose = self.resolve_start(start) if start is not None else self.start
        target_point = _as_point(target, "target") if target is not None else self.target
        if start is not None and start_pose is not None:
            self._check_pose("start", start_pose)
        if target is not None:
            self._check_point("target", target_point)
        spec_row[:] = 0.0
        spec_row[SP.XMIN : SP.YMAX + 1] = self.bounds
        spec_row[SP.WALL] = self.wall_margin
        spec_row[SP.MIN_TARGET] = self.min_target_distance
        if start_pose is not None:
            spec_row[SP.HAS_START] = 1.0
            spec_row[SP.START_X : SP.START_THETA + 1] = start_pose
        if target_point is not None:
            spec_row[SP.HAS_TARGET] = 1.0
            spec_row[SP.TARGET_X : SP.TARGET_Y + 1] = target_point
        spec_row[SP.N_FIXED] = len(self.obstacles)
        spec_row[SP.N_RANDOM] = self.random_obstacles
        spec_row[SP.R_MIN], spec_row[SP.R_MAX] = self.radius_range
        spec_row[SP.DANGER_MARGIN] = self.danger_margin
        spec_row[SP.HYSTERESIS_MARGIN] = self.hysteresis_margin
        spec_row[SP.INFLATE] = robot_radius
        spec_row[SP.GAP] = self.obstacle_gap
        for j, ob in enumerate(self.obstacles):
            fixed_rows[j] = (ob.x, ob.y, ob.r_o, ob.r_d, ob.r_h)

    def sample(
        self,
        rng: np.random.Generator | int | None = None,
        robot_radius: float = 0.0,
        start: Any = None,
        target: Any = None,
    ) -> Episode:
        """Draw one episode outside an environment, with the kernel's sampler.

        ``rng`` (a Generator or a seed) seeds the kernel stream, so the same seed gives the same
        episode as the first episode of an environment reset with that seed.
        """
        generator = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        from shared_env.sim import kernel as K

        a = K.allocate(1, self.max_obstacles, 2, 0)
        self.write_spec(a.spec[0], a.fixed[0], robot_radius, start, target)
        a.rng[0] = np.uint64(generator.integers(0, 2**63))
        status = K.sample_episode(0, a)
        raise_for_status(status, self, a.spec[0])
        return episode_from_arrays(a.fstate[0], a.obstacles[0], int(a.istate[0, I.N_OBSTACLES]))


def episode_from_arrays(
    fstate_row: np.ndarray, obstacle_rows: np.ndarray, n_obstacles: int
) -> Episode:
    """The Episode held in one env's kernel rows (start = the pose at reset)."""
    return Episode(
        obstacles=obstacle_rows[:n_obstacles].copy(),
        start=(float(fstate_row[S.X]), float(fstate_row[S.Y]), float(fstate_row[S.THETA])),
        target=(float(fstate_row[S.TARGET_X]), float(fstate_row[S.TARGET_Y])),
        bounds=(
            float(fstate_row[S.XMIN]),
            float(fstate_row[S.XMAX]),
            float(fstate_row[S.YMIN]),
            float(fstate_row[S.YMAX]),
        ),
    )


def raise_for_status(status: int, scenario: Scenario, spec_row: np.ndarray) -> None:
    """Turn a kernel sampling status into a :class:`~shared_env.config.ScenarioError` (a
    ValueError) that names the scenario and what failed."""
    if status == L.STATUS_OK:
        return
    if status == L.STATUS_START_INSIDE:
        start = tuple(float(v) for v in spec_row[SP.START_X : SP.START_THETA + 1])
        raise ScenarioError(f"start={start!r} is invalid: it lies inside an obstacle (d < r_o)")
    what = {
        L.STATUS_NO_START: "no start in the safe set M_s",
        L.STATUS_NO_TARGET: "no target clear of the obstacles' danger sets",
        L.STATUS_NO_OBSTACLE: "no place for a random obstacle clear of start, target and others",
    }[status]
    raise ScenarioError(
        f"scenario {scenario.name!r}: found {what} in {L.MAX_ATTEMPTS} attempts; "
        "enlarge the bounds or reduce the obstacles"
    )


def _float_tuple(value: Any) -> tuple[float, ...] | None:
    """The real numbers in ``value`` as floats, or None if it holds anything else."""
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):
        return None
    if array.dtype.kind not in "iuf" or array.ndim > 1:
        return None
    return tuple(float(v) for v in array.astype(np.float64).ravel())


def _as_point(value: Any, name: str) -> tuple[float, float]:
    values = _float_tuple(value)
    if values is None or len(values) != 2 or not all(math.isfinite(v) for v in values):
        raise ScenarioError(f"{name}={value!r} is invalid: expected finite (x, y)")
    return values  # type: ignore[return-value]


# --- the named scenarios ---------------------------------------------------------------------


def paper_single(start: str | tuple[float, float, float] = "Z1") -> Scenario:
    """One obstacle of radius 0.37 m; Z1 lies on the singular line aimed at its centre."""
    z1x, z1y, heading = PAPER_STARTS["Z1"]
    cx = z1x + PAPER_SINGLE_DISTANCE * math.cos(heading)
    cy = z1y + PAPER_SINGLE_DISTANCE * math.sin(heading)
    base = Scenario(
        name="paper-single",
        obstacles=(Obstacle(cx, cy),),
        bounds=(-1.0, 6.5, -3.0, 3.5),
        target=(z1x + 4.5 * math.cos(heading), z1y + 4.5 * math.sin(heading)),
        named_starts=tuple(PAPER_STARTS.items()),
        description="one obstacle (r_o 0.37 m), the paper's starts Z1/Z2/Z3 (Fig. 11, Table I)",
    )
    return base.with_start(start)


def paper_room() -> Scenario:
    """The 5.5 m x 5.5 m room with three obstacles of radius 0.37 m (Sec. 4.1, Fig. 6)."""
    return Scenario(
        name="paper-room",
        obstacles=(Obstacle(1.4, 4.0), Obstacle(4.1, 3.9), Obstacle(2.7, 1.5)),
        bounds=(0.0, 5.5, 0.0, 5.5),
        wall_margin=0.3,
        min_target_distance=2.0,
        description="5.5 m x 5.5 m room, three obstacles (r_o 0.37 m), sampled start and target",
    )


def _overlap(name: str, separation: float, description: str) -> Scenario:
    half = 0.5 * separation
    return Scenario(
        name=name,
        obstacles=(Obstacle(3.0, 2.0 + half), Obstacle(3.0, 2.0 - half)),
        bounds=(0.0, 6.5, -1.5, 5.5),
        start=(0.5, 2.1, 0.0),
        target=(6.0, 2.0),
        description=description,
    )


def overlap_hysteresis() -> Scenario:
    """Two obstacles whose hysteresis sets overlap, danger sets apart (Fig. 5b, 16a).

    The centres are r_h + r_d + 0.1 m apart (so M_h1 meets M_h2 but not M_d2), the second one
    45 degrees below and beyond the first. Heading east, the robot enters M_d1, and with the
    field of obstacle 1 on it crosses the lens M_h1 and M_h2 share; it then enters M_d2 and the
    field switches to obstacle 2. At that switch it has left M_h1: with these radii no point of
    M_h1 lies in M_d2, which is what separates this case from Fig. 5c.
    """
    separation = PAPER_R_H + PAPER_R_D + 0.1
    step = separation / math.sqrt(2.0)
    return Scenario(
        name="overlap-hysteresis",
        obstacles=(Obstacle(3.0, 3.0), Obstacle(3.0 + step, 3.0 - step)),
        bounds=(0.0, 7.5, -1.5, 5.5),
        start=(0.5, 2.2, 0.0),
        target=(7.0, 2.0),
        description="M_h1 and M_h2 overlap (Fig. 16a)",
    )


def overlap_hysteresis_danger() -> Scenario:
    """One obstacle's hysteresis set overlaps the other's danger set (Fig. 5c, 16b)."""
    separation = 2 * PAPER_R_D + 0.1
    return _overlap("overlap-hysteresis-danger", separation, "M_h1 overlaps M_d2 (Fig. 16b)")


def overlap_danger() -> Scenario:
    """Two obstacles whose danger sets overlap (Fig. 5d, 16c)."""
    separation = 2 * PAPER_R_D - 0.3
    return _overlap("overlap-danger", separation, "M_d1 and M_d2 overlap (Fig. 16c)")


def random_field(
    n_obstacles: int = 6, size: float = 10.0, radius_range: tuple[float, float] = (0.2, 0.5)
) -> Scenario:
    """``n_obstacles`` obstacles sampled per episode clear of the start and the target."""
    return Scenario(
        name="random",
        bounds=(0.0, size, 0.0, size),
        random_obstacles=n_obstacles,
        radius_range=radius_range,
        min_target_distance=0.4 * size,
        description=f"{n_obstacles} random obstacles in a {size:g} m square, sampled per episode",
    )


SCENARIOS: dict[str, Callable[..., Scenario]] = {
    "paper-single": paper_single,
    "paper-room": paper_room,
    "overlap-hysteresis": overlap_hysteresis,
    "overlap-hysteresis-danger": overlap_hysteresis_danger,
    "overlap-danger": overlap_danger,
    "random": random_field,
}


def list_scenarios() -> dict[str, str]:
    """Names of the built-in scenarios with a one-line description."""
    return {name: factory().description for name, factory in SCENARIOS.items()}


#: Suffixes of scenario files (:meth:`Scenario.from_file`).
SCENARIO_FILE_SUFFIXES = (".toml", ".yaml", ".yml", ".json")


def is_scenario_file(name: Any) -> bool:
    """Whether ``name`` is a path (str or Path) with a scenario file's suffix."""
    return isinstance(name, (str, Path)) and Path(name).suffix.lower() in SCENARIO_FILE_SUFFIXES


def make_scenario(name: str | Path | Scenario | Mapping[str, Any], **kwargs: Any) -> Scenario:
    """A built-in scenario by name (keyword arguments go to its factory), a scenario file
    (``room.toml``, ``room.yaml``, ``room.json``: :meth:`Scenario.from_file`), the mapping of
    :meth:`Scenario.to_dict` (as ``EnvSpec.to_json`` stores it), or a Scenario as is.

    A name or file may end in ``:start``, one of its named starts (``"paper-single:Z2"``,
    ``"room.toml:Z1"``; :meth:`Scenario.with_start`)."""
    if isinstance(name, str) and not is_scenario_file(name) and ":" in name:
        head, _, start = name.rpartition(":")
        if is_scenario_file(head) or head in SCENARIOS:
            return make_scenario(head, **kwargs).with_start(start)
    if not isinstance(name, str) or is_scenario_file(name):
        if kwargs:
            raise ScenarioError("make_scenario: keyword arguments only apply to a scenario name")
        if isinstance(name, Scenario):
            return name
        if isinstance(name, Mapping):
            return scenario_from_mapping(name)
        if is_scenario_file(name):
            return Scenario.from_file(name)
    if not isinstance(name, str) or name not in SCENARIOS:
        raise ScenarioError(
            f"scenario={name!r} is invalid: known scenarios are {sorted(SCENARIOS)}, or give a "
            f"scenario file ({'/'.join(SCENARIO_FILE_SUFFIXES)})"
        )
    factory = SCENARIOS[name]
    taken = inspect.signature(factory).parameters
    for key in kwargs:
        if key not in taken:
            raise ScenarioError(
                f"scenario {name!r} takes no argument {key!r} (it takes {sorted(taken)})"
            )
    return factory(**kwargs)


def scenario_from_mapping(data: Mapping[str, Any], source: str | None = None) -> Scenario:
    """Inverse of :meth:`Scenario.to_dict`; ValueError naming what is wrong in ``data`` (and
    the file ``source`` it was read from, if given)."""
    if source is None:
        return _scenario_from_mapping(data)
    try:
        return _scenario_from_mapping(data)
    except (TypeError, ValueError) as error:
        raise ScenarioError(f"scenario file {source!r}: {error}") from None


def _scenario_from_mapping(data: Mapping[str, Any]) -> Scenario:
    if not isinstance(data, Mapping):
        raise ScenarioError(f"scenario={data!r} is invalid: expected a mapping of its fields")
    known = {f.name for f in fields(Scenario)}
    unknown = sorted(str(key) for key in data if key not in known)
    if unknown:
        raise ScenarioError(f"scenario keys {unknown} are invalid: known keys are {sorted(known)}")
    if "name" not in data:
        raise ScenarioError("scenario is invalid: it has no 'name'")
    data = dict(data)
    obstacles = data.get("obstacles", ())
    if not isinstance(obstacles, (list, tuple)):
        raise ScenarioError(f"scenario obstacles={obstacles!r} is invalid: expected a list")
    rows = []
    obstacle_keys = {f.name for f in fields(Obstacle)}
    for j, ob in enumerate(obstacles):
        if not isinstance(ob, Mapping) or not set(ob) <= obstacle_keys or not {"x", "y"} <= set(ob):
            raise ScenarioError(
                f"scenario obstacles[{j}]={ob!r} is invalid: expected a mapping of "
                f"{sorted(obstacle_keys)}"
            )
        rows.append(Obstacle(**ob))
    data["obstacles"] = tuple(rows)
    for key in ("bounds", "radius_range", "start", "target"):
        value = data.get(key)
        if value is None and key in ("start", "target"):
            continue
        if key in data:
            if not isinstance(value, (list, tuple)):
                raise ScenarioError(f"scenario {key}={value!r} is invalid: expected a list")
            data[key] = tuple(value)
    named = data.get("named_starts", ())
    if not isinstance(named, (list, tuple)) or not all(
        isinstance(entry, (list, tuple)) and len(entry) == 2 and isinstance(entry[1], (list, tuple))
        for entry in named
    ):
        raise ScenarioError(
            f"scenario named_starts={named!r} is invalid: expected [name, [x, y, theta]] pairs"
        )
    data["named_starts"] = tuple((entry[0], tuple(entry[1])) for entry in named)
    return Scenario(**data)
