"""What the machine gives a computation at this moment: cores for several threads, and the rate
at which one thread streams memory.

On the virtual machines these benchmarks run on, neither is fixed. The host may slow a guest's
second core, and other guests share the last-level cache and the memory bus, for seconds at a
time. The vector env steps on two threads and CartPoleVectorEnv on one, and at N = 8192 the
vector env's rows (over a kilobyte an env) no longer fit in the cores' own caches while
CartPoleVectorEnv's four state arrays do; so in such a window the ratio between them changes
although neither env did. ``step_speed.py`` runs both probes between the slices of its
interleaved windows and prints each row's figures beside its ratios, so that a low ratio can be
told apart from a slower env.

:func:`delivered_cores` times a fixed arithmetic loop that touches no memory on the calling
thread alone, then on ``threads`` threads at once, each thread timing its own copy. A thread
that ran as fast as the lone copy counts as one core, a thread that took twice as long as half
a core: two whole cores give 2.0, and a second core that the host took away about 1.0. The
helper threads start after the calling thread's copy has begun (50-100 us here, against a copy
of about 2 ms), so for that time the calling thread runs alone, and a figure can read up to
about 5% higher than the cores the copies shared; a thread faster than the lone copy (a core
that came back from a slow window) counts as one core, not more.

:func:`memory_bandwidth` times one thread reading and writing every element of a buffer
(:data:`MEMORY_BYTES`, half the last-level cache of the hosts here and 32 times a core's own
512 KiB cache), in GB/s of bytes read plus bytes written.
"""

from __future__ import annotations

import threading
import time

import numba
import numpy as np

#: Iterations of the arithmetic loop per copy: about 2 ms on one core here.
PROBE_WORK = 1_000_000

#: Bytes of the buffer that :func:`memory_bandwidth` streams through.
MEMORY_BYTES = 16 * 2**20

#: Passes over the buffer per measurement (about 2 ms each here).
MEMORY_PASSES = 2


# Neither loop is cached: each compiles in a fraction of a second, and the kernel's cache is
# keyed by the kernel's sources only (shared_env.sim.jit), not by this file.
@numba.njit(nogil=True)
def spin(work: int) -> float:
    """``work`` iterations of four independent multiply-adds, without the GIL; returns their
    sum, so that nothing is optimised away."""
    a = 1.0
    b = 2.0
    c = 3.0
    d = 4.0
    for _ in range(work):
        a = a * 1.0000001 + 0.1
        b = b * 1.0000001 + 0.1
        c = c * 1.0000001 + 0.1
        d = d * 1.0000001 + 0.1
    return a + b + c + d


@numba.njit(nogil=True)
def stream(buffer: np.ndarray, passes: int) -> float:
    """``passes`` passes of ``buffer[k] = 0.5 buffer[k] + 1`` over the whole buffer (each value
    stays finite and tends to 2); returns its first element."""
    for _ in range(passes):
        for k in range(buffer.shape[0]):
            buffer[k] = buffer[k] * 0.5 + 1.0
    return buffer[0]


def timed_spin(work: int) -> float:
    """Seconds that :func:`spin` of ``work`` iterations took on the calling thread."""
    start = time.perf_counter()
    spin(work)
    return time.perf_counter() - start


def delivered_cores(threads: int = 2, work: int = PROBE_WORK) -> float:
    """Cores the machine gave ``threads`` copies of :func:`spin` run at once: the sum over the
    threads of the lone copy's time over that thread's own time, each at most 1 (module
    docstring). Between 0 and ``threads``."""
    if threads < 1:
        raise ValueError(f"threads={threads!r} is invalid: must be at least 1")
    if work < 1:
        raise ValueError(f"work={work!r} is invalid: must be at least 1")
    spin(1)  # compiled or loaded before anything is timed
    alone = timed_spin(work)
    times = [0.0] * threads

    def copy(index: int) -> None:
        times[index] = timed_spin(work)

    helpers = [threading.Thread(target=copy, args=(k,)) for k in range(1, threads)]
    for helper in helpers:
        helper.start()
    copy(0)
    for helper in helpers:
        helper.join()
    return sum(min(1.0, alone / max(t, 1e-12)) for t in times)


def memory_buffer(size_bytes: int = MEMORY_BYTES) -> np.ndarray:
    """A float64 buffer of ``size_bytes`` for :func:`memory_bandwidth`, touched once so that its
    pages are mapped before anything is timed."""
    if size_bytes < 8:
        raise ValueError(f"size_bytes={size_bytes!r} is invalid: must be at least 8")
    buffer = np.ones(size_bytes // 8)
    stream(buffer, 1)
    return buffer


def memory_bandwidth(buffer: np.ndarray, passes: int = MEMORY_PASSES) -> float:
    """GB/s (10^9 bytes) read plus written by one thread making ``passes`` passes of
    :func:`stream` over ``buffer`` (from :func:`memory_buffer`)."""
    if passes < 1:
        raise ValueError(f"passes={passes!r} is invalid: must be at least 1")
    start = time.perf_counter()
    stream(buffer, passes)
    seconds = time.perf_counter() - start
    return 2.0 * buffer.nbytes * passes / max(seconds, 1e-12) / 1e9
