"""Checking the joystick deflections sent to the env before they reach the kernel.

An action is a real number: a Python int or float, or a NumPy array of an integer or floating
dtype. Anything else (None, a string, bytes, a complex number, a bool, an object array) raises
``ValueError`` naming what was given, as do NaN, inf and a wrong shape. Values outside [-1, 1]
are accepted here; the kernel clips them (documented in the env).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: NumPy dtype kinds accepted as actions: signed and unsigned integers and floats.
NUMERIC_KINDS = "iuf"


def _numeric_array(value: Any, name: str) -> np.ndarray:
    """``value`` as a NumPy array of a real numeric dtype; ValueError naming it otherwise."""
    if value is None or isinstance(value, (str, bytes, bytearray, complex, bool)):
        raise ValueError(f"{name}={value!r} is invalid: expected real numbers")
    try:
        array = np.asarray(value)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name}={value!r} is invalid: expected real numbers") from error
    if array.dtype.kind not in NUMERIC_KINDS:
        raise ValueError(
            f"{name}={value!r} is invalid: expected real numbers, got dtype {array.dtype}"
        )
    return array


def validate_action(action: Any) -> float:
    """The joystick deflection as a float; ValueError naming the action otherwise.

    Accepted: a real scalar or an array of shape (1,), finite.
    """
    if (
        isinstance(action, np.ndarray)
        and action.shape == (1,)
        and action.dtype.kind in NUMERIC_KINDS
    ):
        value = float(action[0])
    else:
        array = _numeric_array(action, "action")
        if array.shape not in ((), (1,)):
            raise ValueError(f"action shape {array.shape} is invalid: expected (1,)")
        value = float(array.reshape(-1)[0])
    if not math.isfinite(value):
        raise ValueError(f"action={value!r} is invalid: must be finite")
    return value


def validate_actions(actions: Any, n_envs: int) -> np.ndarray:
    """Batched actions as float64 (N,); ValueError naming the entry if not real, finite or of
    shape (N,) / (N, 1)."""
    if (
        type(actions) is np.ndarray
        and actions.dtype.kind == "f"
        and actions.shape in ((n_envs,), (n_envs, 1))
    ):
        # The common case, checked with one reduction: the sum of finite values is finite
        # unless it overflows, and then the full check below finds nothing to report.
        array = actions.astype(np.float64, copy=False).reshape(n_envs)
        if math.isfinite(array.sum()):
            return array
    array = _numeric_array(actions, "actions").astype(np.float64, copy=False)
    if array.shape not in ((n_envs,), (n_envs, 1)):
        raise ValueError(f"actions shape {array.shape} is invalid: expected ({n_envs}, 1)")
    array = array.reshape(n_envs)
    if not np.isfinite(array).all():
        bad = int(np.flatnonzero(~np.isfinite(array))[0])
        raise ValueError(f"actions[{bad}]={array[bad]!r} is invalid: must be finite")
    return array
