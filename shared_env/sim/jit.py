"""The one place that decides how the step kernel is compiled.

Every function of the math modules and the kernel is decorated with :data:`jit`, the kernel's
per-env entry points with :data:`jit_entry`. With numba available
and ``NUMBA_DISABLE_JIT`` unset they are compiled in nopython mode (cached on disk); with
``NUMBA_DISABLE_JIT=1`` numba returns the plain Python functions, so the same code runs as pure
Python for debugging and coverage.

The kernel never allocates: every array it touches is preallocated by the caller. That lets it
be compiled without numba's reference counting (``_nrt=False``), which otherwise puts atomic
increments on every array passed between the kernel's small functions and made a step several
times slower. Numba versions that do not know the option compile with reference counting.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numba


def _njit(**options):
    try:
        decorator = numba.njit(_nrt=False, **options)
    except (TypeError, KeyError, ValueError):  # pragma: no cover - older/newer numba
        decorator = numba.njit(**options)
    return decorator


#: Compile a kernel function and inline it into its jitted callers (numba IR inlining): the
#: kernel's small functions take many arrays, and a call per function per env-step cost more
#: than their work. Called from Python, such a function is compiled on its own.
jit = _njit(cache=True, nogil=True, inline="always")

#: Compile an entry point of the kernel that stays a call (one per env-step or reset): inlining
#: it too would only multiply compile time.
jit_entry = _njit(cache=True, nogil=True)

#: Compile a batched kernel whose outer loop is ``numba.prange``.
jit_parallel = _njit(cache=True, nogil=True, parallel=True)

prange = numba.prange


def direct(function: Callable[..., Any], *example_args: Any) -> Callable[..., Any]:
    """``function``'s machine code for the types of ``example_args``, called without dispatch.

    A call through a numba dispatcher first works out the types of its arguments; for the
    kernel's tuple of 17 arrays that took several microseconds, more than an env-step. The
    returned callable is the compiled entry point of that one signature (compiled or loaded from
    the cache here if need be): it must only be given arguments of the same types, which the
    kernel's callers guarantee by passing the arrays they allocated (C-contiguous, fixed dtypes).
    With the JIT disabled it is ``function`` itself.
    """
    overloads = getattr(function, "overloads", None)
    if overloads is None:  # NUMBA_DISABLE_JIT: a plain Python function
        return function
    signature = tuple(numba.typeof(arg) for arg in example_args)
    if signature not in overloads:
        function.compile(signature)
    return overloads[signature].entry_point
