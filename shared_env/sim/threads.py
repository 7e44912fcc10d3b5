"""Run a batch step on several threads that share out the envs as they come free.

The batch kernel (:func:`shared_env.sim.kernel.batch_chunks`) takes envs a chunk at a time from
a shared counter with an atomic add and releases the GIL, and every env's step touches only its
own rows. :class:`StepPool` keeps ``threads - 1`` worker threads; a step wakes them and calls
the kernel on the calling thread too, so each thread keeps taking chunks until none is left,
with no Python (and no GIL) between chunks. The caller then waits only for the chunks already
taken: a worker that the OS has descheduled (another process holds its core) delays the step by
at most the chunk it holds, and a worker that wakes late finds nothing left, where a loop split
evenly over the threads waited for the slowest thread's whole share (which made numba's
``prange`` 10x slower than one thread on a busy machine). Results do not depend on which thread
steps an env.

One pool per thread count is made on first use and shared by every vector env of the process
(a forked child makes its own); a step that finds the pool busy (another Python thread is
stepping another env through it) runs on the calling thread instead.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from typing import Any

import numba
import numpy as np

from shared_env.sim.jit import fetch_add, jit_entry

#: Envs taken per atomic add: small enough that a stalled thread holds little, large enough
#: that envs of different threads rarely share a cache line.
CHUNK = 32

#: Polls of a shared counter before a thread goes to sleep on it: a worker waits this long for
#: the next step (about 0.3 ms here), and the stepping thread for the last chunks (about 1.5 ms).
#: Waking a sleeping thread took 50-100 us on these virtual machines, a third of a step at
#: N = 1024; polling is done in compiled code, without the GIL.
WORKER_POLLS = 40_000
CALLER_POLLS = 200_000

#: ``run(counters)`` calls the batch kernel with the step's shared counters.
KernelCall = Callable[[np.ndarray], Any]


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity), else the machine's count."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def step_threads() -> int:
    """Threads a parallel batch step uses: numba's thread count (``NUMBA_NUM_THREADS``, or
    ``numba.set_num_threads`` in this thread), at most the usable cores; 1 with the JIT
    disabled (the pure-Python kernel is not thread-safe)."""
    if numba.config.DISABLE_JIT:
        return 1
    return max(1, min(numba.get_num_threads(), usable_cores()))


@jit_entry
def poll_until(counters, index: int, target: int, polls: int) -> bool:
    """Whether ``counters[index]`` reaches ``target`` within ``polls`` atomic reads (no GIL)."""
    for _ in range(polls):  # noqa: SIM110 - a loop numba compiles
        if fetch_add(counters, index, 0) >= target:
            return True
    return False


def new_counters() -> np.ndarray:
    """The counters one batch step shares between threads: [next env to take, envs stepped]."""
    return np.zeros(2, dtype=np.int64)


class _Job:
    """One batch step: the kernel call, its counters and a signal once every env is stepped."""

    def __init__(self, call: KernelCall, n_envs: int) -> None:
        self.call = call
        self.n_envs = n_envs
        self.counters = new_counters()
        self.all_done = threading.Event()
        self.error: BaseException | None = None

    def work(self) -> None:
        try:
            self.call(self.counters)
        except BaseException as error:  # noqa: BLE001 - re-raised on the stepping thread
            self.error = error
            self.all_done.set()
            return
        if self.counters[1] >= self.n_envs:
            self.all_done.set()


class StepPool:
    """``threads - 1`` daemon worker threads plus the calling thread (see the module docstring).

    A step bumps the pool's generation counter; a worker polls it for WORKER_POLLS reads after
    its last step and then sleeps on its semaphore, which the next step releases only for
    workers that said they sleep. The stepping thread, once no chunk is left, polls for the
    chunks still being stepped before it sleeps on the step's event.
    """

    def __init__(self, threads: int) -> None:
        if threads < 2:
            raise ValueError(f"threads={threads!r} is invalid: a pool needs at least 2")
        self.threads = threads
        self._job: _Job | None = None
        self._generation = np.zeros(1, dtype=np.int64)
        self._sleeping = [False] * (threads - 1)
        self._wake = [threading.Semaphore(0) for _ in range(threads - 1)]
        self._busy = threading.Lock()
        for index in range(threads - 1):
            name = f"shared_env-step-{index + 1}"
            threading.Thread(target=self._serve, args=(index,), name=name, daemon=True).start()

    def _serve(self, index: int) -> None:
        seen = 0
        while True:
            if not poll_until(self._generation, 0, seen + 1, WORKER_POLLS):
                self._sleeping[index] = True
                if self._generation[0] <= seen:
                    self._wake[index].acquire()
                self._sleeping[index] = False
            seen = int(self._generation[0])
            job = self._job
            if job is not None:
                job.work()

    def run(self, call: KernelCall, n_envs: int) -> bool:
        """Step ``n_envs`` envs through ``call`` on the pool's threads.

        Returns False, having done nothing, when the pool is in use by another thread.
        """
        if not self._busy.acquire(blocking=False):
            return False
        try:
            job = _Job(call, n_envs)
            self._job = job
            self._generation[0] += 1
            for index, sleeping in enumerate(self._sleeping):
                if sleeping:
                    self._wake[index].release()
            job.work()
            if job.error is None and not poll_until(job.counters, 1, n_envs, CALLER_POLLS):
                job.all_done.wait()
            self._job = None
            if job.error is not None:
                raise job.error
            return True
        finally:
            self._busy.release()


_pools: dict[int, StepPool] = {}
_pools_pid = os.getpid()
_pools_lock = threading.Lock()


def step_pool(threads: int) -> StepPool:
    """The process's pool of ``threads`` threads (made on first use; a forked child's own)."""
    global _pools_pid
    with _pools_lock:
        if os.getpid() != _pools_pid:  # threads do not survive a fork
            _pools.clear()
            _pools_pid = os.getpid()
        pool = _pools.get(threads)
        if pool is None:
            pool = _pools[threads] = StepPool(threads)
        return pool
