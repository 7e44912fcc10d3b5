"""Gain conditions and convergence bounds of the paper, corrected where the print is wrong.

Lemma 1 and Theorem 1 of Ton, Kan & Mehta (2017) rest on three conditions:

* Robustness, Eq. (23): ``k_a2 > U_h / 2``, so the robust term dominates adversarial input.
* Finite-time convergence: from ``V' <= -k_s k_a1 |tt|^(alpha+1)`` with ``V = tt^2/2`` and
  ``k_s >= tanh(eps)`` in M_d, |tt| reaches 0 within::

      T <= |tt_0|^(1-alpha) / ((1 - alpha) k_a1 tanh(eps))

  The printed Eq. (27), ``|tt_0|^2 / (2^(zeta+1) (1 - zeta) k_a1 tanh(eps))`` with
  ``zeta = (alpha+1)/2``, drops the exponent (1 - zeta) on V(0); it is not an upper bound for
  small |tt_0|. :func:`printed_convergence_bound` keeps it for comparison only.
* Collision avoidance, Eq. (28) corrected: reach theta_d before crossing M_d at v_max::

      k_a1 > v_max |tt_0|^(1-alpha) / ((1 - alpha) tanh(eps) (r_d - r_o)),   |tt_0| <= pi/2

The model behind these has unbounded omega. With |omega| <= omega_max a robot that enters M_d
heading straight at the centre can only turn clear if r_d >= sqrt(r_o^2 + 2 r_o v_max/omega_max)
(the circle of radius v_max/omega_max tangent to its heading must miss the obstacle):
:func:`escape_radius`. That radius is necessary for any filter; the paper's guarantee is void
with a finite omega_max whenever the filter's demand exceeds it, which the report says.

Two conditions close gaps of the continuous-time argument (docs/guarantees.md):

* Singular line: beyond the obstacle the line through the goal point and the centre is the stable
  manifold of the field's saddle, which lies on the boundary; a robot held on it reaches the
  boundary. The harmonic filter offsets theta_d there by ``singular_offset`` toward a latched
  side, which an operator can only resist adversarially, so Eq. (23) covers it. It needs
  ``singular_offset > 0`` and ``singular_band > 0``.
* Discrete time: with the step guard on (:mod:`shared_env.model.guard`), no step's exact arc
  enters an obstacle, for every dt and every operator, provided the guard sees the true pose and
  applies the rate it chooses: no position/heading/speed noise, no actuator lag, and a start
  whose turning circles of radius v_max / Omega are clear (2 v_max / Omega <= r_h - r_o, with
  Omega = min(omega_max, 2 pi / dt)).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable
from dataclasses import dataclass

from shared_env.config import ConfigError, EnvConfig

#: The largest initial heading error the goal-point construction allows (Theorem 1).
MAX_INITIAL_ERROR = math.pi / 2


class GuaranteeWarning(UserWarning):
    """The configuration does not meet a condition of Lemma 1 / Theorem 1."""


def robust_gain_holds(k_a2: float, u_h_max: float) -> bool:
    """Eq. (23): k_a2 > U_h / 2."""
    return k_a2 > 0.5 * u_h_max


def convergence_time_bound(theta_tilde_0: float, k_a1: float, alpha: float, eps: float) -> float:
    """Corrected bound T on the time for |theta_tilde| to reach 0 inside M_d (see module doc)."""
    return abs(theta_tilde_0) ** (1.0 - alpha) / ((1.0 - alpha) * k_a1 * math.tanh(eps))


def printed_convergence_bound(theta_tilde_0: float, k_a1: float, alpha: float, eps: float) -> float:
    """Eq. (27) as printed, for comparison only: it is not an upper bound for small |tt_0|."""
    zeta = 0.5 * (alpha + 1.0)
    return theta_tilde_0**2 / (2.0 ** (zeta + 1.0) * (1.0 - zeta) * k_a1 * math.tanh(eps))


def minimum_k_a1(
    v_max: float,
    r_o: float,
    r_d: float,
    alpha: float,
    eps: float,
    theta_tilde_0: float = MAX_INITIAL_ERROR,
) -> float:
    """Corrected Eq. (28): the k_a1 above which T < (r_d - r_o) / v_max."""
    return (
        v_max * abs(theta_tilde_0) ** (1.0 - alpha) / ((1.0 - alpha) * math.tanh(eps) * (r_d - r_o))
    )


def printed_minimum_k_a1(
    v_max: float,
    r_o: float,
    r_d: float,
    alpha: float,
    eps: float,
    theta_tilde_0: float = MAX_INITIAL_ERROR,
) -> float:
    """Eq. (28) as printed (built on the printed Eq. 27), for comparison only."""
    zeta = 0.5 * (alpha + 1.0)
    return (
        v_max
        * theta_tilde_0**2
        / (2.0 ** (zeta + 1.0) * (1.0 - zeta) * math.tanh(eps) * (r_d - r_o))
    )


def escape_radius(r_o: float, v_max: float, omega_max: float) -> float:
    """Least r_d from which a head-on entry can turn clear at |omega| <= omega_max.

    Turning at the full rate from distance r_d, the robot follows a circle of radius
    R = v_max/omega_max whose closest approach to the centre is sqrt(r_d^2 + R^2) - R; it misses
    the obstacle when that exceeds r_o, i.e. r_d > sqrt(r_o^2 + 2 r_o R). For omega_max = inf the
    bound is r_o itself.
    """
    if math.isinf(omega_max):
        return r_o
    turn_radius = v_max / omega_max
    return math.sqrt(r_o * r_o + 2.0 * r_o * turn_radius)


@dataclass(frozen=True)
class GuaranteeReport:
    """Which conditions of the paper's guarantees a configuration meets."""

    robust_gain: bool
    required_k_a2: float
    convergence_gain: bool
    required_k_a1: float
    printed_required_k_a1: float
    convergence_time: float
    printed_convergence_time: float
    unbounded_rate: bool
    danger_radius: bool
    required_r_d_margin: float
    singular_line: bool = True
    discrete_time: bool = True
    discrete_time_problems: tuple[str, ...] = ()

    @property
    def holds(self) -> bool:
        """All conditions met: Properties 1 and 2 are guaranteed (in continuous time)."""
        return (
            self.robust_gain
            and self.convergence_gain
            and self.unbounded_rate
            and self.danger_radius
            and self.singular_line
            and self.discrete_time
        )

    def problems(self) -> list[str]:
        """Human-readable list of the conditions that fail."""
        out = []
        if not self.robust_gain:
            out.append(f"Eq. (23) fails: k_a2 must exceed U_h/2 = {self.required_k_a2:.4g}")
        if not self.convergence_gain:
            out.append(
                f"corrected Eq. (28) fails: k_a1 must exceed {self.required_k_a1:.4g} "
                f"(printed Eq. 28 would ask {self.printed_required_k_a1:.4g})"
            )
        if not self.unbounded_rate:
            out.append(
                "omega is bounded: Theorem 1 assumes unbounded omega, so the guarantee is void "
                "whenever the filter's demand exceeds omega_max"
            )
        if not self.danger_radius:
            out.append(
                f"r_d - r_o is below {self.required_r_d_margin:.4g} m, the least margin from "
                "which a head-on entry can turn clear at omega_max"
            )
        if not self.singular_line:
            out.append(
                "the singular-line offset is off (singular_offset or singular_band is 0): an "
                "operator can hold the robot on the saddle's stable manifold"
            )
        if not self.discrete_time:
            out.append(
                "the discrete-time step guarantee is void: "
                + "; ".join(self.discrete_time_problems)
            )
        return out


