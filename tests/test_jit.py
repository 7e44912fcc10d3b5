"""How the kernel is compiled (shared_env.sim.jit)."""

from __future__ import annotations

import math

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
