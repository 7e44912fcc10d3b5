"""One trajectory on every path: compiled, pure Python (NUMBA_DISABLE_JIT=1), Python filter."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from shared_env import EnvConfig, SharedControlEnv, SharedControlVectorEnv
from shared_env.filters import HarmonicFilter


class HarmonicFilterProxy:
    """A plain Python filter (not a CompiledFilter) that calls HarmonicFilter directly."""

    def __init__(self) -> None:
        self.inner = HarmonicFilter(EnvConfig.from_mapping({"guarantees": "ignore"}))

    def reset(self, scenario, state, rng):
        self.inner.reset(scenario, state, rng)

    def __call__(self, state, u_h, dt):
        return self.inner(state, u_h, dt)


ROOT = Path(__file__).resolve().parents[1]

SCRIPT = """
import json, sys, warnings
import numpy as np
warnings.simplefilter("ignore")
from shared_env import SharedControlEnv
env = SharedControlEnv(scenario="paper-room", config={"robot": {"position_noise": 0.01}})
obs, _ = env.reset(seed=5)
rows = [obs.tolist()]
actions = np.random.default_rng(2).uniform(-1, 1, (150, 1))
for a in actions:
    obs, reward, terminated, truncated, info = env.step(a.astype(np.float32))
    rows.append(obs.tolist() + [reward, info["k_s"], info["omega"]])
    if terminated or truncated:
        break
print(json.dumps(rows))
"""


def run_script(disable_jit: bool) -> list:
    env = dict(os.environ, NUMBA_DISABLE_JIT="1" if disable_jit else "0")
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, check=True
    )
    return json.loads(out.stdout)


def test_pure_python_path_equals_compiled_path():
    compiled = np.array(run_script(False), dtype=object)
    python = np.array(run_script(True), dtype=object)
    assert len(compiled) == len(python) > 10
    for a, b in zip(compiled, python, strict=True):
        np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-5, atol=1e-6)


def test_python_filter_path_equals_compiled_path():
    """A filter outside the kernel (the SafetyFilter protocol) reproduces the compiled one."""
    compiled = SharedControlEnv(scenario="paper-room", config={"guarantees": "ignore"})
    proxied = SharedControlEnv(
        scenario="paper-room", filter=HarmonicFilterProxy(), config={"guarantees": "ignore"}
    )
    a, _ = compiled.reset(seed=3)
    b, _ = proxied.reset(seed=3)
    assert np.array_equal(a, b)
    actions = np.random.default_rng(0).uniform(-1, 1, (300, 1)).astype(np.float32)
    for action in actions:
        ra, rb = compiled.step(action), proxied.step(action)
        assert np.array_equal(ra[0], rb[0])
        assert ra[1] == rb[1]
        for key in ("k_s", "zone", "theta_tilde", "active_obstacle", "omega"):
            assert ra[4][key] == rb[4][key], key
        if ra[2] or ra[3]:
            break


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_python_filter_vector_env_equals_compiled_vector_env(mode):
    """A vector env of Python filters steps env by env and then gathers its returns the way the
    compiled batch kernel writes them: the same observations, rewards, flags and info."""
    config = {"guarantees": "ignore", "max_steps": 40}
    compiled, proxied = (
        SharedControlVectorEnv(5, scenario="random", filter=f, config=config, autoreset_mode=mode)
        for f in ("harmonic", HarmonicFilterProxy())
    )
    a, _ = compiled.reset(seed=7)
    b, _ = proxied.reset(seed=7)
    assert np.array_equal(a, b)
    actions = np.random.default_rng(1).uniform(-1, 1, (120, 5, 1))
    for action in actions:
        ra, rb = compiled.step(action), proxied.step(action)
        for x, y in zip(ra[:4], rb[:4], strict=True):
            assert np.array_equal(x, y)
        for key in ("k_s", "zone", "omega", "pose", "_omega"):
            assert np.array_equal(ra[4][key], rb[4][key]), key
        assert ("final_obs" in ra[4]) == ("final_obs" in rb[4])


#: Written into the step's arrays before each step; a float32 value, so it survives the cast.
SENTINEL = 7.5e30


def fill_step_arrays_with_sentinel(state, monkeypatch) -> None:
    """Make every step's fresh observation and output arrays start out full of SENTINEL."""
    fresh = state.new_returns

    def filled_returns():
        returns = fresh()
        returns.obs.fill(SENTINEL)
        returns.outputs.fill(SENTINEL)
        return returns

    monkeypatch.setattr(state, "new_returns", filled_returns)