def check_guarantees(
    config: EnvConfig,
    obstacle_radii: Iterable[tuple[float, float]] = (),
    hysteresis_margins: Iterable[float] = (),
) -> GuaranteeReport:
    """Report Eq. (23), corrected Eq. (28) and the rate-limit conditions for a configuration.

    Args:
        config: the environment configuration.
        obstacle_radii: (r_o, r_d) of each obstacle, robot radius included; the worst obstacle
            (smallest r_d - r_o) decides. Without obstacles only the gain conditions are checked.
        hysteresis_margins: r_h - r_o of each obstacle, for the discrete-time condition.
    """
    ctrl = config.controller
    v_max = config.robot.speed_bound
    omega_max = config.robot.omega_max
    radii = list(obstacle_radii)
    if radii:
        r_o, r_d = min(radii, key=lambda pair: pair[1] - pair[0])
        required = minimum_k_a1(v_max, r_o, r_d, ctrl.alpha, ctrl.eps)
        printed = printed_minimum_k_a1(v_max, r_o, r_d, ctrl.alpha, ctrl.eps)
        worst_escape = max(escape_radius(a, v_max, omega_max) - a for a, _ in radii)
        danger_ok = all(b >= escape_radius(a, v_max, omega_max) for a, b in radii)
    else:
        required = printed = 0.0
        worst_escape = 0.0
        danger_ok = True
    discrete = discrete_time_problems(config, hysteresis_margins)
    return GuaranteeReport(
        robust_gain=robust_gain_holds(ctrl.k_a2, config.U_h),
        required_k_a2=0.5 * config.U_h,
        convergence_gain=ctrl.k_a1 > required,
        required_k_a1=required,
        printed_required_k_a1=printed,
        convergence_time=convergence_time_bound(MAX_INITIAL_ERROR, ctrl.k_a1, ctrl.alpha, ctrl.eps),
        printed_convergence_time=printed_convergence_bound(
            MAX_INITIAL_ERROR, ctrl.k_a1, ctrl.alpha, ctrl.eps
        ),
        unbounded_rate=math.isinf(omega_max),
        danger_radius=danger_ok,
        required_r_d_margin=worst_escape,
        singular_line=ctrl.singular_offset > 0.0 and ctrl.singular_band > 0.0,
        discrete_time=not discrete,
        discrete_time_problems=tuple(discrete),
    )


