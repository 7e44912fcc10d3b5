"""The parallel batch step: threads share out the envs and the results do not depend on them."""

from __future__ import annotations

import multiprocessing
import threading
import time

import numba
import numpy as np
import pytest

from shared_env import SharedControlVectorEnv
from shared_env.sim import kernel as K
from shared_env.sim import threads as T
from shared_env.sim.jit import fetch_add

pytestmark = pytest.mark.skipif(
    numba.config.DISABLE_JIT, reason="the pure-Python kernel always runs on one thread"
)


def rollout(num_envs: int, parallel: bool, mode: str, steps: int = 120) -> list[np.ndarray]:
    """Observations, rewards and flags of every step; episodes end often (random scenario)."""
    vec = SharedControlVectorEnv(
        num_envs=num_envs,
        scenario="random",
        autoreset_mode=mode,
        parallel=parallel,
        config={"guarantees": "ignore", "max_steps": 40},
    )
    actions = np.random.default_rng(5).uniform(-1, 1, (steps, num_envs, 1))
    frames = [vec.reset(seed=11)[0]]
    for a in actions:
        obs, reward, terminated, truncated, info = vec.step(a)
        frames += [obs, reward, terminated, truncated, np.asarray(info["omega"])]
        if "final_obs" in info:
            ended = np.flatnonzero(info["_final_obs"])
            frames.append(np.stack([info["final_obs"][i] for i in ended]))
    return frames


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_threads_and_one_thread_give_identical_steps(mode):
    num_envs = 7 * T.CHUNK + 5  # chunks of every size, the last one short
    serial = rollout(num_envs, False, mode)
    parallel = rollout(num_envs, True, mode)
    assert len(serial) == len(parallel)
    for a, b in zip(serial, parallel, strict=True):
        assert np.array_equal(a, b)


def twin_batches(num_envs: int, seed: int):
    """Two identical random-scenario vector envs, actions for them, and the first one's compiled
    batch entry (to be called by hand); the second is stepped by ``step_all`` for comparison."""
    config = {"guarantees": "ignore", "max_steps": 30}
    shared, alone = (
        SharedControlVectorEnv(num_envs, scenario="random", config=config) for _ in "ab"
    )
    shared.reset(seed=seed)
    alone.reset(seed=seed)
    state = shared.state
    actions = np.random.default_rng(seed + 1).uniform(-1, 1, num_envs)
    entry = state.entry(
        K.batch_chunks,
        T.NO_SIGNAL,
        T.new_counters(),
        num_envs,
        0,
        actions,
        0,
        state.arrays,
        state.no_returns,
    )
    return state, alone.state, actions, entry


def test_every_env_is_stepped_once_when_threads_share_the_counters():
    state, alone, actions, entry = twin_batches(400, 1)
    for _ in range(60):
        counters = T.new_counters(4)  # four ranges of 100 envs, one per thread's home
        workers = [
            threading.Thread(
                target=entry,
                args=(T.NO_SIGNAL, counters, 3, home, actions, 0, state.arrays, state.no_returns),
            )
            for home in (1, 2, 3)
        ]
        for worker in workers:
            worker.start()
        entry(T.NO_SIGNAL, counters, 3, 0, actions, 0, state.arrays, state.no_returns)
        for worker in workers:
            worker.join()
        assert np.all(counters[:4] >= 100) and counters[4] == 400
        alone.step_all(actions, False, parallel=False)
        assert np.array_equal(state.fstate, alone.fstate, equal_nan=True)
        assert np.array_equal(state.obs, alone.obs)
        assert np.array_equal(state.done, alone.done)


@pytest.mark.parametrize("home", [0, 1, 2])
def test_a_call_from_any_home_steps_every_range_once(home):
    state, alone, actions, entry = twin_batches(101, 3)
    for _ in range(40):
        counters = T.new_counters(3)  # ranges of 33, 34 and 34 envs
        entry(T.NO_SIGNAL, counters, 5, home, actions, 0, state.arrays, state.no_returns)
        assert counters[0] >= 33 and counters[1] >= 34 and counters[2] >= 34
        assert counters[3] == 101
        alone.step_all(actions, False, parallel=False)
        assert np.array_equal(state.obs, alone.obs)
        assert np.array_equal(state.fstate, alone.fstate, equal_nan=True)


