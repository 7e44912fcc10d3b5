"""Zones, k_s (Eq. 13-16) and the switching state machine of Sec. 3.4."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from shared_env.model.allocation import (
    ZONE_DANGER,
    ZONE_HYSTERESIS,
    ZONE_SAFE,
    k_s1,
    k_s2,
    update_allocation,
)

R_O, R_D, R_H = 0.37, 0.9, 1.1
BETA, GAMMA, EPS = 1.0, 1.0, 0.1


def test_k_s1_limits():
    assert k_s1(R_D, R_O, R_D, BETA, EPS) == math.tanh(EPS)
    assert math.isclose(k_s1(R_O, R_O, R_D, BETA, EPS), math.tanh(BETA + EPS))


def test_k_s2_limits():
    assert k_s2(R_H, R_D, R_H, GAMMA, EPS) == 0.0
    assert math.isclose(k_s2(R_D, R_D, R_H, GAMMA, EPS), math.tanh(EPS) * math.tanh(GAMMA))


@given(st.floats(0.1, 50.0))
def test_jump_on_leaving_danger_set_is_tanh_eps_times_one_minus_tanh_gamma(gamma):
    """k_s2 ~ k_s1 at d = r_d (Sec. 3.1): the jump is tanh(eps)(1 - tanh(gamma)) -> 0."""
    jump = k_s1(R_D, R_O, R_D, BETA, EPS) - k_s2(R_D, R_D, R_H, gamma, EPS)
    assert math.isclose(jump, math.tanh(EPS) * (1 - math.tanh(gamma)), abs_tol=1e-15)
    assert jump >= 0.0


@given(st.floats(R_O, R_D), st.floats(R_O, R_D))
def test_k_s1_decreases_with_distance(d1, d2):
    lo, hi = min(d1, d2), max(d1, d2)
    assert k_s1(lo, R_O, R_D, BETA, EPS) >= k_s1(hi, R_O, R_D, BETA, EPS)
    assert math.tanh(EPS) <= k_s1(hi, R_O, R_D, BETA, EPS) < 1.0


def run_machine(distance_rows, obstacles, hysteresis=True):
    """Feed rows of distances through the state machine; returns (active, switched, k_s, zone)."""
    active = -1
    out = []
    for row in distance_rows:
        d = np.asarray(row, dtype=float)
        active, switched, k_s, zone = update_allocation(
            d, obstacles, len(obstacles), active, BETA, GAMMA, EPS, hysteresis
        )
        out.append((active, switched, k_s, zone))
    return out


ONE = np.array([[0.0, 0.0, R_O, R_D, R_H]])


def test_every_transition_of_the_hysteresis_machine():
    path = [2.0, 1.0, 0.8, 0.6, 0.95, 0.85, 1.05, 1.2, 1.0, 2.0]
    out = run_machine([[d] for d in path], ONE)
    zones = [z for *_, z in out]
    actives = [a for a, *_ in out]
    assert zones == [
        ZONE_SAFE,
        ZONE_HYSTERESIS,
        ZONE_DANGER,
        ZONE_DANGER,
        ZONE_HYSTERESIS,
        ZONE_DANGER,
        ZONE_HYSTERESIS,
        ZONE_SAFE,
        ZONE_HYSTERESIS,
        ZONE_SAFE,
    ]
    # M_s -> M_h: the field stays off (k_s0 = 0, Eq. 14).
    assert actives[1] == -1 and out[1][2] == 0.0
    # M_h -> M_d: switched on once, k_s = k_s1.
    assert out[2][1] and not out[3][1]
    assert out[2][2] == k_s1(0.8, R_O, R_D, BETA, EPS)
    # M_d -> M_h: the field stays on with k_s2 (Eq. 14); back into M_d without a new switch.
    assert actives[4] == 0 and out[4][2] == k_s2(0.95, R_D, R_H, GAMMA, EPS)
    assert not out[5][1]
    # Leaving M_h switches the field off; re-entering M_h from M_s keeps it off.
    assert actives[7] == -1 and out[7][2] == 0.0
    assert actives[8] == -1 and out[8][2] == 0.0


def test_boundaries_belong_to_the_sets_of_eq_9_to_11():
    out = run_machine([[R_D], [R_H]], ONE)
    assert out[0][3] == ZONE_DANGER  # d = r_d is in M_d (Eq. 10)
    assert out[1][3] == ZONE_SAFE and out[1][0] == -1  # d = r_h is in M_s (Eq. 9)


def test_without_hysteresis_the_field_switches_off_on_leaving_danger():
    out = run_machine([[0.8], [0.95]], ONE, hysteresis=False)
    assert out[1][0] == -1 and out[1][2] == 0.0 and out[1][3] == ZONE_HYSTERESIS


TWO = np.array([[0.0, 0.0, R_O, R_D, R_H], [2.0, 0.0, R_O, R_D, R_H]])


def test_entering_another_danger_set_switches_field():
    # In M_h of obstacle 0 after its M_d, then into M_d of obstacle 1.
    out = run_machine([[0.8, 1.2], [1.0, 1.0], [1.05, 0.85]], TWO)
    assert out[1][0] == 0 and out[1][3] == ZONE_HYSTERESIS
    assert out[2][0] == 1 and out[2][1]


def test_overlapping_danger_sets_use_the_nearest_obstacle():
    big = np.array([[0.0, 0.0, 0.5, 1.0, 1.2], [1.5, 0.0, 0.3, 0.9, 1.1]])
    # Clearances: 0.85 - 0.5 = 0.35 vs 0.8 - 0.3 = 0.5 -> obstacle 0 is nearer.
    out = run_machine([[0.85, 0.8], [0.95, 0.6]], big)
    assert out[0][0] == 0
    # Clearances 0.45 vs 0.3 -> switches to obstacle 1.
    assert out[1][0] == 1 and out[1][1]
    assert out[1][2] == k_s1(0.6, 0.3, 0.9, BETA, EPS)
