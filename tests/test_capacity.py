"""The probes of what the machine gives a computation now (shared_env.analysis.capacity)."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from shared_env.analysis import capacity


def fake_times(monkeypatch, alone: float, copies: list[float]) -> None:
    """timed_spin returns ``alone`` on its first call, then the ``copies`` in turn."""
    times = iter([alone, *copies])
    lock = threading.Lock()

    def timed(work: int) -> float:
        with lock:
            return next(times)

    monkeypatch.setattr(capacity, "timed_spin", timed)


def test_a_thread_counts_by_its_time_against_the_lone_copy(monkeypatch):
    # One copy as fast as alone (1 core), one twice as slow (half a core).
    fake_times(monkeypatch, 1.0, [1.0, 2.0])
    assert capacity.delivered_cores(2) == pytest.approx(1.5)


def test_a_second_core_taken_away_reads_about_one(monkeypatch):
    # Both copies share one core: each takes twice the lone time.
    fake_times(monkeypatch, 1.0, [2.0, 2.0])
    assert capacity.delivered_cores(2) == pytest.approx(1.0)


def test_a_thread_faster_than_alone_counts_as_one_core(monkeypatch):
    fake_times(monkeypatch, 1.0, [0.5, 0.8])
    assert capacity.delivered_cores(2) == pytest.approx(2.0)


def test_the_probe_measures_between_zero_and_its_threads():
    one = capacity.delivered_cores(1, work=200_000)
    two = capacity.delivered_cores(2, work=200_000)
    assert 0.0 < one <= 1.0
    assert 0.0 < two <= 2.0


def test_the_compiled_loop_computes_what_python_does():
    assert capacity.spin(1000) == capacity.spin.py_func(1000)


@pytest.mark.parametrize(("threads", "work", "field"), [(0, 10, "threads"), (2, 0, "work")])
def test_bad_arguments_name_the_field(threads, work, field):
    with pytest.raises(ValueError, match=f"{field}="):
        capacity.delivered_cores(threads, work)


def test_the_stream_computes_what_python_does():
    compiled = np.linspace(-3.0, 5.0, 64)
    plain = compiled.copy()
    capacity.stream(compiled, 3)
    capacity.stream.py_func(plain, 3)
    assert np.array_equal(compiled, plain)


def test_memory_bandwidth_counts_bytes_read_and_written(monkeypatch):
    buffer = capacity.memory_buffer(8 * 1000)
    assert buffer.shape == (1000,)
    ticks = iter([10.0, 10.5])  # half a second for two passes
    monkeypatch.setattr(capacity.time, "perf_counter", lambda: next(ticks))
    # 8,000 bytes read and 8,000 written per pass, two passes, in 0.5 s.
    assert capacity.memory_bandwidth(buffer, passes=2) == pytest.approx(64_000 / 1e9)


def test_memory_bandwidth_of_a_real_buffer_is_positive():
    assert capacity.memory_bandwidth(capacity.memory_buffer(2**20)) > 0.0


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda: capacity.memory_buffer(4), "size_bytes"),
        (lambda: capacity.memory_bandwidth(np.ones(8), passes=0), "passes"),
    ],
)
def test_bad_memory_arguments_name_the_field(call, field):
    with pytest.raises(ValueError, match=f"{field}="):
        call()