def test_the_kernel_bumps_the_signal_once_per_call_and_an_empty_one_not_at_all():
    vec = SharedControlVectorEnv(70, config={"guarantees": "ignore"})
    vec.reset(seed=0)
    state = vec.state
    actions = np.zeros(70)
    entry = state.entry(
        K.batch_chunks,
        T.NO_SIGNAL,
        T.new_counters(),
        70,
        0,
        actions,
        0,
        state.arrays,
        state.no_returns,
    )
    signal = np.zeros(1, dtype=np.int64)
    for expected in (1, 2, 3):
        entry(signal, T.new_counters(), 70, 0, actions, 0, state.arrays, state.no_returns)
        assert signal[0] == expected
    entry(T.NO_SIGNAL, T.new_counters(), 70, 0, actions, 0, state.arrays, state.no_returns)
    assert T.NO_SIGNAL.shape == (0,) and signal[0] == 3


def test_a_worker_call_clears_its_python_flag_and_sets_it_again_without_a_bump():
    state, alone, actions, entry = twin_batches(100, 2)
    for _ in range(10):
        signal = np.array([4, 1, 1], dtype=np.int64)  # generation, flags of homes 1 and 2
        counters = T.new_counters(3)
        began = entry(signal, counters, 5, 2, actions, 0, state.arrays, state.no_returns)
        assert began is False  # it polled for a next step that did not begin
        assert signal.tolist() == [4, 1, 1]
        assert counters[3] == 100  # a worker alone steps every range too
        alone.step_all(actions, False, parallel=False)
        assert np.array_equal(state.obs, alone.obs)


def test_the_stepping_call_returns_though_a_worker_stays_in_python():
    """The caller's wait for the workers is bounded: a worker stuck in Python (flag 1) delays
    the step by a few microseconds of polling, and the caller still steps every env."""
    state, alone, actions, entry = twin_batches(90, 4)
    signal = np.array([0, 1, 1], dtype=np.int64)
    for step in range(1, 6):
        counters = T.new_counters(3)
        entry(signal, counters, 5, 0, actions, 0, state.arrays, state.no_returns)
        assert signal.tolist() == [step, 1, 1] and counters[3] == 90
        alone.step_all(actions, False, parallel=False)
        assert np.array_equal(state.obs, alone.obs)


def test_await_generation_polls_until_the_generation_moves_past_the_given_one():
    assert K.await_generation(np.array([6, 0], dtype=np.int64), 5, 1000) is True
    assert K.await_generation(np.array([5, 0], dtype=np.int64), 5, 1000) is False
    assert K.await_generation(np.array([9, 0], dtype=np.int64), 5, 0) is False  # no poll made


def test_a_polling_worker_leaves_its_flag_clear_until_a_step_begins():
    signal = np.array([5, 1], dtype=np.int64)
    assert T.await_step(signal, 1, 6, 1000) is False  # no step began: it goes to sleep
    assert signal[1] == 0
    signal[:] = [6, 1]
    assert T.await_step(signal, 1, 6, 1000) is True  # the step began: back in Python
    assert signal[1] == 1


def test_a_pool_step_wakes_its_workers_through_the_kernel_and_they_take_part():
    n = 40 * T.CHUNK
    vec = SharedControlVectorEnv(n, config={"guarantees": "ignore"})
    vec.reset(seed=0)
    state = vec.state
    actions = np.zeros(n)
    entry = state.entry(
        K.batch_chunks,
        T.NO_SIGNAL,
        T.new_counters(),
        n,
        0,
        actions,
        0,
        state.arrays,
        state.no_returns,
    )

    def call(counters, signal, home):
        return entry(signal, counters, T.CHUNK, home, actions, 0, state.arrays, state.no_returns)

    pool = T.step_pool(2)
    before = pool.generation
    homes = []
    outcomes = []
    work = T._Job.work

    def recording(job, home, signal=T.NO_SIGNAL):
        outcome = work(job, home, signal)
        homes.append(home)
        outcomes.append((home, outcome))
        return outcome

    T._Job.work = recording
    try:
        steps = 0
        while steps < 50 or ((1, True) not in outcomes and steps < 2000):
            assert pool.run(call, n)
            steps += 1
    finally:
        T._Job.work = work
    assert pool.generation == before + steps  # one bump per step, made by the kernel
    assert homes.count(0) == steps
    assert 1 in homes  # the worker saw a bump and stepped envs from its home range
    # The stepping thread's calls never poll for a next step; a worker's call, polling after
    # its chunks, saw the next step begin: it went from one step to the next through Python
    # while the stepping thread was in compiled code.
    assert {outcome for home, outcome in outcomes if home == 0} == {False}
    assert (1, True) in outcomes
    # Without a next step the worker goes to sleep, and asleep it counts as out of Python.
    deadline = time.monotonic() + 10.0
    while not pool._sleeping[0] and time.monotonic() < deadline:
        time.sleep(0.01)
    assert pool._sleeping[0] and pool._signal[1] == 0
    assert pool.run(call, n) and pool.generation == before + steps + 1


