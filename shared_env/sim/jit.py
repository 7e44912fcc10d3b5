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

Error model. The kernel is compiled with numba's ``error_model="numpy"``: a float division
by zero gives inf or nan, as in NumPy, instead of raising ZeroDivisionError. Python's model puts a
test and a branch before every division, and keeps the compiler from vectorising any loop that
divides (the observation's bearings, :func:`shared_env.sim.kernel.write_bearings`). Every
division of the kernel is either guarded or has a denominator that the configuration's checks
keep positive; the results of all other divisions are the same under both models. With
``NUMBA_DISABLE_JIT=1`` the plain Python functions keep Python's semantics.

Caching. Numba's own cache checks only the source file of the function it compiled, but the
kernel's entry points inline functions from many modules (a filter's step, the field, the
plant): after an edit of one of those, numba would load stale machine code. The kernel's
functions are therefore cached under a stamp of every source file of ``shared_env.model``,
``shared_env.sim`` and ``shared_env.filters`` together (:class:`KernelCacheLocator`), so any
change there recompiles. The cache lives next to the sources when that folder is writable,
else in ``$SHARED_ENV_CACHE_DIR`` or ``~/.cache/shared_env``.
"""

from __future__ import annotations

import copy
import hashlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba

#: The folders whose sources make up the compiled kernel.
_PACKAGE = Path(__file__).resolve().parents[1]
_KERNEL_FOLDERS = ("model", "sim", "filters")


def kernel_source_stamp() -> str:
    """A digest of every source file the compiled kernel is built from, and numba's version."""
    digest = hashlib.sha256(numba.__version__.encode())
    for folder in _KERNEL_FOLDERS:
        for path in sorted((_PACKAGE / folder).glob("*.py")):
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


_STAMP = kernel_source_stamp()


def _user_cache_dir() -> str:
    """The cache folder outside the tree: ``$SHARED_ENV_CACHE_DIR`` or ``~/.cache/shared_env``."""
    return os.environ.get("SHARED_ENV_CACHE_DIR") or os.path.join(
        os.path.expanduser("~"), ".cache", "shared_env"
    )


def _writable(folder: str | Path) -> bool:
    """Whether files can be written in ``folder`` (made if missing): a probe file is written and
    removed, since permission bits do not tell (read-only mounts, other owners). Each call's
    probe has a name of its own, so processes and threads that probe the folder at once (pool
    workers starting together) do not remove each other's probe and conclude it is read-only."""
    try:
        os.makedirs(folder, exist_ok=True)
        handle, probe = tempfile.mkstemp(dir=folder, prefix=".shared_env_write_probe-")
        os.close(handle)
        os.unlink(probe)
    except OSError:
        return False
    return True


def _in_package(path: str) -> bool:
    """Whether the source file ``path`` lies inside this package: the functions whose compiled
    code the kernel's cache keeps and whose inlining :func:`_install_inline_copy` changes."""
    try:
        return Path(path).resolve().is_relative_to(_PACKAGE)
    except (OSError, ValueError):
        return False


def _install_cache_locator() -> None:
    try:
        from numba.core import caching
    except ImportError:  # pragma: no cover - numba without its caching module
        return
    base = getattr(caching, "_CacheLocator", None)
    mixin = getattr(caching, "_SourceFileBackedLocatorMixin", None)
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    if base is None or mixin is None or impl is None:  # pragma: no cover - other numba
        return
    stamp = _STAMP

    class KernelCacheLocator(mixin, base):
        """Cache the kernel's functions under :func:`kernel_source_stamp`."""

        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            in_tree = os.path.join(os.path.dirname(py_file), "__pycache__")
            user = _user_cache_dir()
            subpath = self.get_suitable_cache_subpath(py_file)
            self._in_tree = in_tree
            self._user = os.path.join(user, subpath)
            self._cache_path = in_tree

        def ensure_cache_path(self):
            self._cache_path = self._in_tree if _writable(self._in_tree) else self._user
            os.makedirs(self._cache_path, exist_ok=True)

        def get_cache_path(self):
            return self._cache_path

        def get_source_stamp(self):
            return stamp

        @classmethod
        def from_function(cls, py_func, py_file):
            if not _in_package(py_file) or not os.path.exists(py_file):
                return None
            return super().from_function(py_func, py_file)

    if not any(c.__name__ == "KernelCacheLocator" for c in impl._locator_classes):
        impl._locator_classes = [KernelCacheLocator, *impl._locator_classes]


_install_cache_locator()


class _ScopeSharingCopy:
    """The ``copy`` module as numba's inliner sees it while it inlines a kernel function: a
    block of IR is deep-copied with one memo for every block of the same scope, so a scope and
    its variables are copied once per function instead of once per block
    (:func:`_install_inline_copy`). Outside such an inline, and for anything but a block, it is
    the ``copy`` module."""

    def __init__(self) -> None:
        #: id(scope) -> deepcopy memo, for the inline in progress (None: no sharing)
        self.memos: dict[int, dict[int, Any]] | None = None

    def deepcopy(self, value: Any, memo: dict[int, Any] | None = None) -> Any:
        if memo is None and self.memos is not None and hasattr(value, "scope"):
            memo = self.memos.setdefault(id(value.scope), {})
        return copy.deepcopy(value, memo)

    def __getattr__(self, name: str) -> Any:
        return getattr(copy, name)