@pytest.mark.parametrize("filter_name", ["harmonic", "cbf", "none", "python"])
@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_every_step_writes_whole_rows_of_obs_and_outputs(filter_name, mode, monkeypatch):
    """A vector step's observation and output arrays are fresh and written in place
    (kernel.StepReturns), which is sound only if each env's step or reset writes its whole row
    of both: with the arrays filled with a sentinel before each step, none of it survives."""
    safety_filter = HarmonicFilterProxy() if filter_name == "python" else filter_name
    config = {"guarantees": "ignore", "max_steps": 30}
    vec = SharedControlVectorEnv(
        12, scenario="random", filter=safety_filter, config=config, autoreset_mode=mode
    )
    state = vec.state
    fill_step_arrays_with_sentinel(state, monkeypatch)
    vec.reset(seed=2)
    ended = 0
    for action in np.random.default_rng(4).uniform(-1, 1, (100, 12, 1)):
        obs, _, terminated, truncated, info = vec.step(action)
        assert not (obs == np.float32(SENTINEL)).any()
        assert not (state.outputs == SENTINEL).any()
        assert not (np.asarray(info["omega"]) == SENTINEL).any()
        ended += int(terminated.sum() + truncated.sum())
    assert ended >= 24  # every env ended and was reset at least twice


def test_a_later_step_leaves_earlier_returns_alone():
    """The arrays a step returns belong to the caller: later steps write into new ones."""
    vec = SharedControlVectorEnv(6, scenario="random", config={"guarantees": "ignore"})
    vec.reset(seed=1)
    actions = np.random.default_rng(5).uniform(-1, 1, (40, 6, 1))
    first = vec.step(actions[0])
    kept = [np.array(first[k], copy=True) for k in range(4)]
    omega = np.array(first[4]["omega"], copy=True)
    for action in actions[1:]:
        vec.step(action)
    for value, copy in zip(first[:4], kept, strict=True):
        assert np.array_equal(value, copy)
    assert np.array_equal(first[4]["omega"], omega)


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_a_partial_reset_leaves_the_last_returns_alone(mode):
    """A reset writes copies of the arrays the last step returned, never those arrays."""
    vec = SharedControlVectorEnv(
        4, scenario="random", config={"guarantees": "ignore"}, autoreset_mode=mode
    )
    vec.reset(seed=3)
    for _ in range(5):
        obs, reward, terminated, truncated, info = vec.step(np.zeros((4, 1)))
    kept = obs.copy()
    vec.reset(options={"reset_mask": np.array([True, False, False, False])})
    assert np.array_equal(obs, kept)
    assert np.all(np.asarray(info["t"]) > 0.0)  # read after the reset: still the step's values
    assert vec.state.time(0) == 0.0 and vec.state.time(1) > 0.0


@pytest.mark.parametrize("mask", [[True, False, False, False], [False] * 4])
def test_what_the_caller_writes_into_returned_observations_stays_theirs(mask):
    """A caller may write into the observations a step returned (normalise them in place): the
    next partial reset, and the step after it, give the rows as the env has them."""

    def run(edit: bool) -> tuple[np.ndarray, np.ndarray]:
        vec = SharedControlVectorEnv(4, scenario="random", config={"guarantees": "ignore"})
        vec.reset(seed=3)
        for _ in range(5):
            obs = vec.step(np.full((4, 1), 0.3))[0]
        if edit:
            obs -= 1000.0
        after_reset = vec.reset(options={"reset_mask": np.array(mask)})[0]
        return after_reset, vec.step(np.full((4, 1), -0.2))[0]

    edited, untouched = run(edit=True), run(edit=False)
    assert np.array_equal(edited[0], untouched[0])
    assert np.array_equal(edited[1], untouched[1])


@pytest.mark.parametrize("k_obs", [1, 3, 8])
@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_an_observation_is_written_again_from_the_state_bit_for_bit(k_obs, mode):
    """kernel.rewrite_observations (what a reset uses to take the observation array back from
    the caller) gives every row the last step wrote, and leaves the kept obstacle order alone:
    with fewer slots than obstacles (the selection) and with more (the kept order), through
    autoresets and with sensor noise."""
    from shared_env.sim import kernel as K
    from shared_env.sim.layout import I

    config = {
        "guarantees": "ignore",
        "obstacles_observed": k_obs,
        "max_steps": 40,
        "robot": {"position_noise": 0.02, "heading_noise": 0.02},
    }
    vec = SharedControlVectorEnv(6, scenario="random", config=config, autoreset_mode=mode)
    state = vec.state
    vec.reset(seed=7)
    for action in np.random.default_rng(8).uniform(-1, 1, (90, 6, 1)):
        obs = vec.step(action)[0].copy()
        order = state.istate[:, I.OBS_ORDER].copy()
        state.obs[:] = np.nan  # what is compared below is what the rewrite wrote
        state.call(K.rewrite_observations, state.arrays)
        assert np.array_equal(state.obs, obs)
        assert np.array_equal(state.istate[:, I.OBS_ORDER], order)


