"""SharedControl-v1: a unicycle steered by an operator through an always-on safety filter."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from shared_env.assembly import RewardFn, assemble
from shared_env.config import EnvConfig
from shared_env.filters import SafetyFilter
from shared_env.scenarios import Episode, Scenario, make_scenario
from shared_env.sim.actions import validate_action
from shared_env.sim.layout import O, ObservationSpec
from shared_env.sim.state import KernelState


class SharedControlEnv(gym.Env):
    """
    ## Description

    A unicycle robot (a smart wheelchair, an iRobot Create) drives at a set forward speed v among
    circular obstacles. The agent is the *operator*: it steers with a joystick deflection that is
    turned into an angular-velocity command u_h. An always-on safety filter fuses u_h with its own
    command so that the robot does not collide while the operator keeps control away from
    obstacles. The reference filter (``filter="harmonic"``) is the shared controller of
    C. Ton, Z. Kan, S. S. Mehta, "Obstacle avoidance control of a human-in-the-loop mobile robot
    system using harmonic potential fields", Robotica (2017): a harmonic potential field
    (Eq. 3-5), a terminal sliding-mode controller with a robust term (Eq. 12) and the allocation
    k_s with a hysteresis set (Eq. 13-16)::

        omega = k_s u_a + (1 - k_s) u_h          (Eq. 2)

    Each step holds omega over dt and moves the robot on the exact arc of Eq. (1). The operator
    has a target of its own that the filter never sees.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the joystick deflection a; ``u_h = U_h * a`` (rad/s, positive
    counter-clockwise). Values outside [-1, 1] are clipped to it; NaN, inf, a shape other than
    (1,) and anything but real numbers (None, strings, bytes, complex, bool) raise ``ValueError``.

    ## Observation Space

    ``Box(shape=(7 + 3K + 2,), float32)`` with K = ``config.obstacles_observed`` (default 3):

    | Index        | Observation                                                  | Unit  |
    |--------------|--------------------------------------------------------------|-------|
    | 0            | x (world frame)                                              | m     |
    | 1            | y (world frame)                                              | m     |
    | 2            | cos(theta)                                                   |       |
    | 3            | sin(theta)                                                   |       |
    | 4            | forward speed v                                              | m/s   |
    | 5            | distance to the operator's target                            | m     |
    | 6            | bearing of the target in the robot frame, (-pi, pi]          | rad   |
    | 7 + 3k       | clearance d - r_o of the k-th nearest obstacle               | m     |
    | 8 + 3k       | bearing of its centre in the robot frame                     | rad   |
    | 9 + 3k       | its radius r_o (robot radius included)                       | m     |
    | 7 + 3K       | omega applied over the last step                             | rad/s |
    | 8 + 3K       | k_s of the last step                                         |       |

    Obstacles are ordered by clearance; absent slots hold clearance 100, bearing 0, radius 0.
    Positions, distances and omega are clamped to +-1e4 (the Box bounds); bearings lie in
    [-pi, pi].

    ## Rewards

    ``reward="operator"`` (default): progress toward the target (per metre), a reach bonus, a
    collision penalty, an out-of-bounds penalty, a time cost per second and an intervention
    penalty ``w (omega - u_h)^2 dt`` (``reward.intervention``, default 0). ``"adversary"``:
    reduction of the clearance to the nearest obstacle, a collision bonus and the time cost. A
    callable ``reward(info) -> float`` replaces both. The terms are in ``info["reward_terms"]``.

    ## Starting State

    From the scenario: a fixed pose, a named start (``paper-single``: "Z1", "Z2", "Z3"), or a
    pose sampled uniformly in the safe set M_s with a uniform heading; the target likewise.
    ``reset(options={"start": (x, y, theta), "target": (x, y), "scenario": ...})`` overrides
    them for one episode. A start inside an obstacle raises ``ValueError``.

    ## Episode End

    Terminated on collision (d < r_o for some obstacle anywhere along the step's arc), on reaching
    the target (distance < ``target_radius``), on leaving the workspace (anywhere along the arc)
    or on a non-finite state (``info["invalid_state"]``). Truncated after
    ``max_steps`` steps (default 1200, 60 s at dt = 0.05 s). A ``step()`` after the episode ended
    without ``reset()`` warns once (as gymnasium's PassiveEnvChecker does) and moves the robot on;
    ``step()`` or ``render()`` before the first ``reset()`` raises ``RuntimeError``.

    ## Info

    Every step: ``t``, ``u_h``, ``u_a`` (Eq. 12; it grows like 1/k_s where k_s is tiny near the
    M_h boundary, while k_s u_a stays bounded), ``omega_command`` (before limits), ``omega``
    (applied),
    ``k_s``, ``zone`` ("safe", "hysteresis", "danger"), ``active_obstacle`` (-1 if none),
    ``goal_point`` (None until a field has been switched on), ``theta_d``, ``theta_tilde``
    (0 when no field is on, see ``active_obstacle``), ``adversarial``
    (sgn(u_h) == sgn(theta_tilde) != 0), ``clearance`` (min over obstacles of d - r_o),
    ``step_clearance`` and ``step_center_distance`` (their minima along the step's arc, the latter
    for R_m of Eq. 29), ``collision``, ``success``, ``out_of_bounds``, ``target_distance``, ``v``,
    ``singular_offset`` (the heading offset added to theta_d near the singular line, rad; then
    ``theta_d`` is the offset reference), ``step_guard`` (the step guard replaced the command),
    ``goal_switched``, ``feasible``, ``fallback``, ``invalid_state``, ``pose`` and
    ``reward_terms``. The zone and k_s refer to the pose at which the filter decided. Each key is
    a row of the output table :data:`shared_env.sim.layout.OUTPUTS`, with its meaning. The info
    of a step is a ``dict`` whose entries are built when first read, from a snapshot of the step
    (iterating, comparing, copying or pickling it builds them all; see
    :class:`shared_env.sim.batch_info.BatchInfo`).

    ## Arguments

    ```python
    import gymnasium as gym
    import shared_env

    env = gym.make("shared_env/SharedControl-v1", scenario="paper-room", filter="harmonic",
                   config={"k_a1": 0.7, "robot": {"omega_max": 1.5}}, render_mode=None)
    ```

    * ``scenario``: a name from :func:`shared_env.list_scenarios`, a scenario file
      (``"path/to/room.toml"``, ``.yaml``, ``.json``: :meth:`Scenario.from_file`), a
      :class:`Scenario` or its ``to_dict()`` mapping.
    * ``filter``: "harmonic" (default), "none", or any :class:`SafetyFilter`.
    * ``config``: nested mapping of overrides of :class:`EnvConfig`; unknown keys raise.
    * ``reward``: "operator", "adversary" or a callable (see Rewards).
    * ``render_mode``: None, "human" or "rgb_array" (``render_fps = 1/dt``).
    * ``max_episode_steps``: the episode length, ``config.max_steps`` (a different
      ``max_steps`` in ``config`` raises ConfigError). The env is registered without a
      TimeLimit: the kernel truncates, so ``config={"max_steps": 3000}`` and
      ``max_episode_steps=3000`` both give 3000-step episodes. ``gym.make(...,
      max_episode_steps=N)`` is gymnasium's own keyword: it adds a TimeLimit of N steps
      on top, so it can shorten episodes but not lengthen them past ``config.max_steps``.

    ## Version History

    * v1: the harmonic filter's singular-line offset (replacing the fixed turn) and its
      discrete-time step guard; out of bounds checked along the arc; new info keys. The
      trajectories of v0 are not reproduced; ``gymnasium.make`` of v0 says so.
    * v0: initial version (shared_env 0.1.0).
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(
        self,
        scenario: str | Scenario = "paper-room",
        filter: str | SafetyFilter = "harmonic",  # noqa: A002 - the documented keyword
        config: EnvConfig | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        reward: str | RewardFn | None = None,
        max_episode_steps: int | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r} is invalid: choose from "
                f"{self.metadata['render_modes']}"
            )
        parts = assemble(scenario, filter, config, reward, "SharedControl-v1", max_episode_steps)
        self.config = parts.config
        self.reward_fn = parts.reward_fn
        self.scenario = parts.scenario
        self.safety_filter = parts.safety_filter
        #: Named slices of the observation (``env.obs_spec.target_bearing``).
        self.obs_spec: ObservationSpec = parts.obs_spec
        self.action_space = parts.action_space
        self.observation_space = parts.observation_space
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.config.dt}
        self.state = KernelState(1, self.config, self.safety_filter, self.scenario)
        self.episode: Episode | None = None
        self._ended = self._warned_after_end = False
        self._seeded = False
        self._renderer: Any = None

    # --- gymnasium API ----------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None or not self._seeded:
            self.state.seed(0, self.np_random)
            self._seeded = True
        options = dict(options or {})
        if "scenario" in options:
            self.state.write_spec(0, make_scenario(options.pop("scenario")))
        start = options.pop("start", None)
        target = options.pop("target", None)
        if options:
            raise ValueError(
                f"reset options {sorted(options)} are invalid: known options are "
                "'scenario', 'start', 'target'"
            )
        self.state.reset(0, start, target)
        self.episode = self.state.episode(0)
        self._ended = self._warned_after_end = False
        if self.render_mode is not None:
            self._ensure_renderer().reset(self)
            if self.render_mode == "human":
                self.render()
        return self.state.obs[0].copy(), self.state.info(0)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self.episode is None:
            raise RuntimeError("SharedControl-v1: call reset() before step()")
        if self._ended and not self._warned_after_end:
            self._warned_after_end = True
            gym.logger.warn("SharedControl-v1: step() after the episode ended; call reset() first")
        self.state.step_one(0, validate_action(action))
        out = self.state.outputs[0]
        info = self.state.step_info(0)
        reward = float(self.reward_fn(info)) if self.reward_fn is not None else float(out[O.REWARD])
        self._ended = bool(out[O.TERMINATED]) or bool(out[O.TRUNCATED])
        if self._renderer is not None:
            self._renderer.record(self, info)
        if self.render_mode == "human":
            self.render()
        return (
            self.state.obs[0].copy(),
            reward,
            bool(out[O.TERMINATED]),
            bool(out[O.TRUNCATED]),
            info,
        )

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("SharedControl-v1: render() called with render_mode=None")
            return None
        if self.episode is None:
            raise RuntimeError("SharedControl-v1: call reset() before render()")
        return self._ensure_renderer().render(self)

    def _ensure_renderer(self) -> Any:
        """The renderer, created on first use (pygame is imported only then)."""
        if self._renderer is None:
            from shared_env.viz.render import Renderer

            self._renderer = Renderer(self)
            if self.episode is not None:
                self._renderer.reset(self)
        return self._renderer

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
