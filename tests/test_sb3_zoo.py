"""BatchedVecEnv: rl-zoo3's DummyVecEnv of single envs replaced by one batched SB3VecEnv."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.env_util import make_vec_env  # noqa: E402
from stable_baselines3.common.monitor import load_results  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

import shared_env  # noqa: E402
from agents.sb3 import BatchedVecEnv, SB3VecEnv  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
HYPERPARAMS = ROOT / "hyperparams" / "ppo.yml"
CONFIG = {"guarantees": "ignore", "max_steps": 20}


def single_env(**kwargs) -> gym.Env:
    return gym.spec(shared_env.ENV_ID).make(**kwargs)


def zoo_like(n: int, seed: int, monitor_dir: Path | None = None, **monitor_kwargs) -> DummyVecEnv:
    """What rl-zoo3's ExperimentManager.create_envs builds before its vec_env_wrapper."""
    return make_vec_env(
        single_env,
        n_envs=n,
        seed=seed,
        env_kwargs={"config": CONFIG, "filter": "harmonic", "reward": "operator"},
        monitor_dir=None if monitor_dir is None else str(monitor_dir),
        monitor_kwargs=monitor_kwargs,
    )


def test_steps_the_batched_env_with_the_single_envs_seeds_and_configuration():
    n, seed = 3, 21
    wrapped = BatchedVecEnv(zoo_like(n, seed))
    assert isinstance(wrapped.venv, SB3VecEnv)
    assert wrapped.num_envs == n
    assert wrapped.venv.env.config.max_steps == CONFIG["max_steps"]
    reference = DummyVecEnv([lambda: single_env(config=CONFIG) for _ in range(n)])
    reference.seed(seed)
    np.testing.assert_array_equal(wrapped.reset(), reference.reset())
    actions = np.random.default_rng(1).uniform(-1, 1, (50, n, 1)).astype(np.float32)
    for step_actions in actions:
        obs, rewards, dones, infos = wrapped.step(step_actions)
        ref_obs, ref_rewards, ref_dones, ref_infos = reference.step(step_actions)
        np.testing.assert_array_equal(obs, ref_obs)
        np.testing.assert_allclose(rewards, ref_rewards, rtol=1e-6)
        np.testing.assert_array_equal(dones, ref_dones)
        for info, ref_info in zip(infos, ref_infos, strict=True):
            if "terminal_observation" in ref_info:
                assert info["is_success"] == ref_info["is_success"]
    for monitor in wrapped.monitors:  # the single envs were never stepped
        assert monitor.get_total_steps() == 0
    wrapped.close()


def test_episodes_go_to_each_envs_monitor_file(tmp_path):
    n = 2
    wrapped = BatchedVecEnv(zoo_like(n, 0, tmp_path, info_keywords=("is_success", "cost")))
    wrapped.reset()
    ended = [0] * n
    returns: list[list[float]] = [[] for _ in range(n)]
    for _ in range(45):
        _, _, dones, infos = wrapped.step(np.zeros((n, 1), dtype=np.float32))
        for i in np.flatnonzero(dones):
            ended[i] += 1
            returns[i].append(infos[i]["episode"]["r"])
    wrapped.close()
    assert min(ended) >= 2
    results = load_results(str(tmp_path))
    assert len(results) == sum(ended)
    assert set(results.columns) >= {"r", "l", "t", "is_success", "cost"}
    for i in range(n):
        lines = (tmp_path / f"{i}.monitor.csv").read_text().splitlines()
        assert len(lines) == 2 + ended[i]  # the header lines, then one row per episode
        logged = [float(line.split(",")[0]) for line in lines[2:]]
        np.testing.assert_allclose(logged, returns[i], atol=1e-5)


