"""The active obstacle's charge and singular-line direction, kept while the goal point and the
active obstacle stay the same (:func:`shared_env.filters.harmonic.goal_geometry`)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import shared_env
from shared_env.filters.harmonic import goal_geometry
from shared_env.model.allocation import OB_RO, OB_X, OB_Y
from shared_env.model.field import obstacle_charge
from shared_env.sim import kernel as K
from shared_env.sim.jit import jit
from shared_env.sim.layout import I, S

COORDINATES = st.floats(-20.0, 20.0, allow_nan=False)


@jit
def _fresh(obstacles, active: int, gx: float, gy: float):
    cx = obstacles[0, active, OB_X]
    cy = obstacles[0, active, OB_Y]
    charge = obstacle_charge(obstacles[0, active, OB_RO], math.hypot(cx - gx, cy - gy))
    ux = cx - gx
    uy = cy - gy
    norm = math.sqrt(ux * ux + uy * uy)
    return charge, ux / norm, uy / norm


def fresh(a: K.KernelArrays, active: int, gx: float, gy: float) -> tuple[float, float, float]:
    """The three values computed from scratch, as the filter did every step, compiled as the
    kernel is (CPython's ``math.hypot`` is not libm's and may differ in the last bit)."""
    return _fresh(a.obstacles, active, gx, gy)


def two_obstacles() -> K.KernelArrays:
    a = K.allocate(1, 2, 2, 0)
    a.obstacles[0, 0, [OB_X, OB_Y, OB_RO]] = (1.0, 2.0, 0.5)
    a.obstacles[0, 1, [OB_X, OB_Y, OB_RO]] = (-3.0, 0.5, 0.8)
    return a


@settings(max_examples=200, deadline=None)
@given(gx=COORDINATES, gy=COORDINATES, moves=st.lists(st.tuples(st.integers(0, 1), COORDINATES)))
def test_the_kept_values_are_those_computed_afresh(gx, gy, moves):
    """Whatever sequence of goals and active obstacles, each call returns the fresh values."""
    a = two_obstacles()
    assert a.istate[0, I.FIELD_OBSTACLE] == -1  # nothing kept in a new array
    active = 0
    for step in [(0, gx)] + moves:
        active, shift = step
        for _ in range(2):  # the second call reads what the first kept
            got = goal_geometry(0, active, gx + shift, gy, a)
            assert np.array_equal(got, fresh(a, active, gx + shift, gy), equal_nan=True)


def test_the_values_are_kept_until_the_goal_or_the_obstacle_changes():
    a = two_obstacles()
    goal_geometry(0, 0, 4.0, 4.0, a)
    a.fstate[0, S.FIELD_CHARGE] = 123.0  # marks the kept value
    assert goal_geometry(0, 0, 4.0, 4.0, a)[0] == 123.0
    assert goal_geometry(0, 0, 4.0, 4.5, a)[0] == fresh(a, 0, 4.0, 4.5)[0]
    a.fstate[0, S.FIELD_CHARGE] = 123.0
    assert goal_geometry(0, 1, 4.0, 4.5, a)[0] == fresh(a, 1, 4.0, 4.5)[0]
    assert a.istate[0, I.FIELD_OBSTACLE] == 1


def test_a_reset_forgets_the_kept_values():
    """A reset may bring the same goal and obstacle index back with other obstacles."""
    env = gym.make(shared_env.ENV_ID, scenario="paper-room")
    env.reset(seed=0)
    env.unwrapped.state.arrays.istate[0, I.FIELD_OBSTACLE] = 0
    env.reset(seed=1)
    assert env.unwrapped.state.arrays.istate[0, I.FIELD_OBSTACLE] == -1
    env.close()
