"""stable-baselines3 on the batched SharedControl-v1, and trained SB3 models as operators.

:class:`SB3VecEnv` lets SB3 train on :class:`~shared_env.vector.SharedControlVectorEnv`
directly (SB3 does not take a gymnasium ``VectorEnv``). SB3's ``VecEnv`` contract is that an env
that ends is reset within the same step, the returned observation is the new episode's first
one, and the last observation of the ended episode is in ``infos[i]["terminal_observation"]``
with ``infos[i]["TimeLimit.truncated"]`` telling truncation from termination. That is gymnasium's
SAME_STEP autoreset, so the adapter always builds the vector env in that mode.

``infos`` is a list of N dicts. To keep the per-step cost low, an env that did not end gets an
empty dict; an env that ended gets ``terminal_observation``, ``TimeLimit.truncated``,
``is_success`` (SB3 logs its mean as ``rollout/success_rate``), ``collision`` and ``episode``
(``{"r": return, "l": length, "t": wall time}``, what SB3's ``Monitor`` writes, so
``rollout/ep_rew_mean`` is logged without a Monitor wrapper). ``full_info=True`` adds the env's
whole final info dict. With a built-in reward the adapter steps the vector env's kernel state
directly and skips building the vector env's batched info dict, which SB3 never reads (a test
pins the result to SB3's DummyVecEnv over single envs); a reference operator then sees only
``info["t"]``.

``render_mode="rgb_array"`` draws every env with the single env's renderer
(:class:`shared_env.viz.render.Renderer`): ``get_images()`` returns one frame per env, the frame
env i of a single env would render after the same steps, and ``render()`` tiles them (SB3's
``VecEnv.render``), so SB3's ``VecVideoRecorder`` records from it. Without a render mode no
renderer is built and stepping does no drawing work.

:class:`BatchedVecEnv` puts an :class:`SB3VecEnv` in place of the ``DummyVecEnv`` that rl-zoo3
builds (its ``vec_env_wrapper`` hyperparameter).

Importing this module needs the ``rl`` extra (stable-baselines3 and torch).
"""

from __future__ import annotations

import hashlib
import io
import json
import time
import warnings
import zipfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvWrapper

from agents.base import BaseOperator, check_observation_length
from shared_env.config import EnvConfig
from shared_env.env import SharedControlEnv
from shared_env.filters import SafetyFilter
from shared_env.scenarios import Episode, Scenario
from shared_env.sim import kernel as K
from shared_env.sim.actions import validate_actions
from shared_env.sim.state import KernelState
from shared_env.vector import SharedControlVectorEnv

#: A reference operator's actions for a batch: (obs (N, d), info) -> (N,).
ReferencePolicy = Callable[[np.ndarray, dict[str, Any]], np.ndarray]