def test_what_the_batched_env_cannot_reproduce_is_refused():
    with pytest.raises(ValueError, match="venv=SB3VecEnv is invalid"):
        BatchedVecEnv(SB3VecEnv(2, config=CONFIG))
    wrapped_in_limit = DummyVecEnv([lambda: gym.wrappers.TimeLimit(single_env(), 5)])
    with pytest.raises(ValueError, match="TimeLimit"):
        BatchedVecEnv(wrapped_in_limit)
    with pytest.raises(ValueError, match="SharedControl-v1 envs only"):
        BatchedVecEnv(DummyVecEnv([lambda: gym.make("CartPole-v1").unwrapped]))
    mixed = DummyVecEnv(
        [lambda: single_env(config=CONFIG), lambda: single_env(config=CONFIG, filter="none")]
    )
    with pytest.raises(ValueError, match="configured differently"):
        BatchedVecEnv(mixed)
    with pytest.raises(ValueError, match="render_mode='human' is invalid"):
        BatchedVecEnv(DummyVecEnv([lambda: single_env(config=CONFIG, render_mode="human")]))
    with pytest.raises(ValueError, match="info_keywords"):
        BatchedVecEnv(zoo_like(1, 0, info_keywords=("no_such_key",)))


def test_a_render_mode_reaches_the_batched_env():
    venv = DummyVecEnv([lambda: single_env(config=CONFIG, render_mode="rgb_array")] * 2)
    wrapped = BatchedVecEnv(venv)
    assert wrapped.render_mode == "rgb_array"
    wrapped.reset()
    assert len(wrapped.get_images()) == 2


#: Runs rl-zoo3's train() with the command line given after ``-c``, watching which env the
#: experiment trains and evaluates on; prints what it saw as JSON. In a subprocess because
#: importing rl_zoo3 replaces gymnasium's TimeLimit for the whole process.
ZOO_DRIVER = """
import json, sys
from rl_zoo3 import train
from rl_zoo3.exp_manager import ExperimentManager
from stable_baselines3.common.callbacks import EvalCallback

seen = {}
learn = ExperimentManager.learn


def spy(self, model):
    learn(self, model)
    env = model.get_env()
    (evaluation,) = [c for c in self.callbacks if isinstance(c, EvalCallback)]
    seen.update(
        env=type(env).__name__,
        inner=type(getattr(env, "venv", None)).__name__,
        num_envs=env.num_envs,
        single_env_steps=sum(m.get_total_steps() for m in env.monitors if m is not None),
        eval_env=type(evaluation.eval_env).__name__,
        num_timesteps=model.num_timesteps,
        success_buffer=len(model.ep_success_buffer),
    )


ExperimentManager.learn = spy
sys.argv = ["train.py", *sys.argv[1:]]
train.train()
print("SEEN " + json.dumps(seen))
"""


@pytest.mark.slow
def test_rl_zoo3_trains_on_the_batched_env_with_the_shipped_hyperparameters(tmp_path):
    pytest.importorskip("rl_zoo3", reason="rl-zoo3 is not installed (the zoo extra)")
    command = [
        sys.executable, "-c", ZOO_DRIVER, "--algo", "ppo", "--env", shared_env.ENV_ID,
        "--gym-packages", "shared_env", "--num-threads", "1", "-conf", str(HYPERPARAMS),
        "-n", "8192", "--seed", "0", "--eval-freq", "4096", "--eval-episodes", "2",
        "-f", str(tmp_path), "--verbose", "0",
    ]  # fmt: skip
    environment = {**os.environ, "PYTHONPATH": str(ROOT), "SDL_VIDEODRIVER": "dummy"}
    done = subprocess.run(
        command, cwd=ROOT, env=environment, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-3000:]
    (line,) = [line for line in done.stdout.splitlines() if line.startswith("SEEN ")]
    seen = json.loads(line[len("SEEN ") :])
    assert seen["env"] == "BatchedVecEnv" and seen["inner"] == "SB3VecEnv"
    assert seen["num_envs"] == 16
    assert seen["single_env_steps"] == 0  # rl-zoo3's single envs were never stepped
    assert seen["eval_env"] == "BatchedVecEnv"
    assert seen["num_timesteps"] == 8192
    assert seen["success_buffer"] > 0  # rollout/success_rate is logged
    run = next((tmp_path / "ppo").iterdir())
    evaluations = np.load(run / "evaluations.npz")
    assert evaluations["results"].shape == (2, 2)  # at 4096 and 8192 steps, 2 episodes each
    assert evaluations["successes"].shape == (2, 2)  # EvalCallback's success rate
    assert len(list(run.glob("*.monitor.csv"))) == 16
    assert len(load_results(str(run))) > 0
    assert (run / f"{shared_env.ENV_ID.replace('/', '-')}.zip").is_file()