@numba.njit(nogil=True)
def _take_tickets(counter, tickets):
    for k in range(tickets.shape[0]):
        tickets[k] = fetch_add(counter, 0, 1)


def test_fetch_add_hands_out_each_ticket_once_across_threads():
    _take_tickets(np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64))  # compile first
    for _ in range(5):
        counter = np.zeros(1, dtype=np.int64)
        tickets = [np.zeros(2_000_000, dtype=np.int64) for _ in range(4)]
        workers = [threading.Thread(target=_take_tickets, args=(counter, t)) for t in tickets]
        for worker in workers:
            worker.start()
        for worker in workers:
            worker.join()
        every = np.concatenate(tickets)
        assert counter[0] == every.size
        assert np.array_equal(np.sort(every), np.arange(every.size))
        if any(np.any(np.diff(t) != 1) for t in tickets):
            return  # the threads did take turns on the counter
    pytest.skip("the threads never overlapped, so the check was not exercised")


def test_an_error_in_a_step_reaches_the_caller_and_the_pool_recovers():
    pool = T.step_pool(2)

    def failing(counters, signal, home):
        raise RuntimeError("kernel failed")

    with pytest.raises(RuntimeError, match="kernel failed"):
        pool.run(failing, 100)
    done = []

    def counting(counters, signal, home):
        counters[-1] = 100
        done.append(threading.current_thread().name)

    assert pool.run(counting, 100)
    assert done


def test_a_step_that_raises_first_waits_for_the_envs_a_worker_is_still_stepping():
    """An error (or Ctrl-C) on the stepping thread while a worker steps envs it took, as a
    worker the OS descheduled mid-chunk would: the step raises only once the worker has
    finished them, so no thread writes the state after the error reaches the caller."""
    pool = T.step_pool(2)
    lock = threading.Lock()
    took = threading.Event()
    finished = []

    def call(counters, signal, home):
        if home == 1:
            if took.is_set():
                return False  # a worker woken again for the same step finds nothing to take
            with lock:
                counters[1] += 10  # ten envs of the worker's range taken
            took.set()
            time.sleep(0.05)
            with lock:
                counters[-1] += 10  # and stepped
            finished.append(True)
            return False
        signal[0] += 1  # the step begins, as the kernel would announce it
        assert took.wait(10.0)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        pool.run(call, 100)
    assert finished == [True]
    job = T._Job(lambda counters, signal, home: None, 100, 2)
    job.counters[:] = [50, 10, 55]
    assert job.in_flight() == 5
    job.counters[:] = [70, 0, 50]  # a range counter overshoots by up to a chunk per thread
    assert job.in_flight() == 0

    def counting(counters, signal, home):
        counters[-1] = 100

    assert pool.run(counting, 100)  # the pool is free again


def test_a_worker_whose_call_raises_is_counted_back_in_python():
    """The worker's flag is set again when its call raises (the kernel's own exit would have),
    so the stepping thread keeps waiting for it correctly afterwards."""
    signal = np.array([3, 0], dtype=np.int64)  # as if the kernel had cleared it and raised
    job = T._Job(lambda counters, signal, home: 1 / 0, 10, 2)
    job.work(1, signal)
    assert isinstance(job.error, ZeroDivisionError) and signal.tolist() == [3, 1]


