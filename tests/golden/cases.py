"""Golden trajectories: a fixed set of scenarios x filters x operators x configurations x seeds.

:func:`record` runs every case through the single env and the vector env and returns every
scalar info key, the observations, rewards and flags as arrays. ``python -m tests.golden.cases``
writes them to ``golden.npz`` beside this file; ``tests/test_golden.py`` replays the cases and
compares the result to the stored arrays, so that a change of the code's layout that changes
behaviour fails.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

import shared_env
from agents import make_operator

GOLDEN_PATH = Path(__file__).with_name("golden.npz")

#: (scenario, filter, operator, config overrides, seed) for the single env.
SINGLE_CASES: list[tuple[str, str, str, dict[str, Any], int]] = [
    ("paper-room", "harmonic", "worst-case", {}, 0),
    ("paper-room", "harmonic", "goal-seeking", {}, 1),
    ("paper-room", "harmonic", "random", {"robot.position_noise": 0.01}, 2),
    ("paper-room", "harmonic-no-hysteresis", "worst-case", {}, 3),
    ("paper-room", "harmonic-no-robust", "worst-case", {"dt": 0.1}, 4),
    ("paper-room", "harmonic-fixed-allocation", "persistent-turn", {}, 5),
    ("paper-room", "harmonic-superposed", "goal-seeking", {}, 6),
    ("paper-room", "traded", "worst-case", {}, 7),
    ("paper-room", "cbf", "worst-case", {}, 8),
    ("paper-room", "cbf", "toward-obstacle", {"robot.omega_max": 1.5}, 9),
    ("paper-room", "none", "toward-obstacle", {}, 10),
    ("paper-single", "harmonic", "idle", {}, 11),
    ("overlap-danger", "harmonic", "worst-case", {"robot.actuator_tau": 0.1}, 12),
    ("overlap-hysteresis-danger", "harmonic", "goal-seeking", {"robot.speed_noise": 0.02}, 13),
    ("random", "harmonic", "worst-case", {"robot.radius": 0.1, "reward.kind": "adversary"}, 14),
    ("random", "cbf", "random", {"robot.heading_noise": 0.01}, 15),
]
#: (scenario, filter, operator, config, seed, num_envs, autoreset_mode) for the vector env.
VECTOR_CASES: list[tuple[str, str, str, dict[str, Any], int, int, str]] = [
    ("paper-room", "harmonic", "worst-case", {"max_steps": 150}, 100, 5, "NextStep"),
    ("random", "cbf", "random", {"max_steps": 120}, 200, 4, "SameStep"),
    ("paper-room", "none", "goal-seeking", {"max_steps": 100}, 300, 3, "SameStep"),
]
SINGLE_STEPS = 400
VECTOR_STEPS = 300

#: Info keys recorded (every scalar key, the pose and the goal point).
SCALAR_KEYS = (
    "t",
    "u_h",
    "u_a",
    "omega_command",
    "omega",
    "k_s",
    "theta_d",
    "theta_tilde",
    "clearance",
    "step_clearance",
    "step_center_distance",
    "target_distance",
    "v",
    "singular_offset",
    "active_obstacle",
)
FLAG_KEYS = (
    "adversarial",
    "collision",
    "success",
    "out_of_bounds",
    "goal_switched",
    "feasible",
    "fallback",
    "step_guard",
)
ZONES = ("safe", "hysteresis", "danger")


def _info_row(info: dict[str, Any]) -> list[float]:
    row = [float(info[k]) for k in SCALAR_KEYS]
    row += [float(bool(info[k])) for k in FLAG_KEYS]
    row.append(float(ZONES.index(info["zone"])))
    row += list(info["pose"])
    goal = info["goal_point"]
    row += [np.nan, np.nan] if goal is None else list(goal)
    row += [float(v) for v in info["reward_terms"].values()]
    return row


def run_single(case: tuple) -> dict[str, np.ndarray]:
    scenario, filter_name, operator_name, config, seed = case
    env = shared_env.SharedControlEnv(scenario=scenario, filter=filter_name, config=config)
    operator = (
        make_operator(operator_name, seed=seed)
        if operator_name == "random"
        else (make_operator(operator_name))
    )
    obs, info = env.reset(seed=seed)
    operator.reset(seed)
    observations, infos, rewards, flags = [obs], [_info_row(info)], [], []
    for _ in range(SINGLE_STEPS):
        action = operator.act(obs, info)
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        infos.append(_info_row(info))
        rewards.append(reward)
        flags.append((terminated, truncated))
        if terminated or truncated:
            obs, info = env.reset()
            observations.append(obs)
            infos.append(_info_row(info))
    return {
        "obs": np.asarray(observations, dtype=np.float64),
        "info": np.asarray(infos),
        "reward": np.asarray(rewards),
        "flags": np.asarray(flags, dtype=np.float64),
    }


def _vector_info(infos: dict[str, Any], n: int) -> np.ndarray:
    columns = [np.asarray(infos[k], dtype=np.float64) for k in SCALAR_KEYS]
    columns += [np.asarray(infos[k], dtype=np.float64) for k in FLAG_KEYS]
    columns.append(np.array([ZONES.index(z) for z in infos["zone"]], dtype=np.float64))
    columns += list(np.asarray(infos["pose"], dtype=np.float64).T)
    columns += list(np.asarray(infos["goal_point"], dtype=np.float64).T)
    terms = infos["reward_terms"]
    columns += [np.asarray(terms[k], dtype=np.float64) for k in terms if not k.startswith("_")]
    return np.stack(columns, axis=1).reshape(n, -1)


def run_vector(case: tuple) -> dict[str, np.ndarray]:
    scenario, filter_name, operator_name, config, seed, n, mode = case
    env = shared_env.SharedControlVectorEnv(
        n, scenario=scenario, filter=filter_name, config=config, autoreset_mode=mode
    )
    operator = (
        make_operator(operator_name, seed=seed)
        if operator_name == "random"
        else (make_operator(operator_name))
    )
    obs, infos = env.reset(seed=seed)
    operator.reset(seed)
    observations, info_rows, rewards, flags, finals = [obs], [_vector_info(infos, n)], [], [], []
    for _ in range(VECTOR_STEPS):
        actions = operator.act(obs, infos)
        obs, reward, terminated, truncated, infos = env.step(actions)
        observations.append(obs)
        info_rows.append(_vector_info(infos, n))
        rewards.append(reward)
        flags.append(np.stack([terminated, truncated], axis=1).astype(np.float64))
        if "final_obs" in infos:
            for i in np.flatnonzero(infos["_final_obs"]):
                finals.append(np.concatenate([[i], infos["final_obs"][i]]))
    return {
        "obs": np.asarray(observations, dtype=np.float64),
        "info": np.asarray(info_rows),
        "reward": np.asarray(rewards),
        "flags": np.asarray(flags),
        "final_obs": np.asarray(finals, dtype=np.float64).reshape(len(finals), obs.shape[1] + 1),
    }


def record() -> dict[str, np.ndarray]:
    """Every case's arrays, keyed ``single<k>_<field>`` and ``vector<k>_<field>``."""
    arrays: dict[str, np.ndarray] = {}
    for k, case in enumerate(SINGLE_CASES):
        for field, value in run_single(case).items():
            arrays[f"single{k}_{field}"] = value
    for k, case in enumerate(VECTOR_CASES):
        for field, value in run_vector(case).items():
            arrays[f"vector{k}_{field}"] = value
    return arrays


if __name__ == "__main__":
    np.savez_compressed(GOLDEN_PATH, **record())
    print(f"wrote {GOLDEN_PATH}")
