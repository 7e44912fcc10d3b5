"""Run a batch step on several threads that share out the envs as they come free.

The batch kernel (:func:`shared_env.sim.kernel.batch_chunks`) takes envs a chunk at a time from
shared counters with an atomic add and releases the GIL, and every env's step touches only its
own rows. :class:`StepPool` keeps ``threads - 1`` worker threads; a step wakes them and calls
the kernel on the calling thread too, so each thread keeps taking chunks until none is left,
with no Python (and no GIL) between chunks. The envs are split into one range per thread: each
thread starts on its own range (its home), so an env is stepped by the same thread step after
step and its rows stay in that core's cache, and moves on to the other ranges when its own is
done. The caller then waits only for the chunks already taken: a worker that the OS has
descheduled (another process holds its core) delays the step by at most the chunk it holds,
and a worker that wakes late finds its range taken by the others, where a loop split evenly
over the threads waited for the slowest thread's whole share (which made numba's ``prange``
10x slower than one thread on a busy machine). Results do not depend on which thread steps an
env.

One pool per thread count is made on first use and shared by every vector env of the process
(a forked child makes its own); a step that finds the pool busy (another Python thread is
stepping another env through it) runs on the calling thread instead.
"""

from __future__ import annotations

import _thread
import math
import os
import threading
import time
from collections.abc import Callable
from typing import Any

import numba
import numpy as np

from shared_env.sim.jit import fetch_add, jit_entry
from shared_env.sim.kernel import NEXT_STEP_POLLS, await_generation

#: Envs taken per atomic add: small enough that a stalled thread holds little, large enough
#: that envs of different threads rarely share a cache line.
CHUNK = 32

#: Seconds a step that ends in an error (Ctrl-C included) waits for the envs a worker is
#: still stepping before it raises, and between its checks.
SETTLE_S = 5.0
SETTLE_POLL_S = 1e-4

#: ``call(counters, signal, home)`` calls the batch kernel with the step's shared counters
#: (:func:`new_counters`) from the thread's ``home`` range. ``signal`` is the pool's signal array
#: (int64, one entry per thread): ``signal[0]`` the generation counter, ``signal[k]`` worker k's
#: in-Python flag. The kernel called from home 0 adds 1 to the generation when it starts, in
#: compiled code without the GIL, which is what tells the polling workers that a step has begun,
#: and returns only once the workers are out of Python (see :class:`StepPool`). Called from a
#: worker's home it returns whether the next step began while it polled for it at the end.
KernelCall = Callable[[np.ndarray, np.ndarray, int], Any]

#: The ``signal`` of a call on its own: it starts nothing and waits for nothing.
NO_SIGNAL = np.zeros(0, dtype=np.int64)


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity), else the machine's count."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


#: Seconds for which parallel steps reuse the usable cores they read: reading the CPU affinity
#: took 1-3 us, once per step. A change of the affinity (``taskset -p``,
#: ``os.sched_setaffinity``) is seen within this time; until then a step may use a thread more
#: or fewer than the cores allow, which changes its speed and not its results.
CORES_REFRESH_S = 1.0

#: The usable cores last read, and when (``time.monotonic``).
_cores_read = [1, -math.inf]


def step_cores() -> int:
    """:func:`usable_cores`, read again once the last reading is CORES_REFRESH_S old."""
    now = time.monotonic()
    if now - _cores_read[1] >= CORES_REFRESH_S:
        _cores_read[:] = [usable_cores(), now]
    return _cores_read[0]


try:
    from numba.np.ufunc import parallel as _numba_parallel
except ImportError:  # pragma: no cover - a numba without it
    _numba_parallel = None


def numba_threads() -> int:
    """``numba.get_num_threads()``: this thread's ``numba.set_num_threads`` setting, else
    ``NUMBA_NUM_THREADS``. Once numba's threading layer runs, it is read from the layer directly:
    ``get_num_threads`` first takes two locks to see whether the layer must be started, which
    took about 1 us, 2-3 us inside a step. Before that, and with a numba whose module lacks
    these names, the public function is called."""
    layer = _numba_parallel
    if layer is not None and getattr(layer, "_is_initialized", False):
        read = getattr(layer, "_get_num_threads", None)
        if read is not None:
            count = int(read())
            if count > 0:
                return count
    return numba.get_num_threads()


