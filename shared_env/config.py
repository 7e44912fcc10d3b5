"""Typed, validated configuration of SharedControl-v0.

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
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any, Literal


class ConfigError(ValueError):
    """A configuration key or value is invalid; the message names the field and the value."""


def _require(condition: bool, name: str, value: Any, rule: str) -> None:
    if not condition:
        raise ConfigError(f"{name}={value!r} is invalid: {rule}")


def _finite(name: str, value: float) -> None:
    _require(
        isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value),
        name,
        value,
        "must be a finite number",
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
        _finite("robot.v", self.v)
        _require(self.v > 0, "robot.v", self.v, "must be > 0")
        if self.v_max is not None:
            _finite("robot.v_max", self.v_max)
            _require(self.v_max >= self.v, "robot.v_max", self.v_max, f"must be >= v={self.v}")
        for name in ("speed_noise", "actuator_tau", "position_noise", "heading_noise", "radius"):
            value = getattr(self, name)
            _finite(f"robot.{name}", value)
            _require(value >= 0, f"robot.{name}", value, "must be >= 0")
        _require(
            isinstance(self.omega_max, (int, float)) and not math.isnan(self.omega_max),
            "robot.omega_max",
            self.omega_max,
            "must be a number (inf for no limit)",
        )
        _require(self.omega_max > 0, "robot.omega_max", self.omega_max, "must be > 0")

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
        for name in ("k_a1", "k_a2", "alpha", "beta", "gamma", "eps", "goal_horizon"):
            _finite(f"controller.{name}", getattr(self, name))
        _require(self.k_a1 > 0, "controller.k_a1", self.k_a1, "must be > 0")
        _require(self.k_a2 >= 0, "controller.k_a2", self.k_a2, "must be >= 0")
        _require(0 < self.alpha < 1, "controller.alpha", self.alpha, "must satisfy 0 < alpha < 1")
        for name in ("beta", "gamma", "eps", "goal_horizon"):
            value = getattr(self, name)
            _require(value > 0, f"controller.{name}", value, "must be > 0")
        _require(
            isinstance(self.history, int) and self.history >= 2,
            "controller.history",
            self.history,
            "must be an integer >= 2",
        )
        _require(
            isinstance(self.goal_degree, int) and 1 <= self.goal_degree <= 3,
            "controller.goal_degree",
            self.goal_degree,
            "must be 1, 2 or 3",
        )
        _require(
            isinstance(self.step_guard, bool),
            "controller.step_guard",
            self.step_guard,
            "must be true or false",
        )
        for name in ("singular_offset", "singular_band", "goal_clearance"):
            value = getattr(self, name)
            _finite(f"controller.{name}", value)
            _require(value >= 0, f"controller.{name}", value, "must be >= 0")


#: Named robot profiles: ``config={"robot": "irobot-create"}`` (or ``{"robot": {"profile": ...}}``
#: with further overrides) starts from one of these instead of the ideal point robot.
#: iRobot Create: wheel speeds up to 0.5 m/s on a 0.26 m track, so keeping v = 0.3 m/s leaves
#: |omega| <= 2 (0.5 - 0.3) / 0.26 = 1.54 rad/s; body radius 0.17 m (docs/deviations.md).
ROBOT_PROFILES: dict[str, dict[str, float]] = {
    "ideal": {},
    "irobot-create": {"v": 0.3, "v_max": 0.5, "omega_max": 1.54, "radius": 0.17},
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
            self.kind in ("operator", "adversary"),
            "reward.kind",
            self.kind,
            "must be 'operator' or 'adversary' (pass a callable as reward= for your own)",
        )
        for f in fields(self):
            if f.name != "kind":
                value = getattr(self, f.name)
                _finite(f"reward.{f.name}", value)
                _require(value >= 0, f"reward.{f.name}", value, "must be >= 0")


GuaranteePolicy = Literal["warn", "raise", "ignore"]


@dataclass(frozen=True)
class EnvConfig:
    """The whole configuration of SharedControl-v0.

    Attributes:
        dt: control period (s); the filter's output is held over it.
        U_h: bound on the operator's rate |u_h| (rad/s); u_h = U_h * action.
        max_steps: steps before truncation.
        target_radius: distance (m) to the operator's target that counts as reached.
        obstacles_observed: number K of nearest obstacles in the observation.
        guarantees: what to do when the gains void the paper's guarantees: "warn", "raise"
            or "ignore" (see :func:`shared_env.model.theory.check_guarantees`).
        robot, controller, reward: the groups above.
    """

    dt: float = 0.05
    U_h: float = 2.0
    max_steps: int = 1200
    target_radius: float = 0.25
    obstacles_observed: int = 3
    guarantees: GuaranteePolicy = "warn"
    robot: RobotConfig = field(default_factory=RobotConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        _finite("dt", self.dt)
        _require(self.dt > 0, "dt", self.dt, "must be > 0")
        _finite("U_h", self.U_h)
        _require(self.U_h > 0, "U_h", self.U_h, "must be > 0")
        _require(
            isinstance(self.max_steps, int) and self.max_steps >= 1,
            "max_steps",
            self.max_steps,
            "must be an integer >= 1",
        )
        _finite("target_radius", self.target_radius)
        _require(self.target_radius > 0, "target_radius", self.target_radius, "must be > 0")
        _require(
            isinstance(self.obstacles_observed, int) and self.obstacles_observed >= 0,
            "obstacles_observed",
            self.obstacles_observed,
            "must be an integer >= 0",
        )
        _require(
            self.guarantees in ("warn", "raise", "ignore"),
            "guarantees",
            self.guarantees,
            "must be 'warn', 'raise' or 'ignore'",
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


_GROUPS: dict[str, type] = {
    "robot": RobotConfig,
    "controller": ControllerConfig,
    "reward": RewardConfig,
}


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


def _flatten(overrides: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in overrides.items():
        if not isinstance(key, str):
            raise ConfigError(f"config key {key!r} is invalid: keys must be strings")
        path = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flatten(value, path + "."))
        else:
            flat[path] = value
    return flat


def _coerce(path: str, current: Any, value: Any) -> Any:
    value = _decode(value)
    if isinstance(current, bool) or isinstance(value, bool):
        return value
    if isinstance(current, float) and isinstance(value, int):
        return float(value)
    if isinstance(current, int) and isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def _expand_profile(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Replace ``robot: "<profile>"`` or ``robot.profile`` by the profile, then the overrides."""
    overrides = dict(overrides)
    robot = overrides.get("robot")
    profile = None
    if isinstance(robot, str):
        profile, robot = robot, {}
    elif isinstance(robot, Mapping) and "profile" in robot:
        robot = dict(robot)
        profile = robot.pop("profile")
    if "robot.profile" in overrides:
        profile = overrides.pop("robot.profile")
    if profile is None:
        return overrides
    if profile not in ROBOT_PROFILES:
        raise ConfigError(
            f"robot profile {profile!r} is invalid: known profiles are {sorted(ROBOT_PROFILES)}"
        )
    overrides["robot"] = {**ROBOT_PROFILES[profile], **(robot or {})}
    return overrides


