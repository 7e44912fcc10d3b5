"""The paper's autonomy input: terminal sliding mode on the harmonic field (Eq. 2, 6, 12).

With theta_tilde = wrap(theta - theta_d) (Eq. 6) the autonomy input is (Eq. 12)::

    u_a = -( k_a1 sgn(tt)|tt|^alpha - theta_d_dot/k_s
             + (k_a2/k_s) |sgn(u_h) + sgn(tt)| |sgn(u_h)| sgn(tt) )

and the applied rate is omega = k_s u_a + (1 - k_s) u_h (Eq. 2). The product k_s u_a is formed
directly, so no 1/k_s is ever computed from a tiny k_s::

    k_s u_a = -k_s k_a1 sgn(tt)|tt|^alpha + theta_d_dot
              - k_a2 |sgn(u_h) + sgn(tt)| |sgn(u_h)| sgn(tt)

The robust term is non-zero only for adversarial input, sgn(u_h) = sgn(tt) != 0, where it equals
-2 k_a2 sgn(tt); Eq. (23) asks k_a2 > U_h/2 so that it dominates (1 - k_s) u_h.
"""

from __future__ import annotations

import math

from shared_env.model.field import sgn, wrap_angle
from shared_env.sim.jit import jit


@jit
def robust_term(u_h: float, theta_tilde: float, k_a2: float) -> float:
    """k_a2 |sgn(u_h) + sgn(tt)| |sgn(u_h)| sgn(tt), the last term of Eq. (12) times k_s."""
    s_h = sgn(u_h)
    s_t = sgn(theta_tilde)
    return k_a2 * abs(s_h + s_t) * abs(s_h) * s_t


@jit
def is_adversarial(u_h: float, theta_tilde: float) -> bool:
    """The operator pushes the heading error further: sgn(u_h) == sgn(theta_tilde) != 0."""
    s_h = sgn(u_h)
    return s_h != 0.0 and s_h == sgn(theta_tilde)


@jit
def shared_command(
    theta: float,
    theta_d: float,
    theta_d_dot: float,
    u_h: float,
    k_s: float,
    k_a1: float,
    k_a2: float,
    alpha: float,
):
    """omega of Eq. (2) with u_a of Eq. (12) in the cancelled form; returns (omega, u_a, tt).

    ``u_a`` is reported as ``(k_s u_a)/k_s`` for diagnostics and is 0 where k_s = 0.
    """
    theta_tilde = wrap_angle(theta - theta_d)
    if k_s <= 0.0:
        return u_h, 0.0, theta_tilde
    ks_ua = (
        -k_s * k_a1 * sgn(theta_tilde) * math.pow(abs(theta_tilde), alpha)
        + theta_d_dot
        - robust_term(u_h, theta_tilde, k_a2)
    )
    return ks_ua + (1.0 - k_s) * u_h, ks_ua / k_s, theta_tilde