def step_threads() -> int:
    """Threads a parallel batch step uses: numba's thread count (:func:`numba_threads`), at most
    the usable cores (:func:`step_cores`); 1 with the JIT disabled (the pure-Python kernel is
    not thread-safe)."""
    if numba.config.DISABLE_JIT:
        return 1
    return max(1, min(numba_threads(), step_cores()))


@jit_entry
def await_step(signal, home: int, target: int, polls: int) -> bool:
    """Worker ``home``'s wait for the next step, without the GIL: its in-Python flag
    ``signal[home]`` is cleared, then the generation ``signal[0]`` is polled until it reaches
    ``target`` (the flag is set again and True returned) or ``polls`` reads have been made
    (False, the flag left clear: the worker is going to sleep)."""
    fetch_add(signal, home, -1)
    if await_generation(signal, target - 1, polls):
        fetch_add(signal, home, 1)
        return True
    return False


def new_counters(ranges: int = 1) -> np.ndarray:
    """The counters one batch step shares between threads: envs taken from each of ``ranges``
    ranges, then envs stepped (the last entry)."""
    return np.zeros(ranges + 1, dtype=np.int64)


class _Done:
    """A flag that one thread waits for, once, and any thread sets, any number of times: a lock
    held from the start until the first :meth:`set`. A step makes one, and making a
    ``threading.Event`` took 2.8 us (a condition variable and its lock) against 0.2 us."""

    __slots__ = ("_lock",)

    def __init__(self) -> None:
        self._lock = _thread.allocate_lock()
        self._lock.acquire()

    def set(self) -> None:
        """Set the flag (a lock may be released from any thread); setting it again does
        nothing. The worker sets it again at the start of the next step, so that case is
        checked first: raising and catching the error took 1-1.5 us."""
        if not self._lock.locked():
            return
        try:  # noqa: SIM105 - contextlib.suppress would add 0.4 us to every step
            self._lock.release()
        except RuntimeError:  # released by another thread since the check
            pass

    def wait(self) -> None:
        """Block until the flag is set. Called at most once: it takes the lock and keeps it."""
        self._lock.acquire()


class _Job:
    """One batch step: the kernel call, its counters and a signal once every env is stepped."""

    def __init__(self, call: KernelCall, n_envs: int, ranges: int) -> None:
        self.call = call
        self.n_envs = n_envs
        self.counters = new_counters(ranges)
        self.all_done = _Done()
        self.error: BaseException | None = None

    def work(self, home: int, signal: np.ndarray = NO_SIGNAL) -> bool | None:
        """Step envs from ``home``. From a worker's home, returns whether the next step began
        while the kernel polled for it after the last chunk (None if the call raised)."""
        try:
            begun = bool(self.call(self.counters, signal, home))
        except BaseException as error:  # noqa: BLE001 - re-raised on the stepping thread
            if home > 0 and signal.shape[0] > home:
                signal[home] = 1  # back in Python, whether or not the kernel cleared the flag
            self.error = error
            self.all_done.set()
            return None
        # The stepping thread waits on the flag only within its call, and the next step begins
        # only after that call has returned: a worker that saw it begin need not set the flag.
        if not begun and self.counters[-1] >= self.n_envs:
            self.all_done.set()
        return begun

    def in_flight(self) -> int:
        """Envs some thread has taken (from the range counters) but not yet stepped."""
        ranges = self.counters.shape[0] - 1
        taken = 0
        for part in range(ranges):
            size = (part + 1) * self.n_envs // ranges - part * self.n_envs // ranges
            taken += min(int(self.counters[part]), size)
        return taken - int(self.counters[ranges])

    def await_in_flight(self, timeout_s: float) -> None:
        """Sleep until no env of this step is being stepped, for at most ``timeout_s``."""
        if self.counters[-1] >= self.n_envs:
            return  # every env stepped (the usual case, checked first: it is cheap)
        deadline = time.monotonic() + timeout_s
        while self.in_flight() > 0 and time.monotonic() < deadline:
            time.sleep(SETTLE_POLL_S)


