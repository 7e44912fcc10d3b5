"""Fuzzing the configuration mapping and the Scenario fields.

Every generated value either builds an env that steps 100 times with finite observations, or is
refused with ConfigError / ValueError within a second (never a hang, a crash of another type or
a NaN observation).
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from shared_env import Obstacle, Scenario, SharedControlEnv
from shared_env.config import LEAF_PATHS, ConfigError

#: Longest time (s) a refusal may take.
REFUSAL_TIME = 1.0
STEPS = 100

FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-10.0, 10.0),
    st.floats(0.0, 2.0),
    st.sampled_from([0.0, -0.0, 1e-300, 1e-4, 0.5, 1.0, 3e10, 1e300, -1.0, math.inf, math.nan]),
)
VALUES = st.one_of(
    FLOATS,
    st.integers(-(10**12), 10**12),
    st.integers(0, 20),
    st.booleans(),
    st.none(),
    st.text(max_size=5),
    st.sampled_from(["inf", "ideal", "irobot-create", "operator", "adversary", "warn", "raise"]),
    st.just({}),
    st.lists(st.floats(0.0, 1.0), max_size=3),
    st.complex_numbers(max_magnitude=2.0),
)
KEYS = st.sampled_from(
    sorted(set(LEAF_PATHS) | set(LEAF_PATHS.values()) | {"robot", "robot.profile", "kappa"})
)
#: Values of the right kind and scale, so that many examples build an env and step it.
PLAUSIBLE = st.one_of(
    st.floats(0.01, 3.0),
    st.floats(0.0, 100.0),
    st.integers(1, 30),
    st.sampled_from(["inf", "ideal", "irobot-create", "operator", "adversary", "ignore"]),
)
CONFIGS = st.one_of(
    st.dictionaries(KEYS, PLAUSIBLE, max_size=4),
    st.dictionaries(KEYS, VALUES, max_size=6),
)


@pytest.fixture(scope="module", autouse=True)
def compiled_kernel():
    """Load the compiled kernel once, so the first example does not pay for it."""
    env = SharedControlEnv(config={"guarantees": "ignore"})
    env.reset(seed=0)
    env.step(np.zeros(1))


def build_and_step(scenario, config, seed: int) -> None:
    """Build the env and step it STEPS times (resetting when an episode ends), or check that
    it was refused with ConfigError / ValueError within REFUSAL_TIME."""
    rng = np.random.default_rng(seed)
    began = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = SharedControlEnv(scenario=scenario, config=config)
            obs, _ = env.reset(seed=seed)
    except (ConfigError, ValueError):
        assert time.perf_counter() - began < REFUSAL_TIME
        event("refused")
        return
    event("stepped")
    assert np.all(np.isfinite(obs))
    for _ in range(STEPS):
        obs, reward, terminated, truncated, _ = env.step(rng.uniform(-1.0, 1.0, 1))
        assert np.all(np.isfinite(obs)) and math.isfinite(reward)
        if terminated or truncated:
            try:
                obs, _ = env.reset()
            except ValueError:  # a sampled episode may find no free start: a clear refusal
                return
            assert np.all(np.isfinite(obs))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(config=CONFIGS, seed=st.integers(0, 2**32 - 1))
@example(config={"controller.eps": 5e-324}, seed=0)
@example(config={"k_a1": 1e-194, "eps": 1e-194}, seed=0)
@example(config={"controller.goal_clearance": 3e10}, seed=0)
@example(config={"obstacles_observed": 10**9}, seed=0)
@example(config={"robot": {"radius": 1e300}}, seed=0)
@example(config={"max_steps": True, "robot": {"profile": ["x"]}}, seed=0)
def test_any_config_mapping_steps_or_is_refused(config, seed):
    build_and_step("paper-room", config, seed)


COORD = st.one_of(st.floats(-2.0, 12.0), st.floats(0.5, 9.5), FLOATS)
POSITIVE = st.one_of(st.floats(0.05, 2.0), st.floats(0.05, 0.5), FLOATS)
OBSTACLES = st.lists(
    st.builds(Obstacle, COORD, COORD, POSITIVE, POSITIVE, POSITIVE)
    | st.builds(Obstacle, st.floats(0.0, 10.0), st.floats(0.0, 10.0)),
    max_size=4,
)


def _tuple(element, size):
    return st.tuples(*[element] * size)


SCENARIOS = st.fixed_dictionaries(
    {},
    optional={
        "obstacles": OBSTACLES.map(tuple),
        "bounds": st.one_of(
            _tuple(COORD, 4), st.just((0.0, 10.0, 0.0, 10.0)), st.just((-2.0, 12.0, -2.0, 12.0))
        ),
        "start": st.one_of(st.none(), _tuple(COORD, 3)),
        "target": st.one_of(st.none(), _tuple(COORD, 2)),
        "random_obstacles": st.one_of(st.integers(0, 8), st.integers(-5, 10**9), st.booleans()),
        "radius_range": st.one_of(_tuple(POSITIVE, 2), st.just((0.2, 0.5))),
        "danger_margin": POSITIVE,
        "hysteresis_margin": POSITIVE,
        "wall_margin": POSITIVE,
        "min_target_distance": POSITIVE,
        "obstacle_gap": POSITIVE,
        "named_starts": st.lists(st.tuples(st.text(max_size=3), _tuple(COORD, 3)), max_size=2).map(
            tuple
        ),
    },
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fields=SCENARIOS, seed=st.integers(0, 2**32 - 1))
@example(fields={"random_obstacles": 1, "danger_margin": 6.5e-99}, seed=0)
@example(fields={"start": (math.nan, 1.0, 0.0), "target": (math.nan, math.nan)}, seed=0)
@example(fields={"random_obstacles": 10**9}, seed=0)
def test_any_scenario_steps_or_is_refused(fields, seed):
    began = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scenario = Scenario("fuzz", **fields)
    except ValueError:
        assert time.perf_counter() - began < REFUSAL_TIME
        event("scenario refused")
        return
    build_and_step(scenario, {"guarantees": "ignore"}, seed)