def _install_inline_copy() -> None:
    """Make numba's inlining of the kernel's functions copy each function's IR once.

    The kernel's functions are inlined into its entry points at numba's IR level
    (``inline="always"``, :data:`jit`), and ``InlineWorker.inline_ir`` copies the callee's IR
    block by block with ``copy.deepcopy``, each block with a memo of its own. Every variable
    refers to the function's scope, which holds every variable of the function, so each block's
    copy copied the whole scope again: the work grew as blocks times variables, and for the
    step's entry, which inlines the whole control period, it was most of the first compile
    (``batch_chunks`` took 225 s before and 81 s after on a 2 GHz Zen 1 core). Here the blocks
    of one scope are copied with one memo, as a single ``deepcopy`` of the function would copy
    them. The copy is the same IR with the sharing of the original (one scope, one object per
    variable), which the inliner then renames and merges into the caller's scope as before;
    the compiled code is the same, byte for byte (``tests/test_jit.py`` compares the
    assembly). The memos last for one ``inline_ir`` call, so every inline copies afresh.

    Only the inlining of functions of this package is changed; numba versions whose inliner is
    laid out differently compile as before.
    """
    try:
        from numba.core import inline_closurecall
    except ImportError:  # pragma: no cover - numba without the inliner module
        return
    worker = getattr(inline_closurecall, "InlineWorker", None)
    original = getattr(worker, "inline_ir", None)
    if original is None or getattr(inline_closurecall, "copy", None) is not copy:
        return  # another layout, or installed already
    shared = _ScopeSharingCopy()

    def inline_ir(self: Any, caller_ir: Any, block: Any, i: int, callee_ir: Any, *args, **kwargs):
        outer = shared.memos
        source = getattr(getattr(callee_ir, "func_id", None), "filename", None)
        shared.memos = {} if source is not None and _in_package(source) else None
        try:
            return original(self, caller_ir, block, i, callee_ir, *args, **kwargs)
        finally:
            shared.memos = outer

    inline_closurecall.copy = shared
    worker.inline_ir = inline_ir


_install_inline_copy()

_MARKED: list[bool] = []


def _marker_folder() -> Path:
    """Where the compiled-kernel marker lives: beside the kernel's cache in the tree when that
    folder is writable, else ``$SHARED_ENV_CACHE_DIR`` or ``~/.cache/shared_env``."""
    in_tree = _PACKAGE / "sim" / "__pycache__"
    return in_tree if _writable(in_tree) else Path(_user_cache_dir())


def kernel_compiled() -> bool:
    """Whether this machine has run the kernel of these sources before, so that its compiled
    code loads from the cache (always True with ``NUMBA_DISABLE_JIT``). The command line says
    when it is False that the first run compiles (one to two minutes)."""
    if numba.config.DISABLE_JIT:
        return True
    return (_marker_folder() / f"kernel-{_STAMP[:16]}.compiled").exists()


def _mark_compiled() -> None:
    """Leave the marker :func:`kernel_compiled` looks for (once per process; best effort)."""
    if _MARKED:
        return
    _MARKED.append(True)
    folder = _marker_folder()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / f"kernel-{_STAMP[:16]}.compiled").touch()
    except OSError:
        pass


def _njit(**options):
    try:
        decorator = numba.njit(_nrt=False, error_model="numpy", **options)
    except (TypeError, KeyError, ValueError):  # pragma: no cover - older/newer numba
        decorator = numba.njit(error_model="numpy", **options)
    return decorator


def kernel_njit(**options: Any) -> Callable[..., Any]:
    """numba's ``njit`` with the kernel's compile options (no reference counting, NumPy's error
    model) and without the cache: for code outside the package that calls the kernel's inlined
    functions, such as ``benchmarks/step_stages.py``, whose cached machine code numba would not
    know to rebuild when the kernel changes."""
    return _njit(**options)


#: Compile a kernel function and inline it into its jitted callers (numba IR inlining): the
#: kernel's small functions take many arrays, and a call per function per env-step cost more
#: than their work. Called from Python, such a function is compiled on its own.
jit = _njit(cache=True, nogil=True, inline="always")

#: Compile an entry point of the kernel that stays a call (one per env-step or reset): inlining
#: it too would only multiply compile time.
jit_entry = _njit(cache=True, nogil=True)


def _fetch_add_python(counter: Any, index: int, value: int) -> int:
    old = int(counter[index])
    counter[index] = old + value
    return old


def _make_fetch_add() -> Callable[..., int]:
    from numba.core import cgutils, types
    from numba.extending import intrinsic

    @intrinsic
    def fetch_add(typingctx, counter, index, value):
        """Atomically add ``value`` to ``counter[index]`` (int64 array); returns the old value."""
        signature = types.int64(counter, types.intp, types.int64)

        def codegen(context, builder, sig, args):
            array_type = sig.args[0]
            array = context.make_array(array_type)(context, builder, args[0])
            pointer = cgutils.get_item_pointer(context, builder, array_type, array, [args[1]])
            return builder.atomic_rmw("add", pointer, args[2], "seq_cst")

        return signature, codegen

    return fetch_add


#: ``fetch_add(counter, index, value)``: add ``value`` to the int64 ``counter[index]`` and return
#: its previous value, atomically in compiled code (one ``lock xadd``), so threads running the
#: same kernel can share out work without the GIL. With the JIT disabled it is a plain (not
#: thread-safe) Python function, and batch steps then run on one thread.
fetch_add = _fetch_add_python if numba.config.DISABLE_JIT else _make_fetch_add()


def direct(function: Callable[..., Any], *example_args: Any) -> Callable[..., Any]:
    """``function``'s machine code for the types of ``example_args``, called without dispatch.

    A call through a numba dispatcher first works out the types of its arguments; for the
    kernel's tuple of 18 arrays that took several microseconds, more than an env-step. The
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
    _mark_compiled()
    return overloads[signature].entry_point
