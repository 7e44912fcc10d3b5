"""The observation's obstacle slots: nearest first, ties to the lower index, then absent ones.

The kernel keeps the order between steps and reuses it where it still holds
(:func:`shared_env.sim.kernel.write_kept_order`); whatever the kept value, stale or never
written, the slots must be those of the selection, checked here against a sort in plain Python.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import shared_env
from shared_env.model.allocation import OB_RO, OB_X, OB_Y
from shared_env.sim import kernel as K
from shared_env.sim.layout import ABSENT_CLEARANCE, OBS_HEAD, OBS_LIMIT, OBS_PER_OBSTACLE, I, P, S

#: Centre distances drawn from a few values, so that clearances tie, and the values never listed.
DISTANCES = st.sampled_from([1.0, 1.5, 2.0, 2.0, math.nan, math.inf, -math.inf])
N_MAX = 10
R_O = 0.5


def listed_order(clearances: list[float], k_obs: int) -> list[int]:
    """The obstacles the observation lists, in slot order: by (clearance, index), NaN and +inf
    left out, at most k_obs."""
    valid = [(c, j) for j, c in enumerate(clearances) if c < math.inf]
    return [j for _, j in sorted(valid)][:k_obs]


def packed(order: list[int]) -> int:
    return sum(j << (K.ORDER_BITS * s) for s, j in enumerate(order))


def unpacked(value: int, n: int) -> list[int]:
    return [(value >> (K.ORDER_BITS * s)) & K.ORDER_MASK for s in range(n)]


def one_env(distances: list[float], k_obs: int, kept: int) -> K.KernelArrays:
    a = K.allocate(1, N_MAX, 2, k_obs)
    n = len(distances)
    a.params[P.K_OBS] = k_obs
    a.fstate[0, S.COS] = 1.0
    a.istate[0, I.N_OBSTACLES] = n
    a.istate[0, I.OBS_ORDER] = kept
    for j, d in enumerate(distances):
        a.obstacles[0, j, OB_X] = j + 1.0
        a.obstacles[0, j, OB_Y] = 2.0 * j
        a.obstacles[0, j, OB_RO] = R_O
        a.scratch[0, K.D_TRUE, j] = d
    return a


def assert_slots(a: K.KernelArrays, order: list[int], k_obs: int) -> None:
    row = a.obs[0]
    for k in range(k_obs):
        base = OBS_HEAD + OBS_PER_OBSTACLE * k
        if k < len(order):
            j = order[k]
            clearance = a.scratch[0, K.D_TRUE, j] - R_O
            assert row[base] == np.float32(min(OBS_LIMIT, clearance)), (k, order)
            assert row[base + 2] == np.float32(R_O)
            # heading +x from the origin: the atan2 arguments are the centre's (y, x)
            assert a.bearings[0, k + 1, 0] == 2.0 * j, (k, order)
            assert a.bearings[1, k + 1, 0] == j + 1.0, (k, order)
        else:
            assert row[base] == np.float32(ABSENT_CLEARANCE)
            assert row[base + 2] == 0.0
            assert a.bearings[0, k + 1, 0] == 0.0
            assert a.bearings[1, k + 1, 0] == 0.0


@settings(max_examples=300, deadline=None)
@given(
    distances=st.lists(DISTANCES, min_size=0, max_size=N_MAX),
    k_obs=st.integers(0, 9),
    kept=st.one_of(
        st.integers(0, 2**63 - 1),
        st.permutations(range(8)).map(packed),
    ),
)
def test_slots_follow_the_selection_whatever_order_was_kept(distances, k_obs, kept):
    a = one_env(distances, k_obs, kept)
    K.write_observation(0, a, True)
    clearances = [d - R_O for d in distances]
    order = listed_order(clearances, k_obs)
    assert_slots(a, order, k_obs)
    n = len(distances)
    if n <= min(k_obs, K.ORDER_SLOTS) and len(order) == n:
        # all obstacles listed: the order is kept, and the next step reuses it
        assert unpacked(int(a.istate[0, I.OBS_ORDER]), n) == order
        K.write_observation(0, a, True)
        assert_slots(a, order, k_obs)


@settings(max_examples=200, deadline=None)
@given(
    distances=st.lists(DISTANCES, min_size=2, max_size=8),
    swap=st.tuples(st.integers(0, 7), st.integers(0, 7)),
)
def test_a_kept_order_that_no_longer_holds_is_replaced(distances, swap):
    """Keep the true order, then the order with two obstacles swapped or an index out of range:
    the slots are the selection's either way."""
    n = len(distances)
    clearances = [d - R_O for d in distances]
    order = listed_order(clearances, 9)
    wrong = list(range(n)) if len(order) < n else list(order)
    s, t = swap[0] % n, swap[1] % n
    wrong[s], wrong[t] = wrong[t], wrong[s]
    for kept in (packed(order), packed(wrong), packed([n] * n)):
        a = one_env(distances, 9, kept)
        K.write_observation(0, a, True)
        assert_slots(a, order, 9)


def test_stepping_keeps_the_order_of_the_obstacles():
    """In the paper's room (three obstacles, all observed) the kernel keeps the order."""
    env = gym.make_vec(
        shared_env.ENV_ID,
        num_envs=8,
        vectorization_mode="vector_entry_point",
        scenario="paper-room",
    )
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.zeros((8, 1), dtype=np.float32))
    a = env.unwrapped.state.arrays
    for i in range(8):
        n = int(a.istate[i, I.N_OBSTACLES])
        clearances = [a.scratch[i, K.D_TRUE, j] - a.obstacles[i, j, OB_RO] for j in range(n)]
        assert unpacked(int(a.istate[i, I.OBS_ORDER]), n) == listed_order(clearances, 3)
    env.close()
