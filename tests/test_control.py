"""The autonomy input of Eq. (12) and the fused rate of Eq. (2)."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from shared_env.model.control import is_adversarial, robust_term, shared_command
from shared_env.model.field import wrap_angle


def sgn(x):
    return (x > 0) - (x < 0)


def eq12_direct(theta_tilde, theta_d_dot, u_h, k_s, k_a1, k_a2, alpha):
    """u_a exactly as printed in Eq. (12), with the divisions by k_s."""
    return -(
        k_a1 * sgn(theta_tilde) * abs(theta_tilde) ** alpha
        - theta_d_dot / k_s
        + (k_a2 / k_s) * abs(sgn(u_h) + sgn(theta_tilde)) * abs(sgn(u_h)) * sgn(theta_tilde)
    )


@given(
    st.floats(-math.pi, math.pi),
    st.floats(-math.pi, math.pi),
    st.floats(-5, 5),
    st.floats(-2, 2),
    st.floats(0.01, 1.0),
    st.floats(0.1, 20),
    st.floats(0, 3),
    st.floats(0.1, 0.9),
)
def test_cancelled_form_equals_eq_12_and_eq_2(
    theta, theta_d, theta_d_dot, u_h, k_s, k_a1, k_a2, alpha
):
    omega, u_a, theta_tilde = shared_command(
        theta, theta_d, theta_d_dot, u_h, k_s, k_a1, k_a2, alpha
    )
    assert theta_tilde == wrap_angle(theta - theta_d)
    direct = eq12_direct(theta_tilde, theta_d_dot, u_h, k_s, k_a1, k_a2, alpha)
    assert math.isclose(u_a, direct, rel_tol=1e-9, abs_tol=1e-9)
    assert math.isclose(omega, k_s * direct + (1 - k_s) * u_h, rel_tol=1e-9, abs_tol=1e-9)


def test_no_authority_means_the_operator_alone():
    omega, u_a, _ = shared_command(0.3, 0.0, 10.0, 1.5, 0.0, 1.0, 1.2, 0.5)
    assert omega == 1.5 and u_a == 0.0


def test_tiny_allocation_stays_finite():
    omega, _, _ = shared_command(0.3, 0.0, 0.2, 1.0, 1e-300, 1.0, 1.2, 0.5)
    assert math.isfinite(omega)


@given(st.floats(-2, 2), st.floats(-math.pi, math.pi), st.floats(0, 3))
def test_robust_term_acts_only_against_adversarial_input(u_h, theta_tilde, k_a2):
    term = robust_term(u_h, theta_tilde, k_a2)
    if is_adversarial(u_h, theta_tilde):
        assert term == 2 * k_a2 * sgn(theta_tilde)
    else:
        assert term == 0.0


def test_adversarial_definition():
    assert is_adversarial(1.0, 0.2) and is_adversarial(-1.0, -0.2)
    assert (
        not is_adversarial(1.0, -0.2)
        and not is_adversarial(0.0, 0.2)
        and not is_adversarial(1.0, 0.0)
    )
