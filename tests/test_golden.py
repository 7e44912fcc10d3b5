"""The golden trajectories (tests/golden): every recorded case replays bit for bit.

They pin the behaviour of the single and the vector env over a fixed set of scenarios, filters,
operators and configurations, so that a change of layout or of the kernel's plumbing cannot
change a trajectory unnoticed. A deliberate change of behaviour regenerates them with
``python -m tests.golden.cases`` and says why in its commit.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.golden import cases

GOLDEN = np.load(cases.GOLDEN_PATH)


def _compare(prefix: str, result: dict[str, np.ndarray]) -> None:
    for field, value in result.items():
        expected = GOLDEN[f"{prefix}_{field}"]
        assert value.shape == expected.shape, f"{prefix}_{field}: shape differs"
        np.testing.assert_allclose(
            value, expected, rtol=0.0, atol=0.0, equal_nan=True, err_msg=f"{prefix}_{field}"
        )


@pytest.mark.parametrize("k", range(len(cases.SINGLE_CASES)))
def test_single_env_matches_golden(k: int) -> None:
    _compare(f"single{k}", cases.run_single(cases.SINGLE_CASES[k]))


@pytest.mark.parametrize("k", range(len(cases.VECTOR_CASES)))
def test_vector_env_matches_golden(k: int) -> None:
    _compare(f"vector{k}", cases.run_vector(cases.VECTOR_CASES[k]))


def test_golden_check_can_fail() -> None:
    """A one-ulp-scale change of a gain is caught: the comparison is not vacuous."""
    scenario, filter_name, operator, config, seed = cases.SINGLE_CASES[0]
    changed = (scenario, filter_name, operator, {**config, "k_a1": 1.5 + 1e-6}, seed)
    with pytest.raises(AssertionError):
        _compare("single0", cases.run_single(changed))
