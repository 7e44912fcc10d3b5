"""Actions that are not real numbers are rejected with a message naming them."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest

from shared_env import SharedControlEnv, SharedControlVectorEnv
from shared_env.sim.actions import validate_action, validate_actions

BAD_SINGLE = [
    None,
    "0.5",
    b"0.5",
    0.5 + 0.5j,
    1j,
    np.array([0.5 + 0.1j]),
    np.array([0.5], dtype=np.complex64),
    True,
    np.array([True]),
    np.array(["0.5"]),
    np.array([None]),
    [None],
    {"a": 1},
]


@pytest.mark.parametrize("action", BAD_SINGLE, ids=repr)
def test_single_env_rejects_actions_that_are_not_real_numbers(action):
    env = SharedControlEnv()
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"(?s)action=.* is invalid: expected real numbers"):
            env.step(action)


def test_none_is_named_as_none():
    with pytest.raises(ValueError, match="action=None is invalid"):
        validate_action(None)


BAD_BATCH = [
    None,
    "ab",
    b"ab",
    np.array([0.5 + 0.1j, 0.0]),
    np.array([[1j], [0.0]]),
    [0.1, None],
    ["0.1", "0.2"],
    np.array([True, False]),
]


@pytest.mark.parametrize("actions", BAD_BATCH, ids=repr)
def test_vector_env_rejects_actions_that_are_not_real_numbers(actions):
    env = SharedControlVectorEnv(2)
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"(?s)actions=.* is invalid: expected real numbers"):
            env.step(actions)


@pytest.mark.parametrize(
    "action", [0.5, 1, np.float32(0.5), np.array([0.5], np.float32), [0.5], np.array(0.25)]
)
def test_real_actions_are_accepted(action):
    assert validate_action(action) == pytest.approx(float(np.asarray(action).reshape(-1)[0]))


def test_real_batches_are_accepted():
    np.testing.assert_array_equal(validate_actions([[0.5], [1]], 2), [0.5, 1.0])
    np.testing.assert_array_equal(validate_actions(np.array([1, -1], np.int8), 2), [1.0, -1.0])


FAST_DTYPES = [np.float32, np.float64]


@pytest.mark.parametrize("dtype", FAST_DTYPES)
@pytest.mark.parametrize("shape", [(5,), (5, 1)])
def test_batches_are_copied_into_the_given_array(dtype, shape):
    actions = np.linspace(-2.0, 2.0, 5).astype(dtype).reshape(shape)
    out = np.full(5, 7.0)
    result = validate_actions(actions, 5, out)
    assert result is out
    np.testing.assert_array_equal(out, actions.reshape(5).astype(np.float64))


@pytest.mark.parametrize(
    "actions",
    [
        np.arange(10.0)[::2],  # strided: not C-contiguous
        np.array([1, 0, -1, 2, 3], np.int16),
        [0.5, 0.25, 0.0, -0.25, -0.5],
        np.array([0.5, 0.25, 0.0, -0.25, -0.5], np.float16),
        np.array([0.5, 0.25, 0.0, -0.25, -0.5], ">f4"),
        np.array([0.5, 0.25, 0.0, -0.25, -0.5], ">f8"),
        np.frombuffer(b"\0" + np.arange(5, dtype=np.float32).tobytes(), np.float32, offset=1),
        np.frombuffer(np.arange(5, dtype=np.float32).tobytes(), np.float32),  # read-only
    ],
    ids=[
        "strided",
        "int16",
        "list",
        "float16",
        "big-endian32",
        "big-endian64",
        "unaligned",
        "read-only",
    ],
)
def test_other_batches_are_copied_into_the_given_array_too(actions):
    validate_actions(np.zeros(5, np.float32), 5, np.zeros(5))  # the native entries are made
    validate_actions(np.zeros(5), 5, np.zeros(5))
    out = np.full(5, 7.0)
    result = validate_actions(actions, 5, out)
    assert result is out
    np.testing.assert_array_equal(out, np.asarray(actions, dtype=np.float64))


@pytest.mark.parametrize("dtype", FAST_DTYPES)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("where", [0, 3, 6])
def test_the_first_entry_that_is_not_finite_is_named(dtype, bad, where):
    actions = np.zeros(7, dtype=dtype)
    actions[where] = bad
    actions[-1] = np.nan  # a later bad entry is not the one reported (unless it is the first)
    expected = f"actions[{where}]={float(actions[where])!r} is invalid: must be finite"
    for out in (None, np.zeros(7)):
        with pytest.raises(ValueError, match=f"^{re.escape(expected)}$"):
            validate_actions(actions, 7, out)


def test_the_vector_env_rejects_a_nan_action_before_stepping_any_env():
    env = SharedControlVectorEnv(4, parallel=False)
    env.reset(seed=0)
    before = env.state.fstate.copy()
    actions = np.zeros((4, 1), np.float32)
    actions[2, 0] = np.nan
    with pytest.raises(ValueError, match=r"actions\[2\]=nan is invalid"):
        env.step(actions)
    np.testing.assert_array_equal(env.state.fstate, before)
    obs, *_ = env.step(np.full((4, 1), 0.5, np.float32))  # the env steps on afterwards
    assert obs.shape == (4, env.single_observation_space.shape[0])


def test_a_float32_batch_steps_like_the_same_float64_batch():
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1.5, 1.5, size=(40, 6)).astype(np.float32)
    envs = [SharedControlVectorEnv(6, parallel=False) for _ in range(2)]
    results = []
    for env, cast in zip(envs, (np.float32, np.float64), strict=True):
        env.reset(seed=11)
        steps = [env.step(a.astype(cast))[0] for a in actions]
        results.append(np.array(steps))
    np.testing.assert_array_equal(results[0], results[1])


def test_a_masked_array_with_masked_entries_is_refused_and_one_without_is_its_data():
    masked = np.ma.array([0.3, 0.1], mask=[True, False])
    with pytest.raises(ValueError, match=re.escape("entries [0] are masked")):
        validate_actions(masked, 2)
    with pytest.raises(ValueError, match=re.escape("entries [0] are masked")):
        validate_action(np.ma.array([0.3], mask=[True]))
    assert validate_actions(np.ma.array([0.3, 0.1], mask=[False, False]), 2).tolist() == [0.3, 0.1]
    assert validate_action(np.ma.array([0.25], mask=[False])) == 0.25
