"""Whether a batch step runs on the calling thread or on several, chosen from measured times.

The parallel step (:mod:`shared_env.sim.threads`) shares the envs out in small chunks, so a
worker thread that another process has pushed off its core holds up little; but waking the
workers and splitting the batch still cost something, and on a busy machine one thread can be
the faster way. :class:`ThreadChoice` therefore times every step and, now and then, a couple of
steps of the other way, and keeps whichever has been faster; a way that slows down by SLOWDOWN
is put on trial at once. Both ways give identical results (each env's step depends only on its
own arrays), so the choice changes speed only.
"""

from __future__ import annotations

import time

import numpy as np

from shared_env.sim.kernel import StepReturns
from shared_env.sim.state import KernelState
from shared_env.sim.threads import step_threads

#: Batch size from which stepping on several threads can pay.
PARALLEL_MIN_ENVS = 256
#: Timed steps of the other way per trial, and the first and the largest gap between trials
#: (steps). The first step after any switch of way is not timed: it wakes the workers (or leaves
#: them idle) and moves the envs' rows between the cores' caches, which cost a parallel trial at
#: N = 1024 as much as it would gain, and the step back after a trial would look slow enough to
#: set off the next trial at once.
TRIAL_STEPS = 2
FIRST_GAP = 16
MAX_GAP = 1024
#: Weight of the newest step in the running mean step time of the way in use.
SMOOTHING = 0.2
#: A trial starts early once the way in use runs this much slower than when it was chosen
#: (another process took a core), whatever the gap.
SLOWDOWN = 1.5


class ThreadChoice:
    """Steps a :class:`KernelState` serially or in parallel.

    Args:
        n_envs: batch size.
        parallel: True or False fixes the choice; None (default) chooses: serial below
            PARALLEL_MIN_ENVS envs or when :func:`~shared_env.sim.threads.step_threads` is 1,
            else by the measured step times as described in the module docstring.
    """

    def __init__(self, n_envs: int, parallel: bool | None = None) -> None:
        self.fixed = parallel is not None
        eligible = n_envs >= PARALLEL_MIN_ENVS and step_threads() > 1
        self.adaptive = parallel is None and eligible
        #: The way the next step runs.
        self.parallel = bool(parallel) if parallel is not None else False
        #: Running mean seconds per step of each way (None: not measured yet).
        self.seconds: dict[bool, float | None] = {False: None, True: None}
        self._last_way: bool | None = None
        self._gap = FIRST_GAP
        self._until_trial = FIRST_GAP
        self._trial_left = 0
        self._trial_total = 0.0
        self._home = self.parallel
        self._reference: float | None = None

    def step(
        self,
        state: KernelState,
        actions: np.ndarray,
        same_step: bool,
        returns: StepReturns | None = None,
    ) -> None:
        """One batch step of ``state`` (see :meth:`KernelState.step_all`)."""
        if not self.adaptive:
            state.step_all(actions, same_step, self.parallel, returns)
            return
        way = self.parallel
        start = time.perf_counter()
        state.step_all(actions, same_step, way, returns)
        self._record(way, time.perf_counter() - start)

    def _record(self, way: bool, seconds: float) -> None:
        if way != self._last_way:
            # The first step after a switch (and the first of all, which loads the kernel).
            self._last_way = way
            return
        if self._trial_left:
            self._trial_total += seconds
            self._trial_left -= 1
            if self._trial_left == 0:
                self._end_trial(way)
            return
        previous = self.seconds[way]
        mean = seconds if previous is None else previous + SMOOTHING * (seconds - previous)
        self.seconds[way] = mean
        if self._reference is None:
            self._reference = mean
        self._until_trial -= 1
        if self._until_trial <= 0 or mean > SLOWDOWN * self._reference:
            self._home = way
            self.parallel = not way
            self._trial_left = TRIAL_STEPS
            self._trial_total = 0.0

    def _end_trial(self, way: bool) -> None:
        self.seconds[way] = self._trial_total / TRIAL_STEPS
        home_seconds = self.seconds[self._home]
        if home_seconds is not None and self.seconds[way] < home_seconds:
            self.parallel = way
            self._gap = FIRST_GAP
        else:
            self.parallel = self._home
            self._gap = min(2 * self._gap, MAX_GAP)
        self._until_trial = self._gap
        self._reference = self.seconds[self.parallel]