def apply_overrides(config: EnvConfig, overrides: Mapping[str, Any]) -> EnvConfig:
    """Apply nested, dotted or leaf-name overrides; unknown keys raise ConfigError.

    A robot profile (:data:`ROBOT_PROFILES`) is applied first, then the other overrides.
    """
    if is_dataclass(overrides) and isinstance(overrides, EnvConfig):
        return overrides
    grouped: dict[str, dict[str, Any]] = {}
    top: dict[str, Any] = {}
    for key, value in _flatten(_expand_profile(overrides)).items():
        path = key if "." in key else LEAF_PATHS.get(key, key)
        parts = path.split(".")
        valid = path in LEAF_PATHS.values()
        if not valid:
            known = ", ".join(sorted(LEAF_PATHS.values()))
            raise ConfigError(f"unknown configuration key {key!r}; known keys: {known}")
        if len(parts) == 1:
            top[parts[0]] = _coerce(path, getattr(config, parts[0]), value)
        else:
            group, name = parts
            current = getattr(getattr(config, group), name)
            grouped.setdefault(group, {})[name] = _coerce(path, current, value)
    for group, changes in grouped.items():
        top[group] = dataclasses.replace(getattr(config, group), **changes)
    return dataclasses.replace(config, **top)


def load_config(path: str | Path) -> EnvConfig:
    """Read overrides from a JSON, TOML or YAML file and apply them to the defaults."""
    path = Path(path)
    text = path.read_text()
    suffix = path.suffix.lower()
    if suffix == ".json":
        data = json.loads(text)
    elif suffix == ".toml":
        import tomllib

        data = tomllib.loads(text)
    elif suffix in (".yaml", ".yml"):
        import yaml

        data = yaml.safe_load(text) or {}
    else:
        raise ConfigError(f"config file {str(path)!r} is invalid: use .json, .toml, .yaml or .yml")
    return EnvConfig.from_mapping(data)


def overrides_from_text(text: str | None) -> dict[str, Any]:
    """Overrides given on a command line: a JSON object, or the path of a .json/.toml/.yaml file.

    A file yields the full configuration it resolves to (defaults plus its overrides). Anything
    else raises ConfigError naming the text.
    """
    if text is None or not text.strip():
        return {}
    path = Path(text)
    if path.suffix.lower() in (".json", ".toml", ".yaml", ".yml") and path.exists():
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
