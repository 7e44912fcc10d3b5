"""Typed, validated configuration of SharedControl-v1.

A configuration is plain data: frozen dataclasses that can be built from a nested mapping, saved
as JSON/TOML/YAML, hashed and printed. Overrides are given as a nested mapping
(``{"controller": {"k_a1": 0.7}}``), as dotted keys (``{"controller.k_a1": 0.7}``) or, since every
leaf name is unique, by the leaf name alone (``{"k_a1": 0.7}``). Unknown keys and impossible
values raise :class:`ConfigError` (a ``ValueError``) naming the field and the value.

Defaults and their sources (Ton, Kan & Mehta 2017, "the paper"):

=====================  ========  ==========================================================
key                    default   source
=====================  ========  ==========================================================
dt                     0.05 s    not given in the paper; 20 Hz, see the README
U_h                    2 rad/s   Sec. 4.2 (U_h = 2)
robot.v                0.3 m/s   Sec. 4.1 (measured forward speed of the iRobot Create)
robot.omega_max        inf       the paper's model has no rate limit (Eq. 1)
controller.k_a1        1.5       Table II range 0.3-1.7 (1.5 gave the largest R_m)
controller.k_a2        1.2       Table III value; strictly above U_h/2 (Eq. 23)
controller.alpha       0.5       0 < alpha < 1 (Lemma 1); not given in the paper
controller.beta        1.0       Tables I-III
controller.gamma       1.0       Tables I-III
controller.eps         0.1       "small constant" of Eq. (15), (16); not given in the paper
=====================  ========  ==========================================================
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

import numpy as np


class ConfigError(ValueError):
    """A configuration key or value is invalid; the message names the field and the value."""


class ScenarioError(ConfigError):
    """A scenario is invalid, or cannot produce an episode (no start, target or obstacle found
    in the sampling attempts, a start inside an obstacle); the message names the scenario's
    field, or the scenario and what failed."""


#: Physical ranges of the configuration. They are wide (far beyond any robot this models) and
#: exist so that no value can overflow the kernel's arithmetic, exhaust memory or stall a loop.
MIN_DT = 1e-4  # s
#: Least value of the fields that must be > 0 (speeds, U_h, gains, eps, horizons, radii):
#: smaller ones vanish in the divisions of the theory (Eq. 23-28) and of the controller.
MIN_POSITIVE = 1e-6
#: alpha of Eq. (12) lies in [MIN_ALPHA, 1 - MIN_ALPHA] (0 < alpha < 1, Lemma 1).
MIN_ALPHA = 1e-3
MAX_DT = 1.0  # s
MAX_SPEED = 10.0  # m/s
MAX_RATE = 1e3  # rad/s (U_h, omega_max)
MAX_DISTANCE = 100.0  # m (radius, noise, clearances, target radius)
MAX_TIME = 1e3  # s (goal horizon)
MAX_TIME_CONSTANT = 100.0  # s (actuator lag)
MAX_GAIN = 1e3  # k_a1, k_a2, beta, gamma
MAX_EPS = 10.0
MAX_HISTORY = 1000  # stored positions of the goal point
MAX_STEPS = 10**7
MAX_OBSTACLES_OBSERVED = 64
MAX_REWARD_WEIGHT = 1e6


def _require(condition: bool, name: str, value: Any, rule: str) -> None:
    if not condition:
        raise ConfigError(f"{name}={value!r} is invalid: {rule}")


def is_real_number(value: Any) -> bool:
    """A real number that is not a bool (True and False are not numbers here)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _finite(name: str, value: float) -> None:
    _require(is_real_number(value) and math.isfinite(value), name, value, "must be a finite number")


def _in_range(name: str, value: float, low: float, high: float) -> None:
    """A finite number in [low, high]; ConfigError otherwise."""
    _finite(name, value)
    _require(low <= value <= high, name, value, f"must lie in [{low:g}, {high:g}]")