class StepPool:
    """``threads - 1`` daemon worker threads plus the calling thread (see the module docstring).

    A step bumps the generation counter ``signal[0]``. A worker's kernel call, once its chunks
    are done, polls it for NEXT_STEP_POLLS reads (:func:`shared_env.sim.kernel.batch_chunks`) and
    returns when the next step has begun, so the worker goes back to Python only while the
    stepping thread runs compiled code; a worker that saw no step in that time sleeps on its
    semaphore, which the next step releases only for workers that said they sleep. The
    stepping thread, once no chunk is left, polls for the chunks still being stepped and then
    for the workers to be out of Python before it returns
    (:func:`shared_env.sim.kernel.await_workers`), and sleeps on the step's event only if that
    takes too long (a worker the OS descheduled in the middle of a chunk); the worker then sets
    the event once its end poll is over, up to 0.2-0.3 ms after its last chunk. A step that
    ends in an error, a Ctrl-C included, first lets the workers finish the envs they took.

    These waits avoid one cost: a thread that asks for the GIL while another holds it sleeps on
    it, and waking it took 50-100 us on these virtual machines, about a third of a step at
    N = 1024. So the bump is made by the kernel call itself, once it has released the GIL (a
    worker that sees it returns from its compiled poll into Python and needs the GIL; bumped
    from Python, the stepping thread still held it); a worker's trip through Python from one
    step's chunks to the next step's is made while the stepping thread is in compiled code;
    and the stepping thread does not take the GIL back while a worker that came late is still
    in Python: each worker's flag ``signal[k]`` is 1 while it runs Python and 0 while it
    polls, sleeps or steps envs. A worker that goes to sleep just as a step starts misses that
    step (the stepping thread takes its chunks) and is woken for the next.
    """

    def __init__(self, threads: int) -> None:
        if threads < 2:
            raise ValueError(f"threads={threads!r} is invalid: a pool needs at least 2")
        self.threads = threads
        self._job: _Job | None = None
        self._signal = np.ones(threads, dtype=np.int64)
        self._signal[0] = 0
        self._sleeping = [False] * (threads - 1)
        self._wake = [threading.Semaphore(0) for _ in range(threads - 1)]
        self._busy = threading.Lock()
        for index in range(threads - 1):
            name = f"shared_env-step-{index + 1}"
            threading.Thread(target=self._serve, args=(index,), name=name, daemon=True).start()

    @property
    def generation(self) -> int:
        """Steps this pool has begun."""
        return int(self._signal[0])

    def _serve(self, index: int) -> None:
        home = index + 1
        seen = 0
        begun = False  # the last kernel call saw the next step begin
        polled = False  # it polled for the next step and saw none
        while True:
            # Poll for the next step unless the kernel call just did; then sleep.
            signal = self._signal
            if not begun and (polled or not await_step(signal, home, seen + 1, NEXT_STEP_POLLS)):
                self._signal[home] = 0  # asleep: not in Python for the stepping thread
                self._sleeping[index] = True
                if self._signal[0] <= seen:
                    self._wake[index].acquire()
                self._sleeping[index] = False
                self._signal[home] = 1  # back in Python (only this thread writes its flag)
            seen = int(self._signal[0])
            job = self._job
            outcome = None if job is None else job.work(home, self._signal)
            begun = outcome is True
            polled = outcome is False

    def run(self, call: KernelCall, n_envs: int) -> bool:
        """Step ``n_envs`` envs through ``call`` on the pool's threads.

        Returns False, having done nothing, when the pool is in use by another thread.
        """
        job = _Job(call, n_envs, self.threads)
        if not self._busy.acquire(blocking=False):
            return False
        try:
            self._job = job
            for index, sleeping in enumerate(self._sleeping):
                if sleeping:
                    self._wake[index].release()
            job.work(0, self._signal)
            if job.error is None and job.counters[self.threads] < n_envs:
                job.all_done.wait()
            if job.error is not None:
                raise job.error
            return True
        finally:
            try:
                # An error or Ctrl-C can end the wait while a worker (descheduled by the OS)
                # still steps envs it took: let it finish, so that no thread writes the state
                # once this call has returned.
                job.await_in_flight(SETTLE_S)
            finally:
                self._job = None
                self._busy.release()


_pools: dict[int, StepPool] = {}
_pools_lock = threading.Lock()


def _forget_pools() -> None:
    """In a forked child: its threads did not survive the fork, so it makes pools of its own
    (and a lock that no parent thread can have held at the fork)."""
    global _pools_lock
    _pools.clear()
    _pools_lock = threading.Lock()


os.register_at_fork(after_in_child=_forget_pools)


def step_pool(threads: int) -> StepPool:
    """The process's pool of ``threads`` threads (made on first use; a forked child's own)."""
    pool = _pools.get(threads)
    if pool is None:
        with _pools_lock:
            pool = _pools.get(threads)
            if pool is None:
                pool = _pools[threads] = StepPool(threads)
    return pool
