"""How the kernel is compiled (shared_env.sim.jit)."""

from __future__ import annotations

import math
import subprocess
import sys

import numba
import pytest

from shared_env.model.field import sink_terms

pytestmark = pytest.mark.skipif(numba.config.DISABLE_JIT, reason="compiled semantics")


def test_the_kernel_divides_with_numpys_error_model():
    """A float division by zero in the compiled kernel gives inf or nan, as in NumPy, rather than
    raising ZeroDivisionError: the kernel is compiled without Python's zero test before each
    division (jit's module docstring). The sink's field at the goal itself divides 0 by 0."""
    fx, fy, jxx, jxy, jyy = sink_terms(1.0, 2.0, 1.0, 2.0)
    assert all(math.isnan(value) for value in (fx, fy, jxx, jxy, jyy))
    fx, fy, *_ = sink_terms(3.0, 2.0, 1.0, 2.0)
    assert (fx, fy) == (-0.5, -0.0)


#: Compiles the kernel's observation writer (which inlines several levels of kernel functions)
#: in a fresh process, uncached, with the inliner's shared copy on or off, and prints a digest of
#: the assembly.
_COMPILE_OBSERVATION = """
import hashlib, sys
import shared_env.sim.jit as jit
from shared_env.sim import kernel
if sys.argv[1] == "off":
    jit._in_package = lambda function: False
arrays = kernel.allocate(2, 4, 20, 4)
compiled = jit.kernel_njit()(kernel.write_observation.py_func)
compiled(0, arrays, False)
print(hashlib.sha256(compiled.inspect_asm(compiled.signatures[0]).encode()).hexdigest())
"""


def test_the_shared_copy_of_inlined_ir_compiles_to_the_same_assembly():
    """The inliner's copy that shares each function's scope between its blocks
    (jit._install_inline_copy, which cut the first compile by about 60%) gives machine code
    identical, byte for byte, to numba's own copy: the same kernel function compiled in two
    fresh processes, with the shared copy and with numba's, prints the same digest."""
    digests = []
    for mode in ("on", "off"):
        run = subprocess.run(
            [sys.executable, "-c", _COMPILE_OBSERVATION, mode],
            capture_output=True,
            text=True,
            check=True,
        )
        digests.append(run.stdout.strip())
    assert len(digests[0]) == 64
    assert digests[0] == digests[1]


def _untyped_blocks(function):
    """The untyped IR blocks of a Python function, as numba's front end builds them."""
    from numba.core.compiler import run_frontend

    return run_frontend(function).blocks


def test_the_inliner_copies_each_scope_once_and_leaves_the_source_alone():
    """While a kernel function is being inlined, jit's copy copies all the blocks of one scope
    with one memo: the copies share a single new scope (numba's own per-block copy gives each
    block a scope of its own, which the test also shows), they equal the source blocks, and the
    source keeps its scope. Outside an inline the copy is plain ``copy.deepcopy``."""
    from numba.core import inline_closurecall

    from shared_env.sim import jit
    from shared_env.sim.kernel import write_observation_at

    shared = inline_closurecall.copy
    assert isinstance(shared, jit._ScopeSharingCopy)
    assert shared.memos is None
    blocks = _untyped_blocks(write_observation_at.py_func)
    assert len(blocks) > 3
    (scope,) = {id(block.scope): block.scope for block in blocks.values()}.values()

    per_block = [shared.deepcopy(block) for block in blocks.values()]
    assert len({id(block.scope) for block in per_block}) == len(blocks)

    shared.memos = {}
    try:
        copies = [shared.deepcopy(block) for block in blocks.values()]
    finally:
        shared.memos = None
    assert len({id(block.scope) for block in copies}) == 1
    assert copies[0].scope is not scope
    assert copies == list(blocks.values())
    assert all(block.scope is scope for block in blocks.values())
    assert shared.memos is None