def _integer(name: str, value: Any, low: int, high: int) -> None:
    """An integer (not a bool) in [low, high]; ConfigError otherwise."""
    _require(
        isinstance(value, int) and not isinstance(value, bool) and low <= value <= high,
        name,
        value,
        f"must be an integer in [{low}, {high}]",
    )


@dataclass(frozen=True)
class RobotConfig:
    """The plant (Eq. 1) and what the ideal model lacks.

    Attributes:
        v: forward speed (m/s), constant unless ``speed_noise`` > 0.
        v_max: upper bound on the speed (m/s) used by the theory (Eq. 28); ``None`` means ``v``.
        speed_noise: std (m/s) of a per-step Gaussian speed perturbation, clipped to [0, v_max].
        omega_max: bound on |omega| (rad/s); ``inf`` is the paper's unbounded model.
        actuator_tau: time constant (s) of a first-order lag on omega; 0 is none.
        position_noise: std (m) of Gaussian noise on the position the filter measures.
        heading_noise: std (rad) of Gaussian noise on the heading the filter measures.
        radius: robot radius (m), added to r_o, r_d and r_h of every obstacle (Sec. 3.1).
    """

    v: float = 0.3
    v_max: float | None = None
    speed_noise: float = 0.0
    omega_max: float = math.inf
    actuator_tau: float = 0.0
    position_noise: float = 0.0
    heading_noise: float = 0.0
    radius: float = 0.0

    def __post_init__(self) -> None:
        _in_range("robot.v", self.v, MIN_POSITIVE, MAX_SPEED)
        if self.v_max is not None:
            _in_range("robot.v_max", self.v_max, MIN_POSITIVE, MAX_SPEED)
            _require(self.v_max >= self.v, "robot.v_max", self.v_max, f"must be >= v={self.v}")
        _in_range("robot.speed_noise", self.speed_noise, 0.0, MAX_SPEED)
        _in_range("robot.actuator_tau", self.actuator_tau, 0.0, MAX_TIME_CONSTANT)
        _in_range("robot.position_noise", self.position_noise, 0.0, MAX_DISTANCE)
        _in_range("robot.heading_noise", self.heading_noise, 0.0, 2 * math.pi)
        _in_range("robot.radius", self.radius, 0.0, MAX_DISTANCE)
        _require(
            is_real_number(self.omega_max)
            and not math.isnan(self.omega_max)
            and self.omega_max >= MIN_POSITIVE
            and (math.isinf(self.omega_max) or self.omega_max <= MAX_RATE),
            "robot.omega_max",
            self.omega_max,
            f"must be a number in [{MIN_POSITIVE:g}, {MAX_RATE:g}] or inf for no limit",
        )

    @property
    def speed_bound(self) -> float:
        """v_max if given, else v (the bound the theory uses)."""
        return self.v if self.v_max is None else self.v_max


