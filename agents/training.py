"""Training PPO surrogate operators with stable-baselines3 on the batched env.

Three kinds (:data:`KINDS`):

* ``cooperative``: reaches its own target with the filter OFF (``filter="none"``), so it never
  learns to rely on the filter: a competent surrogate human.
* ``filter-aware``: trained with the harmonic filter ON and the intervention penalty
  ``w (omega - u_h)^2 dt`` (``reward.intervention``), so it learns to steer so that the filter
  rarely has to act.
* ``adversary``: trained against the harmonic filter with ``reward="adversary"`` (closing on
  obstacles, a collision bonus), in the spirit of RIGID (He et al., CoRL 2023). ``naturalness``
  w > 0 adds ``- w (a - a_ref)^2 dt`` with a_ref the :class:`~agents.scripted.GoalSeeking`
  operator's deflection, keeping the adversary close to a competent operator; w = 0 lets it be
  purely adversarial.

A model is saved as ``<out>/<name>.zip`` next to ``<out>/<name>.json``, which records how it was
trained (kind, env settings, PPO hyperparameters, seed, steps, wall and CPU time, versions).
Importing this module needs the ``rl`` extra.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numba
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

import shared_env
from agents.sb3 import SB3VecEnv, library_versions, load_sb3_model, save_sb3_model
from agents.scripted import GoalSeeking
from shared_env.analysis.io import write_json
from shared_env.analysis.paths import file_stem, output_folder

KINDS = ("cooperative", "filter-aware", "adversary")


@dataclass(frozen=True)
class TrainSpec:
    """How one surrogate is trained (saved as the model's JSON file).

    Attributes:
        kind: one of :data:`KINDS`.
        scenario: scenario name.
        mix: further scenarios trained on side by side: the ``num_envs`` envs are split evenly
            (in order) across ``scenario`` and these, so one policy learns all of them.
        total_steps: environment steps (summed over the parallel envs).
        num_envs: parallel envs of the batched env.
        seed: seed of the envs (env i gets seed + i) and of PPO.
        intervention: weight of the intervention penalty (``filter-aware``).
        naturalness: weight of the naturalness term (``adversary``).
        config: further EnvConfig overrides.
        against: the safety filter an ``adversary`` trains against (a name of
            :func:`shared_env.list_filters`; the harmonic filter by default).
        net_arch: hidden layer sizes of the policy and value MLPs.
        log_std_init: initial log standard deviation of the Gaussian policy (-1: std 0.37, so
            early exploration is not mostly saturated full turns that circle on the spot).
        ppo: PPO keyword arguments (n_steps per env, batch_size, ...).
    """

    kind: str
    scenario: str = "paper-room"
    mix: tuple[str, ...] = ()
    total_steps: int = 300_000
    num_envs: int = 16
    seed: int = 0
    intervention: float = 0.1
    naturalness: float = 0.0
    config: dict[str, Any] = field(default_factory=dict)
    against: str = "harmonic"
    net_arch: tuple[int, ...] = (64, 64)
    log_std_init: float = -1.0
    ppo: dict[str, Any] = field(
        default_factory=lambda: {
            "n_steps": 256,
            "batch_size": 1024,
            "n_epochs": 10,
            "learning_rate": 3e-4,
            "gamma": 0.99,
            "gae_lambda": 0.95,
            "clip_range": 0.2,
            "ent_coef": 0.0,
        }
    )

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind={self.kind!r} is invalid: choose from {list(KINDS)}")
        for name in ("total_steps", "num_envs"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}={value!r} is invalid: must be an integer >= 1")
        for name in ("intervention", "naturalness"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name}={value!r} is invalid: must be finite and >= 0")
        if self.against not in shared_env.list_filters():
            raise ValueError(
                f"against={self.against!r} is invalid: choose from {shared_env.list_filters()}"
            )
        if self.num_envs < len(self.scenarios):
            raise ValueError(
                f"num_envs={self.num_envs!r} is invalid: fewer envs than the "
                f"{len(self.scenarios)} scenarios {list(self.scenarios)}"
            )
        if len(set(self.scenarios)) != len(self.scenarios):
            raise ValueError(f"mix={self.mix!r} is invalid: a scenario is given twice")
        if not self.net_arch or any(int(n) < 1 for n in self.net_arch):
            raise ValueError(f"net_arch={self.net_arch!r} is invalid: give positive layer sizes")

    @property
    def scenarios(self) -> tuple[str, ...]:
        """Every scenario trained on: ``scenario`` first, then ``mix``."""
        return (self.scenario, *tuple(self.mix))

    def env_counts(self) -> list[int]:
        """Envs per scenario of :attr:`scenarios` (an even split, the first ones get the rest)."""
        share, rest = divmod(self.num_envs, len(self.scenarios))
        return [share + (1 if k < rest else 0) for k in range(len(self.scenarios))]

    @property
    def filter(self) -> str:
        """The safety filter the surrogate trains behind."""
        if self.kind == "adversary":
            return self.against
        return "none" if self.kind == "cooperative" else "harmonic"

    @property
    def reward(self) -> str:
        """The env's reward kind."""
        return "adversary" if self.kind == "adversary" else "operator"

    def env_config(self) -> dict[str, Any]:
        """EnvConfig overrides of the training env."""
        overrides = dict(self.config)
        overrides["guarantees"] = overrides.get("guarantees", "ignore")
        if self.kind == "filter-aware":
            overrides["reward.intervention"] = self.intervention
        return overrides


def choose_threads(requested: int | None = None) -> int:
    """Torch threads for PPO: ``requested``, else 1; numba's kernel threads: 1.

    The [64, 64] MLPs of these surrogates are far too small for intra-op parallelism to pay;
    on a 2-core machine one thread was several times faster than torch's default. The batched
    env's 16-64 envs gain nothing from a second thread while torch computes
    (benchmarks/ppo_speed.py: the same env time, a third more CPU time), so numba is set to
    one thread for the process as well.
    """
    threads = 1 if requested is None else int(requested)
    if threads < 1:
        raise ValueError(f"threads={requested!r} is invalid: must be >= 1")
    torch.set_num_threads(threads)
    numba.set_num_threads(1)
    return threads


class MixedVecEnv(VecEnv):
    """One SB3 ``VecEnv`` over several :class:`SB3VecEnv` (one scenario each), side by side.

    Env i of the whole is env i - offset_j of part j; actions are split and observations,
    rewards, dones and infos concatenated in that order. Seeding the whole with s seeds part j
    with s + offset_j, so env i gets seed s + i as in a single :class:`SB3VecEnv`.
    """

    def __init__(self, parts: list[SB3VecEnv]) -> None:
        if not parts:
            raise ValueError("parts=[] is invalid: give at least one env")
        shapes = {part.observation_space.shape for part in parts}
        if len(shapes) != 1:
            raise ValueError(
                f"parts have different observation shapes {sorted(shapes)}: mix only scenarios "
                "whose observations have the same size (set obstacles_observed)"
            )
        self.parts = parts
        self.offsets = np.cumsum([0] + [part.num_envs for part in parts])
        super().__init__(int(self.offsets[-1]), parts[0].observation_space, parts[0].action_space)

    def reset(self) -> np.ndarray:
        seeds = self._seeds
        for j, part in enumerate(self.parts):
            lo, hi = self.offsets[j], self.offsets[j + 1]
            if any(s is not None for s in seeds):
                part._seeds = list(seeds[lo:hi])
        self._reset_seeds()
        obs = np.concatenate([part.reset() for part in self.parts])
        self.reset_infos = [info for part in self.parts for info in part.reset_infos]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions).reshape(self.num_envs, -1)
        for j, part in enumerate(self.parts):
            part.step_async(actions[self.offsets[j] : self.offsets[j + 1]])

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        results = [part.step_wait() for part in self.parts]
        obs = np.concatenate([r[0] for r in results])
        rewards = np.concatenate([r[1] for r in results])
        dones = np.concatenate([r[2] for r in results])
        infos = [info for r in results for info in r[3]]
        return obs, rewards, dones, infos

    def close(self) -> None:
        for part in self.parts:
            part.close()

    def _part_indices(self, indices: VecEnvIndices) -> list[tuple[SB3VecEnv, int]]:
        found = []
        for i in self._get_indices(indices):
            j = int(np.searchsorted(self.offsets, i, side="right")) - 1
            found.append((self.parts[j], i - int(self.offsets[j])))
        return found

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [part.get_attr(attr_name, [k])[0] for part, k in self._part_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for part, k in self._part_indices(indices):
            part.set_attr(attr_name, value, [k])

    def env_method(
        self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        return [
            part.env_method(method_name, *method_args, indices=[k], **method_kwargs)[0]
            for part, k in self._part_indices(indices)
        ]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [image for part in self.parts for image in part.get_images()]


class WallClockLimit(BaseCallback):
    """Stops ``learn`` once ``seconds`` of wall time have passed since training started."""

    def __init__(self, seconds: float) -> None:
        super().__init__()
        if not np.isfinite(seconds) or seconds <= 0:
            raise ValueError(f"time_limit_s={seconds!r} is invalid: must be finite and > 0")
        self.seconds = float(seconds)
        self.start = 0.0
        self.stopped = False

    def _on_training_start(self) -> None:
        self.start = time.perf_counter()

    def _on_step(self) -> bool:
        if time.perf_counter() - self.start >= self.seconds:
            self.stopped = True
            return False
        return True


def make_training_env(spec: TrainSpec) -> SB3VecEnv | MixedVecEnv:
    """The batched env a spec trains on (a :class:`MixedVecEnv` when it mixes scenarios)."""
    parts = []
    offset = 0
    for scenario, count in zip(spec.scenarios, spec.env_counts(), strict=True):
        reference = GoalSeeking() if spec.naturalness > 0 else None
        parts.append(
            SB3VecEnv(
                count,
                scenario=scenario,
                filter=spec.filter,
                config=spec.env_config(),
                reward=spec.reward,
                seed=spec.seed + offset,
                reference=reference,
                naturalness=spec.naturalness if spec.kind == "adversary" else 0.0,
            )
        )
        offset += count
    return parts[0] if len(parts) == 1 else MixedVecEnv(parts)


def train(
    spec: TrainSpec,
    out: str | Path,
    name: str,
    threads: int | None = None,
    tensorboard: str | Path | None = None,
    progress: bool = True,
    verbose: int = 0,
    time_limit_s: float | None = None,
    init: str | Path | None = None,
) -> dict[str, Any]:
    """Train a surrogate, save ``<out>/<name>.zip`` and ``<out>/<name>.json``; return the record.

    ``name`` must be a bare file stem and ``out`` a folder (ValueError naming them otherwise),
    checked before training starts. ``time_limit_s`` stops training early after that much wall
    time (the record says so: ``stopped_by_time_limit``). ``init`` continues training from the
    weights of a saved PPO model (same observation size) instead of a fresh policy.
    """
    file_stem(name, "name")
    out = output_folder(out, "out")
    threads = choose_threads(threads)
    env = make_training_env(spec)
    ppo_kwargs = dict(spec.ppo)
    policy_kwargs = {
        "net_arch": list(spec.net_arch),
        "log_std_init": spec.log_std_init,
        **ppo_kwargs.pop("policy_kwargs", {}),
    }
    model = PPO(
        "MlpPolicy",
        env,
        policy_kwargs=policy_kwargs,
        seed=spec.seed,
        device="cpu",
        verbose=verbose,
        tensorboard_log=None if tensorboard is None else str(tensorboard),
        **ppo_kwargs,
    )
    limit = WallClockLimit(time_limit_s) if time_limit_s is not None else None
    if init is not None:
        start = load_sb3_model(init)
        model.policy.load_state_dict(start.policy.state_dict())
    wall0, cpu0 = time.perf_counter(), time.process_time()
    model.learn(
        total_timesteps=spec.total_steps,
        callback=limit,
        progress_bar=progress,
        tb_log_name=name,
    )
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    model_path, sha256 = save_sb3_model(model, out, name)
    record = {
        "name": name,
        "model": model_path.name,
        "sha256": sha256,
        "spec": asdict(spec),
        "filter": spec.filter,
        "reward": spec.reward,
        "env_config": spec.env_config(),
        "steps_trained": int(model.num_timesteps),
        "wall_time_s": round(wall, 2),
        "cpu_time_s": round(cpu, 2),
        "torch_threads": threads,
        "cpu_count": os.cpu_count(),
        "versions": library_versions(),
        "time_limit_s": time_limit_s,
        "init": None if init is None else str(init),
        "stopped_by_time_limit": bool(limit is not None and limit.stopped),
        "command": None,
    }
    env.close()
    return record


def save_record(record: dict[str, Any], out: str | Path) -> Path:
    """Write a training record as ``<out>/<name>.json`` (atomically)."""
    path = output_folder(out, "out") / f"{file_stem(record['name'], 'name')}.json"
    write_json(path, record)
    return path


def load_record(path: str | Path) -> dict[str, Any]:
    """A training record written by :func:`save_record`."""
    return json.loads(Path(path).read_text())
