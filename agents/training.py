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

import hashlib
import json
import os
import platform
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numba
import numpy as np
import stable_baselines3 as sb3
import torch
from stable_baselines3 import PPO

import shared_env
from agents.sb3 import SB3VecEnv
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
        if not self.net_arch or any(int(n) < 1 for n in self.net_arch):
            raise ValueError(f"net_arch={self.net_arch!r} is invalid: give positive layer sizes")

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
    env's ``prange`` over 16-64 envs gains nothing from a second thread while torch computes
    (benchmarks/ppo_speed.py: the same env time, a third more CPU time), so numba is set to
    one thread for the process as well.
    """
    threads = 1 if requested is None else int(requested)
    if threads < 1:
        raise ValueError(f"threads={requested!r} is invalid: must be >= 1")
    torch.set_num_threads(threads)
    numba.set_num_threads(1)
    return threads


def make_training_env(spec: TrainSpec) -> SB3VecEnv:
    """The batched env a spec trains on."""
    reference = GoalSeeking() if spec.naturalness > 0 else None
    return SB3VecEnv(
        spec.num_envs,
        scenario=spec.scenario,
        filter=spec.filter,
        config=spec.env_config(),
        reward=spec.reward,
        seed=spec.seed,
        reference=reference,
        naturalness=spec.naturalness if spec.kind == "adversary" else 0.0,
    )


def train(
    spec: TrainSpec,
    out: str | Path,
    name: str,
    threads: int | None = None,
    tensorboard: str | Path | None = None,
    progress: bool = True,
    verbose: int = 0,
) -> dict[str, Any]:
    """Train a surrogate, save ``<out>/<name>.zip`` and ``<out>/<name>.json``; return the record.

    ``name`` must be a bare file stem and ``out`` a folder (ValueError naming them otherwise),
    checked before training starts.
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
    wall0, cpu0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=spec.total_steps, progress_bar=progress, tb_log_name=name)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    out.mkdir(parents=True, exist_ok=True)
    model_path = out / f"{name}.zip"
    partial = out / f".{name}.partial.zip"
    try:
        model.save(str(partial))
        os.replace(partial, model_path)
    finally:
        partial.unlink(missing_ok=True)
    record = {
        "name": name,
        "model": model_path.name,
        "sha256": hashlib.sha256(model_path.read_bytes()).hexdigest(),
        "spec": asdict(spec),
        "filter": spec.filter,
        "reward": spec.reward,
        "env_config": spec.env_config(),
        "steps_trained": int(model.num_timesteps),
        "wall_time_s": round(wall, 2),
        "cpu_time_s": round(cpu, 2),
        "torch_threads": threads,
        "cpu_count": os.cpu_count(),
        "versions": {
            "shared_env": shared_env.__version__,
            "stable_baselines3": sb3.__version__,
            "torch": torch.__version__,
            "numpy": np.__version__,
            "python": platform.python_version(),
        },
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