@dataclass(frozen=True)
class ControllerConfig:
    """Gains of the shared controller (Eq. 12, 15, 16) and its goal-point memory (Sec. 3.3).

    Attributes:
        k_a1: sliding-mode gain of Eq. (12) (> 0).
        k_a2: robust gain of Eq. (12) (>= 0); Eq. (23) asks k_a2 > U_h/2.
        alpha: exponent of Eq. (12), 0 < alpha < 1 for finite-time convergence.
        beta: steepness of k_s1 (Eq. 15).
        gamma: steepness of k_s2 (Eq. 16).
        eps: offset of Eq. (15); tanh(eps) is the least allocation inside M_d.
        history: number m of stored positions used for the goal point.
        goal_degree: degree of the extrapolating polynomial (1 to 3).
        goal_horizon: how far ahead (s) the polynomial is evaluated.
        goal_clearance: the goal lies at least this far (m) outside every hysteresis disc, so
            the robot does not reach the field's sink while the field is on (Sec. 3.3).
        singular_offset: heading offset phi (rad) added to theta_d inside the band around the
            singular line beyond the obstacle (the saddle's stable manifold), toward the side
            latched on entering the band; 0 disables it (docs/deviations.md). An operator who
            resists it is adversarial by Eq. (12)'s test, so Eq. (23) makes it win.
        singular_band: half-width (m) of the band around the singular line where it acts.
        step_guard: keep the discrete-time step guard on (docs/guarantees.md): a rate whose
            exact arc over dt would leave the robot without a clear turning circle is replaced
            by the nearest admissible one.
    """

    k_a1: float = 1.5
    k_a2: float = 1.2
    alpha: float = 0.5
    beta: float = 1.0
    gamma: float = 1.0
    eps: float = 0.1
    history: int = 10
    goal_degree: int = 1
    goal_horizon: float = 6.0
    goal_clearance: float = 0.5
    singular_offset: float = 0.5
    singular_band: float = 0.02
    step_guard: bool = True

    def __post_init__(self) -> None:
        _in_range("controller.k_a1", self.k_a1, MIN_POSITIVE, MAX_GAIN)
        _in_range("controller.k_a2", self.k_a2, 0.0, MAX_GAIN)
        _in_range("controller.alpha", self.alpha, MIN_ALPHA, 1.0 - MIN_ALPHA)
        for name in ("beta", "gamma"):
            _in_range(f"controller.{name}", getattr(self, name), MIN_POSITIVE, MAX_GAIN)
        _in_range("controller.eps", self.eps, MIN_POSITIVE, MAX_EPS)
        _integer("controller.history", self.history, 2, MAX_HISTORY)
        _integer("controller.goal_degree", self.goal_degree, 1, 3)
        _in_range("controller.goal_horizon", self.goal_horizon, MIN_POSITIVE, MAX_TIME)
        _in_range("controller.goal_clearance", self.goal_clearance, 0.0, MAX_DISTANCE)
        _in_range("controller.singular_offset", self.singular_offset, 0.0, math.pi / 2)
        _in_range("controller.singular_band", self.singular_band, 0.0, MAX_DISTANCE)
        _require(
            isinstance(self.step_guard, (bool, np.bool_)),
            "controller.step_guard",
            self.step_guard,
            "must be true or false",
        )


#: Named robot profiles: ``config={"robot": "irobot-create"}`` (or ``{"robot": {"profile": ...}}``
#: with further overrides) starts from one of these instead of the ideal point robot.
#: iRobot Create: wheel speeds up to 0.5 m/s on a 0.26 m track, so keeping v = 0.3 m/s leaves
#: |omega| <= 2 (0.5 - 0.3) / 0.26 = 1.54 rad/s; body radius 0.17 m (docs/deviations.md).
#: paper-robot: the robot part of the setting that comes closest to the R_m of the paper's
#: Tables I-III, found by a search (shared_env.analysis.reproduction, docs/reproduction.md); use
#: it with that setting's r_d = 1.250 m, r_h = 1.401 m, dt = 0.0848 s, singular_offset = 0.569
#: and step_guard off (``reproduction.PAPER_ROBOT_SETTING.config()``).
ROBOT_PROFILES: dict[str, dict[str, float]] = {
    "ideal": {},
    "irobot-create": {"v": 0.3, "v_max": 0.5, "omega_max": 1.54, "radius": 0.17},
    "paper-robot": {
        "radius": 0.0249109,
        "omega_max": 3.38365,
        "actuator_tau": 0.234449,
        "heading_noise": 0.0554091,
    },
}