class SB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` over one :class:`SharedControlVectorEnv` in SAME_STEP autoreset mode.

    Args:
        num_envs: number of environments stepped together.
        scenario, filter, config, reward: as for :class:`SharedControlVectorEnv`.
        seed: base seed; env i is seeded ``seed + i`` at the first reset (SB3's ``seed()``
            overrides it for the next reset).
        reference: optional competent operator (any object with ``act_batch(obs, info)``) for
            the naturalness term below.
        naturalness: weight w >= 0 of the term ``- w (a - a_ref)^2 dt`` added to the reward,
            where a is the agent's deflection and a_ref the reference operator's on the same
            observation (the "natural" adversary of RIGID, He et al. CoRL 2023: it pays for
            straying from what a competent operator would do). 0 disables it.
        full_info: also put the env's whole final info in the info of an env that ended.
        render_mode: None (default: no frames) or "rgb_array" (``get_images()`` and
            ``render()`` return frames; see the module's docstring).
    """

    def __init__(
        self,
        num_envs: int = 16,
        scenario: str | Scenario = "paper-room",
        filter: str | SafetyFilter = "harmonic",  # noqa: A002 - the env's keyword
        config: EnvConfig | Mapping[str, Any] | None = None,
        reward: str | Callable[[dict[str, Any]], float] | None = None,
        seed: int | None = 0,
        reference: BaseOperator | None = None,
        naturalness: float = 0.0,
        full_info: bool = False,
        render_mode: str | None = None,
    ) -> None:
        if render_mode not in RENDER_MODES:
            raise ValueError(
                f"render_mode={render_mode!r} is invalid: choose from {list(RENDER_MODES)}"
            )
        if not np.isfinite(naturalness) or naturalness < 0:
            raise ValueError(f"naturalness={naturalness!r} is invalid: must be finite and >= 0")
        if naturalness > 0 and reference is None:
            raise ValueError("naturalness > 0 needs a reference operator (reference=None given)")
        self.env = SharedControlVectorEnv(
            num_envs,
            scenario=scenario,
            filter=filter,
            config=config,
            reward=reward,
            autoreset_mode="SameStep",
        )
        self._render_mode = render_mode
        super().__init__(num_envs, self.env.single_observation_space, self.env.single_action_space)
        self.metadata["render_fps"] = self.env.metadata["render_fps"]
        #: One renderer per env, each with its episode's trail (built at the first reset).
        self._renderers: list[Any] = []
        self.reference = reference
        self.naturalness = float(naturalness)
        self.full_info = full_info
        self.dt = self.env.config.dt
        self._base_seed = seed
        self._actions = np.zeros((num_envs, 1))
        #: The checked actions of the step under way, as the kernel reads them.
        self._checked_actions = np.zeros(num_envs)
        self._obs: np.ndarray | None = None
        self._info: dict[str, Any] = {}
        self._returns = np.zeros(num_envs)
        self._lengths = np.zeros(num_envs, dtype=np.int64)
        self._start_time = time.perf_counter()

    # --- the VecEnv contract ----------------------------------------------------------------
    def reset(self) -> np.ndarray:
        """Reset every env, with the seeds of ``seed()`` and the options of ``set_options()``
        (both for this reset only, as SB3 does). The vector env takes one options dict for all
        its envs, so per-env options that differ raise ValueError."""
        seeds: Sequence[int | None] = self._seeds
        if all(s is None for s in seeds) and self._base_seed is not None:
            seeds = [self._base_seed + i for i in range(self.num_envs)]
            self._base_seed = None
        options = [dict(o) for o in self._options]
        if any(o != options[0] for o in options):
            raise ValueError(
                f"set_options({self._options!r}) is invalid: the envs share one kernel state, so "
                "give every env the same options (set_options(options) with one dict)"
            )
        self._obs, info = self.env.reset(seed=list(seeds), options=options[0] or None)
        self._info = {"t": np.asarray(info["t"]).copy()}
        self._reset_seeds()
        self._reset_options()
        self._returns[:] = 0.0
        self._lengths[:] = 0
        self.reset_infos = [{} for _ in range(self.num_envs)]
        if self.render_mode is not None:
            self._start_frames()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 1)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        actions = self._actions  # the kernel clips them to [-1, 1]
        penalty = None
        if self.naturalness > 0 and self._obs is not None:
            reference = np.asarray(
                self.reference.act_batch(self._obs.astype(np.float64), self._info)
            )
            gap = np.clip(actions[:, 0], -1.0, 1.0) - np.clip(reference, -1.0, 1.0)
            penalty = self.naturalness * gap * gap * self.dt
        if self.env.reward_fn is None:
            obs, rewards, terminated, truncated, dones, ended = self._step_kernel(actions)
        else:
            obs, rewards, terminated, truncated, info = self.env.step(actions)
            rewards = rewards.astype(np.float32)
            dones = terminated | truncated
            ended = int(np.count_nonzero(dones))
        final_rows = self.env.state.final_outputs
        if penalty is not None:
            rewards -= penalty.astype(np.float32)
        self._returns += rewards
        self._lengths += 1
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if ended:
            final_success = self.env.state.column("success", final_rows)
            final_collision = self.env.state.column("collision", final_rows)
            elapsed = round(time.perf_counter() - self._start_time, 6)
            for i in np.flatnonzero(dones):
                entry: dict[str, Any] = {
                    "terminal_observation": self.env.state.final_obs[i].copy(),
                    "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                    "is_success": bool(final_success[i]),
                    "collision": bool(final_collision[i]),
                    "episode": {
                        "r": float(self._returns[i]),
                        "l": int(self._lengths[i]),
                        "t": elapsed,
                    },
                }
                if self.full_info:
                    entry["final_info"] = self.env.state.info(int(i), final=True)
                infos[i] = entry
            self._returns[dones] = 0.0
            self._lengths[dones] = 0
        self._obs = obs
        if self._renderers:
            self._record_frames(dones)
        if self.naturalness > 0:  # the reference operator's info; unread otherwise
            self._info = {"t": self.env.state.column("t")}
        return obs, rewards, dones, infos

    def _step_kernel(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """One SAME_STEP period straight on the kernel state, without building the vector
        env's info dict (SB3 needs none of it): observations, rewards (float32), terminated,
        truncated and done flags as :meth:`SharedControlVectorEnv.step` computes them, and
        the number of envs that ended."""
        state = self.env.state
        checked = validate_actions(actions, self.num_envs, self._checked_actions)
        self.env.threads.step(state, checked, True)
        n = self.num_envs
        obs = np.empty_like(state.obs)
        rewards = np.empty(n, dtype=np.float32)
        terminated = np.empty(n, dtype=bool)
        truncated = np.empty(n, dtype=bool)
        dones = np.empty(n, dtype=bool)
        ended = state.call(
            K.gather_same_step, state.arrays, obs, rewards, terminated, truncated, dones
        )
        return obs, rewards, terminated, truncated, dones, ended

    def close(self) -> None:
        for renderer in self._renderers:
            renderer.close()
        self._renderers = []
        self.env.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "render_mode":  # the adapter's, not the vector env's (always None)
            return [self._render_mode for _ in self._get_indices(indices)]
        value = getattr(self.env, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(
        self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        method = getattr(self.env, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        """True for SB3's ``Monitor``: the adapter reports ``info["episode"]`` (return, length,
        time) as ``Monitor`` does, so ``evaluate_policy`` and ``EvalCallback`` count episodes
        from it and do not warn about a missing Monitor. False for any other wrapper."""
        from stable_baselines3.common.monitor import Monitor

        wrapped = isinstance(wrapper_class, type) and issubclass(Monitor, wrapper_class)
        return [wrapped for _ in self._get_indices(indices)]

    # --- frames -----------------------------------------------------------------------------
    def get_images(self) -> Sequence[np.ndarray | None]:
        """One (FRAME_HEIGHT, FRAME_WIDTH, 3) uint8 frame per env with ``render_mode=
        "rgb_array"``: what a single env with env i's seed renders after the same steps (its
        episode's trail, goal points and status panel). Without a render mode, a warning and
        ``None`` per env (as SB3's DummyVecEnv does)."""
        if self.render_mode != "rgb_array":
            warnings.warn(
                f"The render mode is {self.render_mode}, but this method assumes it is "
                "`rgb_array` to obtain images (SB3VecEnv(..., render_mode='rgb_array')).",
                stacklevel=2,
            )
            return [None for _ in range(self.num_envs)]
        if not self._renderers:
            raise RuntimeError("SB3VecEnv: call reset() before rendering")
        return [r.render(view) for r, view in zip(self._renderers, self._views, strict=True)]

    def _start_frames(self) -> None:
        """New renderers' trails for the episodes every env starts at ``reset()``."""
        from shared_env.viz.render import Renderer

        self._views = [BatchMemberView(self.env, i) for i in range(self.num_envs)]
        if not self._renderers:
            self._renderers = [Renderer(view) for view in self._views]
        for renderer, view in zip(self._renderers, self._views, strict=True):
            renderer.reset(view)

    def _record_frames(self, dones: np.ndarray) -> None:
        """Extend each env's trail by the step just taken; an env that ended (and was reset in
        the same step, as SB3 expects) starts the trail of its new episode, as a single env
        reset by SB3's DummyVecEnv does."""
        for i, (renderer, view) in enumerate(zip(self._renderers, self._views, strict=True)):
            if dones[i]:
                view.episode = self.env.state.episode(i)
                renderer.reset(view)
            else:
                renderer.record(view, self.env.state.info(i))


#: Render modes of :class:`SB3VecEnv`.
RENDER_MODES = (None, "rgb_array")


class BatchMemberView:
    """Env ``index`` of a vector env seen as the single env that the renderer draws.

    :class:`shared_env.viz.render.Renderer` reads a single env's ``episode``, ``config``,
    ``render_mode`` and ``state`` (its env 0); this view gives env ``index``'s episode and a
    state whose pose, time and goal-point origin are env ``index``'s
    (:meth:`KernelState.pose`, :meth:`KernelState.time`, :meth:`KernelState.entry_point`).
    """

    render_mode = "rgb_array"

    def __init__(self, env: SharedControlVectorEnv, index: int) -> None:
        self.config = env.config
        self.metadata = env.metadata
        self.state = MemberState(env.state, index)
        self.episode: Episode = env.state.episode(index)


class MemberState:
    """The reading methods of a :class:`KernelState` for one of its envs, as env 0."""

    def __init__(self, state: KernelState, index: int) -> None:
        self._state = state
        self.index = index

    def pose(self, _: int = 0) -> tuple[float, float, float]:
        return self._state.pose(self.index)

    def time(self, _: int = 0) -> float:
        return self._state.time(self.index)

    def entry_point(self, _: int = 0) -> tuple[float, float]:
        return self._state.entry_point(self.index)


class BatchedVecEnv(VecEnvWrapper):
    """One :class:`SB3VecEnv` in place of a ``DummyVecEnv`` of single SharedControl-v1 envs.

    For rl-zoo3's hyperparameter key ``vec_env_wrapper: agents.sb3.BatchedVecEnv``: rl-zoo3
    builds ``n_envs`` single envs, each in SB3's ``Monitor``, in a ``DummyVecEnv``
    (``make_vec_env``) and hands it to the wrapper, for training and for its evaluation env
    alike. This wrapper builds an :class:`SB3VecEnv` of the same size from env 0's scenario,
    filter, configuration, reward and render mode, with the seeds ``make_vec_env`` prepared
    (env i: seed + i), and steps it instead: one kernel call per step rather than one Python
    step per env. The single envs are never stepped.

    What rl-zoo3 reads is kept: ``info["episode"]`` and ``is_success`` of an env that ended
    (``rollout/ep_rew_mean``, ``rollout/success_rate``, ``EvalCallback``'s success rate), and
    the monitor files: the episodes of env i are written to env i's ``Monitor`` log (the row
    ``Monitor`` writes: r, l, t and its ``info_keywords``), which rl-zoo3's training plots read.

    Raises ValueError for what the batched env cannot reproduce: a vec env other than
    ``DummyVecEnv`` (``--vec-env subproc``), envs other than SharedControl-v1, wrappers
    between ``Monitor`` and the env other than gymnasium's checks (``env_wrapper``,
    ``gym.make(max_episode_steps=...)``: set ``config.max_steps`` instead), envs that differ in
    configuration, and ``Monitor(reset_keywords=...)``.
    """

    def __init__(self, venv: VecEnv) -> None:
        from stable_baselines3.common.monitor import Monitor
        from stable_baselines3.common.vec_env import DummyVecEnv

        if not isinstance(venv, DummyVecEnv):
            raise ValueError(
                f"venv={type(venv).__name__} is invalid for BatchedVecEnv: it replaces a "
                "DummyVecEnv of single envs (rl-zoo3: --vec-env dummy, the default)"
            )
        self.monitors: list[Monitor | None] = []
        singles: list[SharedControlEnv] = []
        for i, wrapped in enumerate(venv.envs):
            monitor = wrapped if isinstance(wrapped, Monitor) else None
            singles.append(_bare_env(monitor.env if monitor is not None else wrapped, i))
            if monitor is not None and monitor.reset_keywords:
                raise ValueError(
                    f"Monitor reset_keywords={monitor.reset_keywords!r} is invalid for "
                    "BatchedVecEnv: its envs are reset without keywords"
                )
            self.monitors.append(monitor)
        first = singles[0]
        for i, single in enumerate(singles[1:], start=1):
            same = (single.config, single.scenario, single.render_mode, single.reward_fn) == (
                first.config,
                first.scenario,
                first.render_mode,
                first.reward_fn,
            )
            if not same or _filter_identity(single) != _filter_identity(first):
                raise ValueError(
                    f"env {i} of the DummyVecEnv is configured differently from env 0: "
                    "BatchedVecEnv steps one configuration"
                )
        if first.render_mode not in RENDER_MODES:
            raise ValueError(
                f"render_mode={first.render_mode!r} is invalid for BatchedVecEnv: choose from "
                f"{list(RENDER_MODES)} (SB3's VecEnv.render shows rgb_array frames in a window)"
            )
        keywords = {key for m in self.monitors if m is not None for key in m.info_keywords}
        unknown = sorted(keywords - set(first.state.info(0)))
        if unknown:
            raise ValueError(
                f"Monitor info_keywords {unknown} are invalid: not keys of SharedControl-v1's info"
            )
        batched = SB3VecEnv(
            venv.num_envs,
            scenario=first.scenario,
            filter=first.safety_filter,
            config=first.config,
            reward=first.reward_fn,
            seed=None,
            full_info=bool(keywords - {"is_success", "collision"}),
            render_mode=first.render_mode,
        )
        # The seeds make_vec_env prepared for the first reset (VecEnv.seed(seed): seed + i).
        batched._seeds = list(venv._seeds)
        batched._options = [dict(options) for options in venv._options]
        #: The DummyVecEnv replaced; kept for its Monitors' log files, closed with this env.
        self.replaced = venv
        super().__init__(batched)

    def reset(self) -> np.ndarray:
        return self.venv.reset()

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, rewards, dones, infos = self.venv.step_wait()
        if dones.any():
            for i in np.flatnonzero(dones):
                self._log_episode(self.monitors[i], infos[i])
        return obs, rewards, dones, infos

    @staticmethod
    def _log_episode(monitor: Any, info: dict[str, Any]) -> None:
        """The row SB3's ``Monitor`` writes for an episode that ended, into its log file."""
        if monitor is None or monitor.results_writer is None:
            return
        episode = info["episode"]
        row: dict[str, Any] = {
            "r": round(episode["r"], 6),
            "l": episode["l"],
            "t": round(time.time() - monitor.t_start, 6),
        }
        for key in monitor.info_keywords:
            row[key] = info[key] if key in info else info["final_info"][key]
        monitor.results_writer.write_row(row)

    def close(self) -> None:
        self.venv.close()
        self.replaced.close()


def _filter_identity(env: SharedControlEnv) -> Any:
    """A compiled filter's name and settings, or a Python filter's class."""
    describe = getattr(env.safety_filter, "describe", None)
    return describe() if callable(describe) else type(env.safety_filter)


def _bare_env(env: Any, index: int) -> SharedControlEnv:
    """The SharedControlEnv inside ``env``, through gymnasium's checking wrappers only."""
    checks = (gym.wrappers.OrderEnforcing, gym.wrappers.PassiveEnvChecker)
    inner = env
    while isinstance(inner, gym.Wrapper):
        if not isinstance(inner, checks):
            raise ValueError(
                f"env {index} of the DummyVecEnv is wrapped in {type(inner).__name__}, which "
                "BatchedVecEnv cannot reproduce (for the episode length set config max_steps)"
            )
        inner = inner.env
    if not isinstance(inner, SharedControlEnv):
        raise ValueError(
            f"env {index} of the DummyVecEnv is {type(inner).__name__}: BatchedVecEnv replaces "
            "SharedControl-v1 envs only"
        )
    return inner


#: Serialized (pickled) entries of an SB3 ``data`` record that acting never needs, with what
#: replaces them on loading (SB3's ``custom_objects``), so they are never unpickled. The
#: observation and action spaces are rebuilt from their recorded shapes and the policy class
#: is the algorithm's ``MlpPolicy``.
INERT_OBJECTS: dict[str, Any] = {
    "lr_schedule": 0.0,
    "learning_rate": 0.0,
    "clip_range": 0.2,
    "clip_range_vf": None,
    "_last_obs": None,
    "_last_episode_starts": None,
    "_last_original_obs": None,
    "ep_info_buffer": None,
    "ep_success_buffer": None,
    "rollout_buffer_class": None,
    "replay_buffer_class": None,
    "action_noise": None,
}


def file_sha256(data: bytes) -> str:
    """Hex SHA-256 digest of ``data``."""
    return hashlib.sha256(data).hexdigest()


def library_versions() -> dict[str, str]:
    """Versions of the libraries a saved model depends on, for its training record."""
    import platform

    import stable_baselines3
    import torch

    import shared_env

    return {
        "shared_env": shared_env.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


def save_sb3_model(model: Any, out: Path, name: str) -> tuple[Path, str]:
    """Save ``model`` as ``<out>/<name>.zip`` atomically (through a hidden partial file, so an
    interruption never leaves a half-written model); the path and the file's SHA-256. The record
    ``<out>/<name>.json`` of the model it replaces is removed just before, so that a model never
    sits beside another model's record (the caller writes the new record next)."""
    import os

    out.mkdir(parents=True, exist_ok=True)
    model_path = out / f"{name}.zip"
    partial = out / f".{name}.partial.zip"
    try:
        model.save(str(partial))
        (out / f"{name}.json").unlink(missing_ok=True)
        os.replace(partial, model_path)
    finally:
        partial.unlink(missing_ok=True)
    return model_path, file_sha256(model_path.read_bytes())


def _space_shape(data: Mapping[str, Any], key: str, path: Path) -> tuple[int, ...]:
    space = data.get(key)
    shape = space.get("_shape") if isinstance(space, Mapping) else None
    if (
        not isinstance(shape, list)
        or not shape
        or not all(isinstance(n, int) and not isinstance(n, bool) and 0 < n < 10**6 for n in shape)
    ):
        raise ValueError(
            f"model file {str(path)!r} is invalid: {key} has no usable recorded shape ({shape!r})"
        )
    return tuple(shape)


def safe_custom_objects(data: Mapping[str, Any], policy_class: type, path: Path) -> dict[str, Any]:
    """SB3 ``custom_objects`` that replace every pickled entry acting does not need.

    The observation space is the env's Box (:class:`shared_env.sim.layout.ObservationSpec`) when
    the recorded size is one of the env's, else an unbounded Box of that shape; the action space
    is ``Box(-1, 1)`` of the recorded shape (the joystick deflection).
    """
    from shared_env.sim.layout import ObservationSpec

    obs_shape = _space_shape(data, "observation_space", path)
    action_shape = _space_shape(data, "action_space", path)
    observation_space = gym.spaces.Box(-np.inf, np.inf, obs_shape, dtype=np.float32)
    if len(obs_shape) == 1:
        try:
            low, high = ObservationSpec.of(np.zeros(obs_shape)).bounds()
            observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        except ValueError:
            pass
    objects = {key: value for key, value in INERT_OBJECTS.items() if key in data}
    objects["policy_class"] = policy_class
    objects["observation_space"] = observation_space
    objects["action_space"] = gym.spaces.Box(-1.0, 1.0, action_shape, dtype=np.float32)
    return objects


def pickled_entries(data: Mapping[str, Any]) -> list[str]:
    """Keys of an SB3 ``data`` record that SB3 would unpickle (cloudpickle) on loading."""
    return sorted(
        key for key, item in data.items() if isinstance(item, Mapping) and ":serialized:" in item
    )


def load_sb3_model(
    path: str | Path,
    algorithm: str = "PPO",
    trust: bool = False,
    sha256: str | None = None,
) -> Any:
    """Load a stable-baselines3 model without unpickling anything acting does not need.

    An SB3 ``.zip`` stores schedules, spaces and buffers as pickles, and unpickling runs
    arbitrary code chosen by whoever wrote the file. Loading therefore passes SB3
    ``custom_objects`` for every such entry acting does not need (:data:`INERT_OBJECTS`, the
    spaces, the policy class), and the weights go through ``torch.load(weights_only=True)``.
    A file that still holds a pickled entry beyond those is refused unless ``trust=True``.

    Args:
        path: the model's ``.zip``.
        algorithm: "PPO", "A2C" or "SAC".
        trust: allow the remaining pickled entries to be unpickled (only for files from a
            source you trust).
        sha256: expected hex SHA-256 of the file (the shipped models are checked against the
            digest in their training record); a mismatch raises ValueError.
    """
    import stable_baselines3 as sb3

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"path={str(path)!r} is invalid: no such model file")
    if algorithm not in ("PPO", "A2C", "SAC"):
        raise ValueError(f"algorithm={algorithm!r} is invalid: choose PPO, A2C or SAC")
    raw = path.read_bytes()
    if sha256 is not None and file_sha256(raw) != sha256:
        raise ValueError(
            f"model file {str(path)!r} is refused: its SHA-256 {file_sha256(raw)} differs from "
            f"the recorded {sha256} (the file was changed after training)"
        )
    try:
        with zipfile.ZipFile(io.BytesIO(raw)) as archive:
            data = json.loads(archive.read("data").decode())
    except (zipfile.BadZipFile, KeyError, UnicodeDecodeError, ValueError) as error:
        raise ValueError(
            f"model file {str(path)!r} is invalid: not a stable-baselines3 zip ({error})"
        ) from error
    if not isinstance(data, dict):
        raise ValueError(f"model file {str(path)!r} is invalid: its data record is not an object")
    cls = getattr(sb3, algorithm)
    objects = safe_custom_objects(data, cls.policy_aliases["MlpPolicy"], path)
    remaining = [key for key in pickled_entries(data) if key not in objects]
    if remaining and not trust:
        raise ValueError(
            f"model file {str(path)!r} is refused: loading it would unpickle {remaining}, and "
            "unpickling runs whatever code the file's author chose; pass trust=True only for a "
            "file from a source you trust"
        )
    return cls.load(io.BytesIO(raw), device="cpu", custom_objects=objects)


class PPOOperator(BaseOperator):
    """A saved stable-baselines3 policy acting through the operator interface.

    A batch is one forward pass, which need not round like one pass per row, so
    ``batch_matches_single`` is False and the benchmark runs its episodes one at a time.

    Args:
        path: the model's ``.zip`` (as written by ``model.save``).
        deterministic: act with the policy's mean (True) or sample from it.
        seed: seeds torch's sampling when ``deterministic`` is False.
        algorithm: "PPO" (the default), "A2C" or "SAC": the SB3 class that saved the model.
        trust: let loading unpickle entries beyond those acting needs (see
            :func:`load_sb3_model`); leave False for files from elsewhere.
        sha256: expected SHA-256 of the file; a mismatch raises ValueError.
    """

    batches_exactly = False

    def __init__(
        self,
        path: str | Path,
        deterministic: bool = True,
        seed: int | None = None,
        algorithm: str = "PPO",
        trust: bool = False,
        sha256: str | None = None,
    ) -> None:
        super().__init__(seed)
        self.path = Path(path)
        self.deterministic = deterministic
        self.model = load_sb3_model(path, algorithm, trust=trust, sha256=sha256)
        if seed is not None:
            self.model.set_random_seed(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise ValueError(
                f"seed={seed!r} is invalid: a policy operator takes one seed (torch samples "
                "the whole batch from one stream)"
            )
        super().reset(seed)
        if seed is not None:
            self.model.set_random_seed(int(seed))

    def act_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        shape = self.model.observation_space.shape
        if shape is not None and len(shape) == 1:
            check_observation_length(obs, shape[0], f"the policy {self.path.name}")
        actions, _ = self.model.predict(obs.astype(np.float32), deterministic=self.deterministic)
        return np.asarray(actions, dtype=np.float64).reshape(obs.shape[0])