def discrete_time_problems(
    config: EnvConfig, hysteresis_margins: Iterable[float] = ()
) -> list[str]:
    """What voids the step guard's discrete-time guarantee (:mod:`shared_env.model.guard`).

    ``hysteresis_margins``: r_h - r_o of each obstacle (a start lies at least this far from its
    boundary); the least decides whether every start is recoverable.
    """
    robot = config.robot
    problems = []
    if not config.controller.step_guard:
        problems.append("the step guard is off (controller.step_guard)")
    for name in ("position_noise", "heading_noise", "speed_noise"):
        if getattr(robot, name) > 0.0:
            problems.append(f"robot.{name} > 0: the guard does not see the true motion")
    if robot.actuator_tau > 0.0:
        problems.append("robot.actuator_tau > 0: the rate the guard picks is not the one applied")
    margins = list(hysteresis_margins)
    if margins:
        omega = min(robot.omega_max, 2.0 * math.pi / config.dt)
        diameter = 2.0 * robot.speed_bound / omega
        if diameter > min(margins):
            problems.append(
                f"a start may not be recoverable: the turning circle's diameter "
                f"2 v_max / Omega = {diameter:.4g} m exceeds r_h - r_o = {min(margins):.4g} m"
            )
    return problems


def enforce_guarantees(report: GuaranteeReport, policy: str, context: str) -> None:
    """Warn, raise ConfigError, or stay silent, as ``policy`` says.

    Python's warning filters show a given message once per location by default.
    """
    problems = report.problems()
    if not problems or policy == "ignore":
        return
    message = f"{context}: the paper's guarantees do not hold: " + "; ".join(problems)
    if policy == "raise":
        raise ConfigError(message + " (set config guarantees='warn' or 'ignore' to allow)")
    warnings.warn(message, GuaranteeWarning, stacklevel=3)