RewardKind = Literal["operator", "adversary"]


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the named reward terms (each term is reported in ``info["reward_terms"]``).

    Attributes:
        kind: "operator" (reach the target) or "adversary" (close on obstacles and collide).
        progress: per metre of reduced distance to the target ("operator").
        reach: bonus on reaching the target ("operator").
        collision: penalty ("operator") or bonus ("adversary") on collision.
        out_of_bounds: penalty on leaving the workspace (both kinds).
        time: cost per second of episode (both kinds).
        intervention: weight of the intervention penalty on (omega - u_h)^2, per second.
        closing: per metre of reduced clearance to the nearest obstacle ("adversary").
    """

    kind: RewardKind = "operator"
    progress: float = 1.0
    reach: float = 10.0
    collision: float = 10.0
    out_of_bounds: float = 5.0
    time: float = 0.1
    intervention: float = 0.0
    closing: float = 1.0

    def __post_init__(self) -> None:
        _require(
            isinstance(self.kind, str) and self.kind in ("operator", "adversary"),
            "reward.kind",
            self.kind,
            "must be 'operator' or 'adversary' (pass a callable as reward= for your own)",
        )
        for f in fields(self):
            if f.name != "kind":
                _in_range(f"reward.{f.name}", getattr(self, f.name), 0.0, MAX_REWARD_WEIGHT)


GuaranteePolicy = Literal["warn", "raise", "ignore"]

_GROUP_TYPES: dict[str, type] = {
    "robot": RobotConfig,
    "controller": ControllerConfig,
    "reward": RewardConfig,
}


@dataclass(frozen=True)
class EnvConfig:
    """The whole configuration of SharedControl-v1.

    Attributes:
        dt: control period (s); the filter's output is held over it.
        U_h: bound on the operator's rate |u_h| (rad/s); u_h = U_h * action.
        max_steps: steps before truncation.
        target_radius: distance (m) to the operator's target that counts as reached.
        obstacles_observed: number K of nearest obstacles in the observation.
        cost_margin: the safety cost ``info["cost"]`` (Safety-Gymnasium's convention) is 1.0
            on a step whose least clearance along the arc is below this (m), else 0.0; the
            default 0 counts collision steps only.
        guarantees: what to do when the gains void the paper's guarantees: "warn", "raise"
            or "ignore" (see :func:`shared_env.model.theory.check_guarantees`).
        terminate_on_collision: end the episode on contact (d < r_o along a step's arc);
            False keeps stepping through the obstacle, with ``info["collision"]`` True on every
            contact step and the penetration in ``info["step_clearance"]`` < 0, so that R_m
            (Eq. 29) below r_o (Table II) can be measured.
        robot, controller, reward: the groups above.
    """

    dt: float = 0.05
    U_h: float = 2.0
    max_steps: int = 1200
    target_radius: float = 0.25
    obstacles_observed: int = 3
    cost_margin: float = 0.0
    guarantees: GuaranteePolicy = "warn"
    terminate_on_collision: bool = True
    robot: RobotConfig = field(default_factory=RobotConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        _in_range("dt", self.dt, MIN_DT, MAX_DT)
        _in_range("U_h", self.U_h, MIN_POSITIVE, MAX_RATE)
        _integer("max_steps", self.max_steps, 1, MAX_STEPS)
        _in_range("target_radius", self.target_radius, MIN_POSITIVE, MAX_DISTANCE)
        _integer("obstacles_observed", self.obstacles_observed, 0, MAX_OBSTACLES_OBSERVED)
        _in_range("cost_margin", self.cost_margin, 0.0, MAX_DISTANCE)
        _require(
            isinstance(self.guarantees, str) and self.guarantees in ("warn", "raise", "ignore"),
            "guarantees",
            self.guarantees,
            "must be 'warn', 'raise' or 'ignore'",
        )
        _require(
            isinstance(self.terminate_on_collision, (bool, np.bool_)),
            "terminate_on_collision",
            self.terminate_on_collision,
            "must be true or false",
        )
        for name, cls in _GROUP_TYPES.items():
            _require(
                isinstance(getattr(self, name), cls),
                name,
                getattr(self, name),
                f"must be a {cls.__name__}",
            )

    # --- building and changing ---------------------------------------------------------------
    @classmethod
    def from_mapping(cls, overrides: Mapping[str, Any] | None = None) -> EnvConfig:
        """The default configuration with ``overrides`` applied (see :func:`apply_overrides`)."""
        return apply_overrides(cls(), overrides or {})

    def replace(self, overrides: Mapping[str, Any]) -> EnvConfig:
        """A copy with ``overrides`` applied."""
        return apply_overrides(self, overrides)

    def to_dict(self) -> dict[str, Any]:
        """Nested plain-data form (inf written as the string "inf" so it survives JSON)."""
        return _encode(dataclasses.asdict(self))

    def to_json(self) -> str:
        """JSON text of :meth:`to_dict`."""
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)


_GROUPS = _GROUP_TYPES


def _leaf_paths() -> dict[str, str]:
    """Map each unique leaf name to its dotted path (e.g. "k_a1" -> "controller.k_a1")."""
    paths: dict[str, str] = {}
    for f in fields(EnvConfig):
        if f.name in _GROUPS:
            for sub in fields(_GROUPS[f.name]):
                paths[sub.name] = f"{f.name}.{sub.name}"
        else:
            paths[f.name] = f.name
    return paths


LEAF_PATHS = _leaf_paths()


def _decode(value: Any) -> Any:
    if isinstance(value, str) and value.lower() in ("inf", "+inf", "infinity"):
        return math.inf
    return value


def _encode(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _encode(v) for k, v in value.items()}
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return value


def _flatten(overrides: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """(key as given, value) pairs; a mapping is allowed only as the value of a group."""
    flat: list[tuple[str, Any]] = []
    for key, value in overrides.items():
        if not isinstance(key, str):
            raise ConfigError(f"config key {key!r} is invalid: keys must be strings")
        path = f"{prefix}{key}"
        if isinstance(value, Mapping):
            if path not in _GROUPS:
                raise ConfigError(
                    f"{path}={value!r} is invalid: a mapping is only allowed for the groups "
                    f"{sorted(_GROUPS)}"
                )
            flat.extend(_flatten(value, path + "."))
        elif path in _GROUPS:
            raise ConfigError(
                f"{path}={value!r} is invalid: give a mapping of its fields"
                + (" or a robot profile name" if path == "robot" else "")
            )
        else:
            flat.append((path, value))
    return flat


def _canonical(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """Dotted path -> value; unknown keys and a field given twice raise ConfigError."""
    values: dict[str, Any] = {}
    given_as: dict[str, str] = {}
    for key, value in pairs:
        path = key if "." in key else LEAF_PATHS.get(key, key)
        if path not in LEAF_PATHS.values():
            known = ", ".join(sorted(LEAF_PATHS.values()))
            raise ConfigError(f"unknown configuration key {key!r}; known keys: {known}")
        if path in values:
            raise ConfigError(
                f"{path} is given twice (as {given_as[path]!r}={values[path]!r} and "
                f"{key!r}={value!r}): give it once"
            )
        values[path] = value
        given_as[path] = key
    return values


def _field_type(path: str) -> str:
    """The annotation (as text) of the field at ``path``."""
    parts = path.split(".")
    cls = _GROUPS[parts[0]] if len(parts) == 2 else EnvConfig
    return str({f.name: f.type for f in fields(cls)}[parts[-1]])


def _coerce(path: str, value: Any) -> Any:
    """Numbers as the field's type (1 -> 1.0 for a float, 3.0 -> 3 for an integer), "inf" as
    inf for a float; anything else unchanged, for the dataclass to accept or reject."""
    kind = _field_type(path)
    if kind.startswith("float"):
        value = _decode(value)
        return float(value) if is_real_number(value) else value
    if kind == "int" and is_real_number(value):
        if isinstance(value, numbers.Integral):
            return int(value)
        if math.isfinite(value) and float(value).is_integer() and abs(value) <= 2**53:
            return int(value)
    return value


def _split_profile(overrides: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the robot profile's values, the overrides without the profile selector).

    A profile is selected by ``robot: "<profile>"``, ``robot: {"profile": ...}`` or
    ``robot.profile``; it gives defaults that the other overrides may change.
    """
    overrides = dict(overrides)
    selectors: list[Any] = []
    robot = overrides.get("robot")
    if isinstance(robot, str):
        selectors.append(overrides.pop("robot"))
    elif isinstance(robot, Mapping) and "profile" in robot:
        robot = dict(robot)
        selectors.append(robot.pop("profile"))
        overrides["robot"] = robot
    if "robot.profile" in overrides:
        selectors.append(overrides.pop("robot.profile"))
    if not selectors:
        return {}, overrides
    if len(selectors) > 1:
        raise ConfigError(f"robot.profile is given twice ({selectors!r}): give it once")
    profile = selectors[0]
    if not isinstance(profile, str) or profile not in ROBOT_PROFILES:
        raise ConfigError(
            f"robot profile {profile!r} is invalid: known profiles are {sorted(ROBOT_PROFILES)}"
        )
    return {f"robot.{k}": v for k, v in ROBOT_PROFILES[profile].items()}, overrides


def apply_overrides(config: EnvConfig, overrides: Mapping[str, Any]) -> EnvConfig:
    """Apply nested, dotted or leaf-name overrides; ConfigError naming the key otherwise.

    Unknown keys, a field given twice (say ``k_a1`` and ``controller.k_a1``), a mapping where a
    value belongs and values outside the field's range are errors. A robot profile
    (:data:`ROBOT_PROFILES`) is applied first, then the other overrides.
    """
    if isinstance(overrides, EnvConfig):
        return overrides
    if not isinstance(overrides, Mapping):
        raise ConfigError(f"config={overrides!r} is invalid: give a mapping of overrides")
    profile, rest = _split_profile(overrides)
    values = {**profile, **_canonical(_flatten(rest))}
    grouped: dict[str, dict[str, Any]] = {}
    top: dict[str, Any] = {}
    for path, value in values.items():
        parts = path.split(".")
        if len(parts) == 1:
            top[path] = _coerce(path, value)
        else:
            grouped.setdefault(parts[0], {})[parts[1]] = _coerce(path, value)
    for group, changes in grouped.items():
        top[group] = dataclasses.replace(getattr(config, group), **changes)
    return dataclasses.replace(config, **top)


def load_config(path: str | Path) -> EnvConfig:
    """Read overrides from a JSON, TOML or YAML file and apply them to the defaults.

    An unreadable file, a syntax error, a top level that is not a mapping and an invalid value
    raise ConfigError naming the file.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".json", ".toml", ".yaml", ".yml"):
        raise ConfigError(f"config file {str(path)!r} is invalid: use .json, .toml, .yaml or .yml")
    import yaml

    try:
        text = path.read_text()
        if suffix == ".json":
            data = json.loads(text)
        elif suffix == ".toml":
            import tomllib

            data = tomllib.loads(text)
        else:
            data = yaml.safe_load(text)
            data = {} if data is None else data
    except (OSError, ValueError, yaml.YAMLError) as error:
        raise ConfigError(f"config file {str(path)!r} is unreadable: {error}") from error
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"config file {str(path)!r} is invalid: its top level is a {type(data).__name__}, "
            "expected a mapping of overrides"
        )
    try:
        return EnvConfig.from_mapping(data)
    except ConfigError as error:
        raise ConfigError(f"config file {str(path)!r}: {error}") from error


def overrides_from_text(text: str | None) -> dict[str, Any]:
    """Overrides given on a command line: a JSON object, or the path of a .json/.toml/.yaml file.

    A file yields the full configuration it resolves to (defaults plus its overrides). Anything
    else raises ConfigError naming the text.
    """
    if text is None or not text.strip():
        return {}
    path = Path(text)
    if path.suffix.lower() in (".json", ".toml", ".yaml", ".yml") and not text.lstrip().startswith(
        "{"
    ):
        if not path.is_file():
            raise ConfigError(f"config={text!r} is invalid: no such file")
        return load_config(path).to_dict()
    try:
        data = json.loads(text)
    except ValueError as error:
        raise ConfigError(
            f"config={text!r} is invalid: give a JSON object or a .json/.toml/.yaml file ({error})"
        ) from error
    if not isinstance(data, dict):
        raise ConfigError(f"config={text!r} is invalid: the JSON must be an object")
    return data