def test_a_busy_pool_declines_and_the_step_runs_on_the_calling_thread():
    pool = T.step_pool(2)
    entered = threading.Event()
    release = threading.Event()

    def hold(counters, signal, home):
        entered.set()
        release.wait(10)
        counters[-1] = 1

    holder = threading.Thread(target=pool.run, args=(hold, 1))
    holder.start()
    try:
        assert entered.wait(10)
        assert pool.run(lambda counters, signal, home: None, 1) is False
        vec = SharedControlVectorEnv(num_envs=300, parallel=True, config={"guarantees": "ignore"})
        obs, *_ = vec.reset(seed=1)
        stepped, *_ = vec.step(np.zeros((300, 1)))  # falls back to one thread, no deadlock
        assert np.isfinite(stepped).all() and not np.array_equal(obs, stepped)
    finally:
        release.set()
        holder.join()


def _child_step(queue):
    queue.put(rollout(3 * T.CHUNK, True, "NextStep", steps=30)[-5])


def test_a_forked_child_steps_on_threads_of_its_own():
    rollout(3 * T.CHUNK, True, "NextStep", steps=2)  # the parent's pool exists
    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("no fork on this platform")
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_child_step, args=(queue,))
    child.start()
    got = queue.get(timeout=120)
    child.join(60)
    assert child.exitcode == 0
    assert np.array_equal(got, rollout(3 * T.CHUNK, False, "NextStep", steps=30)[-5])


def _child_pools(queue):
    queue.put((len(T._pools), T.step_pool(2).threads))


def test_a_child_forked_while_the_pools_lock_is_held_makes_a_pool_of_its_own():
    """The child forgets the parent's pools (their threads did not survive the fork) and gets a
    lock of its own: the parent's was held at the fork, and a copy of it would never be freed."""
    T.step_pool(2)  # the parent's pool exists
    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("no fork on this platform")
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    with T._pools_lock:
        child = context.Process(target=_child_pools, args=(queue,))
        child.start()
    try:
        got = queue.get(timeout=60)
    finally:
        child.join(60)
        if child.is_alive():
            child.kill()
    assert got == (0, 2) and child.exitcode == 0


def test_the_step_done_flag_is_set_from_any_thread_and_setting_it_again_does_nothing():
    done = T._Done()
    setter = threading.Timer(0.05, done.set)
    started = time.monotonic()
    setter.start()
    done.wait()  # returns once the other thread has set it
    assert time.monotonic() - started >= 0.04
    done.set()  # a second setter (the stepping thread and a worker both saw the last env)
    done.set()
    setter.join()


def test_a_step_reads_the_usable_cores_again_once_its_reading_is_a_refresh_old(monkeypatch):
    monkeypatch.setattr(T, "usable_cores", lambda: 1)  # the affinity now allows one core
    monkeypatch.setattr(T, "_cores_read", [2, time.monotonic()])  # two, read just now
    assert T.step_threads() == min(2, numba.get_num_threads())
    monkeypatch.setattr(T, "_cores_read", [2, time.monotonic() - T.CORES_REFRESH_S])
    assert T.step_threads() == 1
    assert T._cores_read[0] == 1


def test_numba_threads_reads_what_numba_reports_and_follows_set_num_threads():
    """Read from numba's threading layer directly, the count is numba's own, in each thread."""
    assert T.numba_threads() == numba.get_num_threads()
    assert numba.np.ufunc.parallel._is_initialized  # the direct read was the one tested
    before = numba.get_num_threads()
    seen = []

    def one_thread() -> None:
        numba.set_num_threads(1)  # for this thread only
        seen.append((T.numba_threads(), numba.get_num_threads()))

    thread = threading.Thread(target=one_thread)
    thread.start()
    thread.join()
    assert seen == [(1, 1)]
    assert T.numba_threads() == numba.get_num_threads() == before


def test_numba_threads_asks_numba_before_its_threading_layer_runs(monkeypatch):
    monkeypatch.setattr(T._numba_parallel, "_is_initialized", False)
    monkeypatch.setattr(T.numba, "get_num_threads", lambda: 7)
    assert T.numba_threads() == 7


def test_pools_need_two_threads_and_respect_numba_thread_count():
    with pytest.raises(ValueError, match="threads=1"):
        T.StepPool(1)
    assert 1 <= T.step_threads() <= T.usable_cores()