def test_a_step_without_returns_leaves_the_last_returns_alone():
    vec = SharedControlVectorEnv(4, scenario="random", config={"guarantees": "ignore"})
    vec.reset(seed=3)
    obs = vec.step(np.zeros((4, 1)))[0]
    kept = obs.copy()
    vec.state.step_all(np.zeros(4), same_step=False)  # as the SB3 adapter steps
    assert np.array_equal(obs, kept)
    assert not np.array_equal(vec.state.obs, kept)


class FailingFilter(HarmonicFilterProxy):
    """A Python filter that raises at the ``fail_at``-th call made to any of its copies (the
    vector env gives each env its own copy; the count is the class's)."""

    calls = 0

    def __init__(self, fail_at: int) -> None:
        super().__init__()
        FailingFilter.calls = 0
        self.fail_at = fail_at

    def __call__(self, state, u_h, dt):
        FailingFilter.calls += 1
        if FailingFilter.calls == self.fail_at:
            raise RuntimeError("filter failed")
        return super().__call__(state, u_h, dt)


def test_a_step_that_raises_leaves_no_uninitialised_rows(monkeypatch):
    """Env 2's filter raises in the second step: envs 0 and 1 hold that step's values, envs 2
    and 3 the first step's, and nothing holds the uninitialised step arrays' contents."""
    vec = SharedControlVectorEnv(
        4, scenario="random", filter=FailingFilter(7), config={"guarantees": "ignore"}
    )
    state = vec.state
    fill_step_arrays_with_sentinel(state, monkeypatch)
    vec.reset(seed=1)
    first = vec.step(np.zeros((4, 1)))[0].copy()
    with pytest.raises(RuntimeError, match="filter failed"):
        vec.step(np.zeros((4, 1)))
    assert not (state.obs == np.float32(SENTINEL)).any()
    assert not (state.outputs == SENTINEL).any()
    assert np.array_equal(state.obs[2:], first[2:])
    assert not np.array_equal(state.obs[:2], first[:2])
    assert state.info(3)["active_obstacle"] >= -1


def test_a_failed_autoreset_leaves_no_uninitialised_rows(monkeypatch):
    """Env 1's next episode cannot be drawn: the NEXT_STEP step that resets it raises, and its
    rows keep the last step's values instead of the fresh arrays' contents."""
    from shared_env.sim.layout import SP

    config = {"guarantees": "ignore", "max_steps": 2}
    vec = SharedControlVectorEnv(3, scenario="random", config=config)
    state = vec.state
    fill_step_arrays_with_sentinel(state, monkeypatch)
    vec.reset(seed=0)
    vec.step(np.zeros((3, 1)))
    last = vec.step(np.zeros((3, 1)))[0].copy()  # every episode is truncated here
    state.spec[1, SP.MIN_TARGET] = 1e9  # no target that far away fits in the workspace
    with pytest.raises(ValueError, match="target"):
        vec.step(np.zeros((3, 1)))
    assert not (state.obs == np.float32(SENTINEL)).any()
    assert not (state.outputs == SENTINEL).any()
    assert np.array_equal(state.obs[1], last[1])


@pytest.mark.parametrize("python_filter", [False, True])
def test_a_failed_next_step_reset_is_tried_again_at_the_next_step(python_filter):
    """NEXT_STEP: the step that should reset env 1 raises (its next episode cannot be drawn);
    the env keeps its done flag, so once the scenario can be drawn again the next step resets
    it instead of stepping the ended episode past its step limit. Compiled and Python paths
    alike."""
    from shared_env.sim.layout import SP

    config = {"guarantees": "ignore", "max_steps": 2}
    kwargs = {"filter": HarmonicFilterProxy()} if python_filter else {}
    vec = SharedControlVectorEnv(3, scenario="random", config=config, **kwargs)
    state = vec.state
    vec.reset(seed=0)
    vec.step(np.zeros((3, 1)))
    vec.step(np.zeros((3, 1)))  # every episode is truncated here
    min_target = state.spec[1, SP.MIN_TARGET]
    state.spec[1, SP.MIN_TARGET] = 1e9  # no target that far away fits in the workspace
    with pytest.raises(ValueError, match="target"):
        vec.step(np.zeros((3, 1)))
    assert state.done[1] == 1
    state.spec[1, SP.MIN_TARGET] = min_target
    _, rewards, terminated, truncated, info = vec.step(np.zeros((3, 1)))
    assert info["t"][1] == 0.0 and rewards[1] == 0.0 and not truncated[1] and not terminated[1]
    assert state.done[1] == 0


