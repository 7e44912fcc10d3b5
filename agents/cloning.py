"""Behaviour cloning: a policy fitted to recorded sessions by plain supervised learning.

A recorded :class:`~shared_env.analysis.session.Session` stores the actions and poses of an
episode but not the observations. They are reconstructed here by replaying the session: the
env is deterministic (same seed, same actions, same trajectory), so resetting the session's env
with its seed and sending its actions gives back every observation the operator saw, and the
replayed pose is checked against the recorded one at every step (a session that does not replay
exactly is refused). Replaying, rather than storing observations, lets every session recorded
so far be used, keeps the files small and cannot drift from the env's observation layout.

The policy is stable-baselines3's PPO ``MlpPolicy`` (so the cloned model is a PPO ``.zip``
that :class:`agents.sb3.PPOOperator` loads by path or name like the trained surrogates), and
its mean action is fitted with mean squared error by Adam over minibatches; the Gaussian's
log standard deviation is then set to the log RMS residual. A plain loop over SB3's policy
class is used rather than the ``imitation`` library: the whole fit is a few lines, needs no
further dependency and writes the same model format as the PPO surrogates.

Demonstrations: :class:`KeyedOperator` turns a scripted operator's continuous command into
arrow-key presses through the paper's keyboard ramp (Sec. 4.1), so recorded demonstrations have
the ramped, piecewise-linear inputs of keyboard teleoperation. They are scripted, not human.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.base import BaseOperator, StatefulOperator
from agents.keyboard import DEFAULT_RATE, ramp_value
from shared_env.analysis.paths import file_stem, output_folder
from shared_env.analysis.rollout import run_episode
from shared_env.analysis.session import POSE_KEYS, Session
from shared_env.env import SharedControlEnv
from shared_env.sim.layout import ObservationSpec

#: Step keys kept in a demonstration file (what replay, the likeness measures and a reader need).
DEMONSTRATION_KEYS = (
    "t",
    "action",
    "u_h",
    "omega",
    "k_s",
    "zone",
    *POSE_KEYS,
    "collision",
    "success",
    "out_of_bounds",
)


class KeyedOperator(StatefulOperator):
    """A scripted operator pressing arrow keys with the keyboard ramp (Sec. 4.1).

    At each control period the inner operator's deflection a picks the key: left when
    a > ``deadband``, right when a < -``deadband``, none otherwise. A key held for n periods
    gives ``u_h = s min(rate n dt, saturation)`` (as :class:`agents.keyboard.KeyboardRamp`);
    switching keys restarts the ramp, releasing returns u_h to 0. The action is u_h / U_h.

    Args:
        inner: the scripted operator deciding where to steer.
        rate: ramp rate (rad/s^2).
        deadband: |deflection| below which no key is pressed.
        u_h_max: the env's U_h; dt: its control period.
    """

    batches_exactly = True

    def __init__(
        self,
        inner: BaseOperator,
        rate: float = DEFAULT_RATE,
        deadband: float = 0.15,
        u_h_max: float = 2.0,
        dt: float = 0.05,
        seed: int | None = None,
    ) -> None:
        super().__init__(seed)
        for name, value in (("rate", rate), ("u_h_max", u_h_max), ("dt", dt)):
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name}={value!r} is invalid: must be finite and > 0")
        if not 0 <= deadband < 1:
            raise ValueError(f"deadband={deadband!r} is invalid: must be in [0, 1)")
        self.inner = inner
        self.rate, self.deadband = float(rate), float(deadband)
        self.u_h_max, self.dt = float(u_h_max), float(dt)

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.inner.reset(seed)

    def allocate(self, n: int) -> None:
        self.held = np.zeros(n, dtype=np.int64)
        self.sign = np.zeros(n, dtype=np.int64)

    def start_episodes(self, mask: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.held[mask] = 0
        self.sign[mask] = 0

    def step_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        wanted = np.asarray(self.inner.act_batch(obs, info), dtype=np.float64).reshape(-1)
        keys = np.where(wanted > self.deadband, 1, np.where(wanted < -self.deadband, -1, 0))
        same = (keys == self.sign) & (keys != 0)
        self.held = np.where(keys == 0, 0, np.where(same, self.held + 1, 1))
        self.sign = keys
        u_h = np.array(
            [
                s * ramp_value(int(n), self.rate, self.dt, self.u_h_max)
                for s, n in zip(keys, self.held, strict=True)
            ]
        )
        return u_h / self.u_h_max


def record_demonstrations(
    operator: BaseOperator,
    episodes: int,
    scenario: str = "paper-room",
    filter: str = "harmonic",  # noqa: A002 - the env's keyword
    config: dict[str, Any] | None = None,
    seed: int = 0,
    meta: dict[str, Any] | None = None,
) -> list[Session]:
    """``episodes`` sessions of ``operator`` (episode k reset with seed ``seed + k``), each
    trimmed to :data:`DEMONSTRATION_KEYS` per step."""
    env = SharedControlEnv(scenario=scenario, filter=filter, config=config)
    sessions = []
    for k in range(episodes):
        trajectory = run_episode(env, operator, seed=seed + k)
        session = Session.from_trajectory(trajectory, env, filter, seed + k, meta=meta)
        session.steps = [{key: row[key] for key in DEMONSTRATION_KEYS} for row in session.steps]
        sessions.append(session)
    env.close()
    return sessions


def session_arrays(session: Session) -> tuple[np.ndarray, np.ndarray]:
    """(observations (T, d), actions (T,)) of a session, the observations rebuilt by replay.

    Observation k is the one the operator acted on at step k. ValueError when a replayed pose
    differs from the recorded one (the session was recorded with another env version).
    """
    env = session.make_env()
    obs, _ = env.reset(seed=session.seed)
    observations, actions = [], session.actions
    for k, action in enumerate(actions):
        observations.append(np.asarray(obs, dtype=np.float64))
        obs, _, terminated, truncated, info = env.step(np.array([action]))
        recorded = [session.steps[k][key] for key in POSE_KEYS]
        if not np.array_equal(np.asarray(info["pose"], dtype=np.float64), np.asarray(recorded)):
            env.close()
            raise ValueError(
                f"session seed={session.seed}: step {k} does not replay to the recorded pose "
                f"{recorded} (got {list(info['pose'])}): it was recorded with another env"
            )
        if (terminated or truncated) and k < len(actions) - 1:
            env.close()
            raise ValueError(
                f"session seed={session.seed}: the replay ended at step {k} of {len(actions)}"
            )
    env.close()
    return np.asarray(observations), np.asarray(actions, dtype=np.float64)


def load_sessions(paths: Iterable[str | Path]) -> list[Session]:
    """Sessions from JSON files (ValueError naming a file that is not one)."""
    sessions = [Session.load(path) for path in paths]
    if not sessions:
        raise ValueError("sessions=[] is invalid: give at least one session file")
    return sessions


def dataset(sessions: list[Session]) -> tuple[np.ndarray, np.ndarray]:
    """All (observation, action) pairs of ``sessions``, observations of one size."""
    pairs = [session_arrays(session) for session in sessions]
    sizes = {obs.shape[1] for obs, _ in pairs}
    if len(sizes) != 1:
        raise ValueError(f"sessions have observations of different sizes {sorted(sizes)}")
    return np.concatenate([p[0] for p in pairs]), np.concatenate([p[1] for p in pairs])


def _template_env(size: int) -> Any:
    """A do-nothing env with the observation and action spaces of SharedControl-v0."""
    low, high = ObservationSpec.of(np.zeros(size)).bounds()

    class Spaces(gym.Env):
        observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)

        def reset(self, *, seed: int | None = None, options: Any = None) -> Any:
            return np.zeros(size, dtype=np.float32), {}

        def step(self, action: Any) -> Any:
            return np.zeros(size, dtype=np.float32), 0.0, True, False, {}

    return Spaces()


def fit_policy(
    observations: np.ndarray,
    actions: np.ndarray,
    net_arch: tuple[int, ...] = (64, 64),
    epochs: int = 200,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    seed: int = 0,
    validation: float = 0.1,
) -> tuple[Any, dict[str, Any]]:
    """An SB3 PPO model whose policy's mean action is fitted to ``actions`` (MSE, Adam).

    A fraction ``validation`` of the pairs (a seeded random choice) is held out and its MSE
    reported. Returns (model, statistics).
    """
    import torch
    from stable_baselines3 import PPO

    if observations.ndim != 2 or len(observations) != len(actions) or len(actions) < 2:
        raise ValueError(
            f"observations {observations.shape} and actions {np.shape(actions)} do not pair up"
        )
    if not 0 <= validation < 1:
        raise ValueError(f"validation={validation!r} is invalid: must be in [0, 1)")
    for name, value in (("epochs", epochs), ("batch_size", batch_size)):
        if not isinstance(value, int) or value < 1:
            raise ValueError(f"{name}={value!r} is invalid: must be an integer >= 1")
    torch.manual_seed(seed)
    model = PPO(
        "MlpPolicy",
        _template_env(observations.shape[1]),
        policy_kwargs={"net_arch": list(net_arch)},
        seed=seed,
        device="cpu",
        n_steps=2,
        batch_size=2,
    )
    policy = model.policy
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(actions))
    n_val = int(round(validation * len(actions)))
    val_idx, train_idx = order[:n_val], order[n_val:]
    obs_t = torch.as_tensor(observations, dtype=torch.float32)
    act_t = torch.as_tensor(np.clip(actions, -1, 1), dtype=torch.float32).reshape(-1, 1)
    params = [p for name, p in policy.named_parameters() if name != "log_std"]
    optimizer = torch.optim.Adam(params, lr=learning_rate)

    def mean_action(batch: torch.Tensor) -> torch.Tensor:
        features = policy.extract_features(batch, policy.pi_features_extractor)
        latent_pi = policy.mlp_extractor.forward_actor(features)
        return policy.action_net(latent_pi)

    for _ in range(epochs):
        shuffled = rng.permutation(train_idx)
        for start in range(0, len(shuffled), batch_size):
            index = torch.as_tensor(shuffled[start : start + batch_size])
            loss = torch.mean((mean_action(obs_t[index]) - act_t[index]) ** 2)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    with torch.no_grad():
        clipped = torch.clamp(mean_action(obs_t), -1, 1)
        residual = (clipped - act_t).square().reshape(-1).numpy()
        policy.log_std.fill_(float(np.log(max(np.sqrt(residual[train_idx].mean()), 1e-3))))
    stats = {
        "pairs": int(len(actions)),
        "train_pairs": int(len(train_idx)),
        "validation_pairs": int(n_val),
        "train_mse": float(residual[train_idx].mean()),
        "validation_mse": float(residual[val_idx].mean()) if n_val else None,
        "action_variance": float(np.var(np.clip(actions, -1, 1))),
    }
    return model, stats


def train_bc(
    session_paths: list[str | Path],
    out: str | Path,
    name: str,
    net_arch: tuple[int, ...] = (64, 64),
    epochs: int = 200,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    seed: int = 0,
) -> dict[str, Any]:
    """Clone the sessions' operator: save ``<out>/<name>.zip`` and return its record (the
    caller saves it with :func:`agents.training.save_record`)."""
    import torch

    file_stem(name, "name")
    out = output_folder(out, "out")
    sessions = load_sessions(session_paths)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    observations, actions = dataset(sessions)
    model, stats = fit_policy(
        observations, actions, net_arch, epochs, batch_size, learning_rate, seed
    )
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    from agents.sb3 import library_versions, save_sb3_model

    model_path, sha256 = save_sb3_model(model, out, name)
    scenarios = sorted({s.scenario.get("name", "?") for s in sessions})
    return {
        "name": name,
        "model": model_path.name,
        "sha256": sha256,
        "kind": "behaviour-cloning",
        "sessions": [str(p) for p in session_paths],
        "session_sources": sorted({str(s.meta.get("source", "unknown")) for s in sessions}),
        "scenarios": scenarios,
        "filters": sorted({s.filter for s in sessions}),
        "fit": {
            "net_arch": list(net_arch),
            "epochs": epochs,
            "batch_size": batch_size,
            "learning_rate": learning_rate,
            "seed": seed,
            "loss": "mean squared error of the policy's mean action (clipped targets)",
            **stats,
        },
        "wall_time_s": round(wall, 2),
        "cpu_time_s": round(cpu, 2),
        "torch_threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
        "versions": library_versions(),
        "command": None,
    }
