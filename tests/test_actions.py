"""Actions that are not real numbers are rejected with a message naming them."""

from __future__ import annotations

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