@pytest.mark.parametrize("python_filter", [False, True])
def test_a_failed_same_step_reset_is_tried_again_at_the_next_step(python_filter):
    """SAME_STEP: env 1's episode ends and its reset fails (its next episode cannot be drawn),
    so the step raises; the env is marked as waiting for its reset, and once the scenario can
    be drawn again the next step resets it (reward 0, neither terminated nor truncated, no
    final_info) instead of stepping the ended episode. Compiled and Python paths alike."""
    from shared_env.sim.kernel import PENDING_RESET
    from shared_env.sim.layout import SP

    config = {"guarantees": "ignore", "max_steps": 2}
    kwargs = {"filter": HarmonicFilterProxy()} if python_filter else {}
    vec = SharedControlVectorEnv(
        3, scenario="random", config=config, autoreset_mode="SameStep", **kwargs
    )
    state = vec.state
    vec.reset(seed=0)
    vec.step(np.zeros((3, 1)))
    min_target = state.spec[1, SP.MIN_TARGET]
    state.spec[1, SP.MIN_TARGET] = 1e9  # no target that far away fits in the workspace
    with pytest.raises(ValueError, match="target"):
        vec.step(np.zeros((3, 1)))  # every episode is truncated here
    assert state.done[1] == PENDING_RESET
    with pytest.raises(ValueError, match="target"):
        vec.step(np.zeros((3, 1)))  # still cannot be drawn: tried and refused again
    assert state.done[1] == PENDING_RESET
    state.spec[1, SP.MIN_TARGET] = min_target
    obs, rewards, terminated, truncated, info = vec.step(np.zeros((3, 1)))
    assert info["t"][1] == 0.0 and rewards[1] == 0.0 and not truncated[1] and not terminated[1]
    assert "final_info" not in info or not info["_final_info"][1]
    assert state.done[1] == 0
    assert truncated[0] and truncated[2]  # the others stepped on: their second step since
    vec.reset(seed=0)
    assert not state.done.any()


class ReturnsThis:
    """A Python filter that returns a fixed value, whatever it is."""

    def __init__(self, result):
        self.result = result

    def reset(self, *args):
        pass

    def __call__(self, state, u_h, dt):
        return self.result


@pytest.mark.parametrize(
    ("result", "expected"),
    [
        ((0.1, None), "returned None as its step: expected (omega, FilterStep)"),
        (0.1, "returned 0.1: expected (omega, FilterStep)"),
        ((0.1, 2, 3), "expected (omega, FilterStep)"),
        (("fast", None), "expected (omega, FilterStep) with a finite omega"),
        ((np.nan, None), "returned omega=nan: must be finite"),
        (("0.5", None), "returned omega='0.5': expected (omega, FilterStep)"),
        ((True, None), "returned omega=True: expected (omega, FilterStep)"),
        ({"zone": "bogus"}, "zone='bogus': choose from ['danger', 'hysteresis', 'safe']"),
        ({"k_s": None}, "k_s=None: must be a real number"),
        ({"k_s": 7.0}, "k_s=7.0: must lie in [0, 1]"),
        ({"k_s": float("nan")}, "k_s=nan: must lie in [0, 1]"),
        ({"active_obstacle": 99}, "active_obstacle=99: must be an obstacle index in [-1, 3)"),
        ({"active_obstacle": None}, "active_obstacle=None: must be an obstacle index"),
        ({"adversarial": "x"}, "adversarial='x': must be a bool"),
        ({"goal_point": (1.0, 2.0, 3.0)}, "goal_point=(1.0, 2.0, 3.0): must be a pair"),
        ({"goal_point": None}, "goal_point=None: must be a pair"),
    ],
)
def test_what_a_python_filter_returns_is_checked_and_named(result, expected):
    """Every field is checked before anything is written: the env's output row is left as it
    was."""
    from shared_env import FilterStep

    if isinstance(result, dict):
        result = (0.1, FilterStep(0.1, 0.0, **{"k_s": 0.625, **result}))
    env = SharedControlEnv(
        scenario="paper-room", filter=ReturnsThis(result), config={"guarantees": "ignore"}
    )
    env.reset(seed=0)
    state = env.unwrapped.state if hasattr(env, "unwrapped") else env.state
    before = state.outputs.copy()
    with pytest.raises(ValueError, match=re.escape(expected)):
        env.step(np.zeros(1))
    assert np.array_equal(state.outputs, before, equal_nan=True)
