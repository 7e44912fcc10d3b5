"""Checking the joystick deflections sent to the env before they reach the kernel.

An action is a real number: a Python int or float, or a NumPy array of an integer or floating
dtype. Anything else (None, a string, bytes, a complex number, a bool, an object array) raises
``ValueError`` naming what was given, as do NaN, inf and a wrong shape. Values outside [-1, 1]
are accepted here; the kernel clips them (documented in the env).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numba
import numpy as np

from shared_env.sim.jit import direct, jit_entry

#: NumPy dtype kinds accepted as actions: signed and unsigned integers and floats.
NUMERIC_KINDS = "iuf"


def _numeric_array(value: Any, name: str) -> np.ndarray:
    """``value`` as a NumPy array of a real numeric dtype; ValueError naming it otherwise."""
    if value is None or isinstance(value, (str, bytes, bytearray, complex, bool)):
        raise ValueError(f"{name}={value!r} is invalid: expected real numbers")
    if isinstance(value, np.ma.MaskedArray):
        if np.ma.is_masked(value):
            masked = np.flatnonzero(np.ma.getmaskarray(value)).tolist()
            raise ValueError(
                f"{name} is invalid: a masked array whose entries {masked} are masked (no value)"
            )
        value = value.data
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
    if type(action) is np.ndarray and action.shape == (1,) and action.dtype.kind in NUMERIC_KINDS:
        value = float(action[0])
    else:
        array = _numeric_array(action, "action")
        if array.shape not in ((), (1,)):
            raise ValueError(f"action shape {array.shape} is invalid: expected (1,)")
        value = float(array.reshape(-1)[0])
    if not math.isfinite(value):
        raise ValueError(f"action={value!r} is invalid: must be finite")
    return value


@jit_entry
def copy_finite(source, target) -> int:
    """Copy ``source`` into the float64 ``target`` (same length) up to its first entry that is
    not finite; returns that entry's index, or -1 when every entry is finite and copied."""
    for i in range(source.shape[0]):
        value = np.float64(source[i])
        if not math.isfinite(value):
            return i
        target[i] = value
    return -1


#: The compiled :func:`copy_finite` for C-contiguous float64 targets, by the source's dtype,
#: byte order included (made on first use; :func:`shared_env.sim.jit.direct`). Only aligned,
#: C-contiguous sources in the machine's byte order reach it: the entry does not check its
#: arguments' types.
_COPY_FINITE: dict[np.dtype, Callable[[np.ndarray, np.ndarray], int]] = {}

#: Source dtypes the compiled copy takes: float32 (what stable-baselines3 policies give) and
#: float64.
_FAST_DTYPES = "fd"


def _copy_finite_entry(dtype: np.dtype) -> Callable[[np.ndarray, np.ndarray], int]:
    entry = _COPY_FINITE.get(dtype)
    if entry is None:
        example = np.zeros(1, dtype=dtype)
        entry = _COPY_FINITE[dtype] = direct(copy_finite, example, np.zeros(1))
    return entry


def validate_actions(actions: Any, n_envs: int, out: np.ndarray | None = None) -> np.ndarray:
    """Batched actions as float64 (N,); ValueError naming the entry if not real, finite or of
    shape (N,) / (N, 1).

    ``out``: a C-contiguous float64 array of shape (N,) that receives the values and is returned
    (the vector env keeps one, so a step allocates nothing here); without it a new array, or a
    view of ``actions`` when it already is float64 of shape (N,) or (N, 1), is returned. With
    ``out``, a float32 or float64 array (C-contiguous, aligned, in the machine's byte order; any
    other goes through NumPy) is copied and checked in one compiled pass
    (:func:`copy_finite`): 1.6-1.9 us at N = 1024, against 3.7-4.6 us for NumPy's conversion
    and reduction.
    """
    if (
        out is not None
        and type(actions) is np.ndarray
        and actions.dtype.char in _FAST_DTYPES
        and actions.dtype.isnative
        and actions.shape in ((n_envs,), (n_envs, 1))
        and actions.flags.c_contiguous
        and actions.flags.aligned
        and not numba.config.DISABLE_JIT
    ):
        bad = _copy_finite_entry(actions.dtype)(actions.reshape(n_envs), out)
        if bad < 0:
            return out
        value = float(actions.reshape(n_envs)[bad])
        raise ValueError(f"actions[{bad}]={value!r} is invalid: must be finite")
    array = _numeric_array(actions, "actions").astype(np.float64, copy=False)
    if array.shape not in ((n_envs,), (n_envs, 1)):
        raise ValueError(f"actions shape {array.shape} is invalid: expected ({n_envs}, 1)")
    array = array.reshape(n_envs)
    if not np.isfinite(array).all():
        bad = int(np.flatnonzero(~np.isfinite(array))[0])
        raise ValueError(f"actions[{bad}]={float(array[bad])!r} is invalid: must be finite")
    if out is None:
        return array
    out[:] = array
    return out
