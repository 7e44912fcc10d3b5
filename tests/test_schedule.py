"""Serial or parallel batch steps: the choice follows the measured step times."""

from __future__ import annotations

import numpy as np
import pytest

from shared_env import SharedControlVectorEnv
from shared_env.sim import schedule
from shared_env.sim.schedule import PARALLEL_MIN_ENVS, ThreadChoice


class FakeState:
    """Stands in for KernelState: a step costs ``cost[parallel]`` seconds of a fake clock."""

    def __init__(self, clock: list[float]) -> None:
        self.clock = clock
        self.cost = {False: 2.0, True: 1.0}
        self.ways: list[bool] = []

    def step_all(self, actions, same_step, parallel, returns=None) -> None:
        self.clock[0] += self.cost[parallel]
        self.ways.append(parallel)


@pytest.fixture
def fake(monkeypatch):
    clock = [0.0]
    monkeypatch.setattr(schedule.time, "perf_counter", lambda: clock[0])
    state = FakeState(clock)
    choice = ThreadChoice(PARALLEL_MIN_ENVS, None)
    choice.adaptive = True  # whatever the cores of the machine running the test
    return choice, state


def run(choice: ThreadChoice, state: FakeState, steps: int) -> list[bool]:
    start = len(state.ways)
    for _ in range(steps):
        choice.step(state, np.zeros(1), False)
    return state.ways[start:]


def test_moves_to_the_faster_way_and_stays(fake):
    choice, state = fake
    run(choice, state, 100)
    ways = run(choice, state, 2000)
    assert sum(ways) / len(ways) > 0.99


class ColdStartState(FakeState):
    """The first step after a switch to a way in ``cold`` costs ``factor`` times as much (the
    workers asleep, the rows in the other core's cache)."""

    def __init__(self, clock, cost, cold, factor) -> None:
        super().__init__(clock)
        self.cost = cost
        self.cold = cold
        self.factor = factor

    def step_all(self, actions, same_step, parallel, returns=None) -> None:
        switched = bool(self.ways) and self.ways[-1] != parallel and parallel in self.cold
        self.clock[0] += self.cost[parallel] * (self.factor if switched else 1.0)
        self.ways.append(parallel)


@pytest.mark.parametrize(
    ("cost", "cold", "factor"),
    [
        ({False: 1.0, True: 0.7}, (True,), 8.0),  # only waking the workers is slow
        ({False: 1.0, True: 0.9}, (False, True), 4.0),  # both ways, a 10% margin
        ({False: 0.9, True: 1.0}, (False, True), 4.0),
        ({False: 1.0, True: 0.8}, (False, True), 6.0),
    ],
)
def test_the_first_step_after_a_switch_does_not_decide(monkeypatch, cost, cold, factor):
    clock = [0.0]
    monkeypatch.setattr(schedule.time, "perf_counter", lambda: clock[0])
    state = ColdStartState(clock, cost, cold, factor)
    choice = ThreadChoice(PARALLEL_MIN_ENVS, None)
    choice.adaptive = True
    run(choice, state, 200)
    ways = run(choice, state, 2000)
    faster = cost[True] < cost[False]
    assert sum(way == faster for way in ways) / len(ways) > 0.98


def test_leaves_a_way_that_slows_down_within_a_few_steps(fake):
    choice, state = fake
    run(choice, state, 3000)  # parallel chosen, trials of serial now rare
    state.cost[True] = 20.0  # another process took a core: parallel stalls
    ways = run(choice, state, 3000)
    assert sum(ways[:20]) < 10
    assert sum(ways[20:]) / len(ways[20:]) < 0.01


def test_returns_when_the_cores_are_free_again(fake):
    choice, state = fake
    state.cost[True] = 20.0
    run(choice, state, 3000)
    state.cost[True] = 1.0
    ways = run(choice, state, 3000)
    assert sum(ways[-1000:]) / 1000 > 0.99


@pytest.mark.parametrize("parallel", [False, True])
def test_explicit_choice_is_kept(monkeypatch, parallel):
    clock = [0.0]
    monkeypatch.setattr(schedule.time, "perf_counter", lambda: clock[0])
    state = FakeState(clock)
    state.cost[parallel] = 50.0
    choice = ThreadChoice(PARALLEL_MIN_ENVS, parallel)
    assert run(choice, state, 500) == [parallel] * 500


def test_small_batches_run_serially():
    choice = ThreadChoice(PARALLEL_MIN_ENVS - 1, None)
    assert not choice.adaptive and not choice.parallel


def test_vector_env_keeps_the_parallel_argument():
    assert SharedControlVectorEnv(2, parallel=True).threads.parallel
    assert not SharedControlVectorEnv(2, parallel=False).threads.parallel
    assert SharedControlVectorEnv(2).parallel is None
