"""Corruptions of an operator, as wrappers around any operator.

The shared-autonomy literature simulates imperfect humans by corrupting a competent policy:
Reddy, Dragan & Levine, "Shared Autonomy via Deep Reinforcement Learning" (RSS 2018) use a
*noisy* pilot (a random action with probability 0.15) and a *laggy* one (the previous action
repeated with probability 0.85 per step); Schaff & Walter, "Residual Policy Learning for Shared
Autonomy" (RSS 2020) use the noisy pilot with probability 0.5. The wrappers here give the
rates in seconds where the original gives them per step, so that the corruption does not change
with the control period dt.

Every wrapper is batched (a batch of N envs is N independent corrupted operators, each with its
own random stream and memory; see :class:`~agents.base.StatefulOperator` for how episode starts
are detected) and seeded.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from agents.base import BaseOperator, Wrapper, check_dt, check_range

#: Probability of a random action per step in Reddy et al. (2018) and Schaff & Walter (2020).
NOISY_REDDY_2018 = 0.15
NOISY_SCHAFF_WALTER_2020 = 0.5
#: Per-step repeat probability of the laggy pilot of Reddy et al. (2018).
LAGGY_REDDY_2018_PER_STEP = 0.85


class TremorAliasingWarning(UserWarning):
    """The control period is too coarse to represent the tremor frequency (aliasing)."""


class Noisy(Wrapper):
    """With probability ``eps`` per step, a uniform random deflection in [-1, 1] instead.

    Args:
        inner: the operator being corrupted.
        eps: probability per step (0.15: Reddy et al. 2018; 0.5: Schaff & Walter 2020).
        seed: seed of the corruption's random streams.
    """

    batches_exactly = True

    def __init__(self, inner: BaseOperator, eps: float = NOISY_REDDY_2018, seed: int | None = None):
        super().__init__(inner, seed)
        self.eps = check_range("eps", eps, 0.0, 1.0)

    def step_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        actions = self.inner_actions(obs, info)
        for i, rng in enumerate(self.rngs):
            if rng.random() < self.eps:
                actions[i] = rng.uniform(-1.0, 1.0)
        return actions


class Laggy(Wrapper):
    """Repeats its previous action with a probability set per second of hold time.

    Each step, with probability ``q = p ** dt`` the previous output is repeated, otherwise the
    wrapped operator's new action is taken. So the chance that an action is still held after
    ``s`` seconds is ``p ** s`` whatever dt is (a geometric hold time, mean ``dt / (1 - q)``
    seconds). The first step of an episode always takes the new action.

    Args:
        inner: the operator being corrupted.
        p: probability that a held action is still held one second later, in [0, 1).
        dt: the env's control period (s); the env's default is 0.05.
        seed: seed of the corruption's random streams.
    """

    batches_exactly = True

    def __init__(
        self, inner: BaseOperator, p: float = 0.5, dt: float = 0.05, seed: int | None = None
    ) -> None:
        super().__init__(inner, seed)
        self.p = check_range("p", p, 0.0, 1.0 - 1e-12)
        self.dt = check_dt(dt)
        self.repeat_probability = self.p**self.dt if self.p > 0 else 0.0
        self.previous = np.zeros(0)

    @staticmethod
    def per_second(p_step: float, dt_step: float) -> float:
        """The per-second p equivalent to a per-step repeat probability at period dt_step.

        ``Laggy.per_second(0.85, dt)`` reproduces the laggy pilot of Reddy et al. (2018) run at
        period dt: q = p ** dt_step gives p = q ** (1 / dt_step).
        """
        check_range("p_step", p_step, 0.0, 1.0 - 1e-12)
        return float(p_step ** (1.0 / check_dt(dt_step)))

    def allocate(self, n: int) -> None:
        self.previous = np.zeros(n)
        self.fresh = np.ones(n, dtype=bool)

    def start_episodes(self, mask: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.fresh[mask] = True

    def step_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        actions = self.inner_actions(obs, info)
        for i, rng in enumerate(self.rngs):
            repeat = rng.random() < self.repeat_probability
            if repeat and not self.fresh[i]:
                actions[i] = self.previous[i]
        self.fresh[:] = False
        self.previous = actions.copy()
        return actions


class Delayed(Wrapper):
    """The wrapped operator acts on the observation of ``tau`` seconds ago.

    The delay is ``m = round(tau / dt)`` control periods (``delay_steps``): at step k of an
    episode the inner operator sees observation k - m, and the episode's first observation
    while k < m (the operator has seen nothing older). ``info`` is passed through as it is now,
    so the inner operator still sees episode starts; only the observation is delayed. With a
    proportional inner operator this is the crossover model of manual control (McRuer & Jex
    1967): ``u(t) = K e(t - tau)``, with tau of about 0.1-0.3 s for a human.

    Args:
        inner: the operator being delayed.
        tau: delay (s), >= 0.
        dt: the env's control period (s); the env's default is 0.05.
    """

    batches_exactly = True

    def __init__(
        self, inner: BaseOperator, tau: float = 0.2, dt: float = 0.05, seed: int | None = None
    ) -> None:
        super().__init__(inner, seed)
        self.tau = check_range("tau", tau, 0.0, math.inf)
        self.dt = check_dt(dt)
        self.delay_steps = int(round(self.tau / self.dt))
        self.buffer = np.zeros((0, 0, 0))
        self.cursor = 0

    def allocate(self, n: int) -> None:
        self.buffer = np.zeros((self.delay_steps + 1, n, 0))
        self.steps = np.zeros(n, dtype=np.int64)

    def start_episodes(self, mask: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        if self.buffer.shape[2] != obs.shape[1]:
            self.buffer = np.zeros((self.delay_steps + 1, obs.shape[0], obs.shape[1]))
        self.buffer[:, mask] = obs[mask]
        self.steps[mask] = 0

    def step_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        slots = self.delay_steps + 1
        self.buffer[self.cursor % slots] = obs
        seen = self.buffer[(self.cursor - self.delay_steps) % slots].copy()
        self.cursor += 1
        return self.inner_actions(seen, info)


class Attention(Wrapper):
    """Lapses of attention: a two-state Markov chain (attentive, lapsing) in continuous time.

    An attentive operator lapses at rate ``lapse_rate`` (1/s) and a lapsing one recovers at
    ``recovery_rate`` (1/s); per step the switch probabilities are ``1 - exp(-rate dt)``, so the
    chain does not depend on dt. The long-run share of time in a lapse is
    ``lapse_rate / (lapse_rate + recovery_rate)`` and a lapse lasts ``1 / recovery_rate`` s on
    average. During a lapse the operator either holds its last attentive action (``"hold"``)
    or lets go of the stick (``"release"``, action 0). Episodes start attentive. The defaults
    (a lapse every 10 s lasting 1 s on average) are illustrative, not taken from a study.

    Args:
        inner: the operator whose attention lapses.
        lapse_rate: rate (1/s) of attentive -> lapsing, >= 0.
        recovery_rate: rate (1/s) of lapsing -> attentive, > 0.
        mode: "hold" or "release".
        dt: the env's control period (s).
        seed: seed of the chain's random streams.
    """

    batches_exactly = True

    def __init__(
        self,
        inner: BaseOperator,
        lapse_rate: float = 0.1,
        recovery_rate: float = 1.0,
        mode: str = "hold",
        dt: float = 0.05,
        seed: int | None = None,
    ) -> None:
        super().__init__(inner, seed)
        self.lapse_rate = check_range("lapse_rate", lapse_rate, 0.0, math.inf)
        self.recovery_rate = check_range("recovery_rate", recovery_rate, 1e-12, math.inf)
        if mode not in ("hold", "release"):
            raise ValueError(f"mode={mode!r} is invalid: choose 'hold' or 'release'")
        self.mode = mode
        self.dt = check_dt(dt)
        self.p_lapse = 1.0 - math.exp(-self.lapse_rate * self.dt)
        self.p_recover = 1.0 - math.exp(-self.recovery_rate * self.dt)

    def allocate(self, n: int) -> None:
        self.lapsing = np.zeros(n, dtype=bool)
        self.held = np.zeros(n)

    def start_episodes(self, mask: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.lapsing[mask] = False
        self.held[mask] = 0.0

    def step_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        actions = self.inner_actions(obs, info)
        for i, rng in enumerate(self.rngs):
            u = rng.random()
            if self.lapsing[i]:
                self.lapsing[i] = u >= self.p_recover
            else:
                self.lapsing[i] = u < self.p_lapse
        attentive = ~self.lapsing
        self.held[attentive] = actions[attentive]
        if self.mode == "hold":
            actions[self.lapsing] = self.held[self.lapsing]
        else:
            actions[self.lapsing] = 0.0
        return actions


class Tremor(Wrapper):
    """Adds a sinusoidal tremor ``A sin(2 pi f t + phi)`` to the deflection (then clipped to
    [-1, 1]).

    Physiological tremor lies at 8-12 Hz, parkinsonian rest tremor at 4-6 Hz and essential
    tremor at 4-12 Hz, so f is typically 4-12 Hz. t is the time since the episode started
    (counted in steps of dt) and phi a phase drawn uniformly per env and episode. At a
    control period dt the env samples the tremor at 1/dt Hz; when ``f >= 1 / (2 dt)`` (at or
    above the Nyquist frequency) the sampled tremor aliases to a lower frequency, and a
    :class:`TremorAliasingWarning` says so (at dt = 0.05 s that is any f >= 10 Hz).

    Args:
        inner: the trembling operator.
        frequency: f (Hz), > 0.
        amplitude: A (deflection units), >= 0.
        dt: the env's control period (s).
        seed: seed of the phases.
    """

    batches_exactly = True

    def __init__(
        self,
        inner: BaseOperator,
        frequency: float = 6.0,
        amplitude: float = 0.1,
        dt: float = 0.05,
        seed: int | None = None,
    ) -> None:
        super().__init__(inner, seed)
        self.frequency = check_range("frequency", frequency, 1e-12, math.inf)
        self.amplitude = check_range("amplitude", amplitude, 0.0, math.inf)
        self.dt = check_dt(dt)
        nyquist = 0.5 / self.dt
        if self.frequency >= nyquist:
            warnings.warn(
                f"Tremor: frequency={self.frequency} Hz is at or above the Nyquist frequency "
                f"{nyquist:g} Hz of dt={self.dt} s; the env sees an aliased tremor",
                TremorAliasingWarning,
                stacklevel=2,
            )

    def allocate(self, n: int) -> None:
        self.phase = np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)

    def start_episodes(self, mask: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        for i in np.flatnonzero(mask):
            self.phase[i] = self.rngs[i].uniform(0.0, 2.0 * math.pi)
        self.steps[mask] = 0

    def step_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        t = self.steps * self.dt
        tremor = self.amplitude * np.sin(2.0 * math.pi * self.frequency * t + self.phase)
        self.steps += 1
        return np.clip(self.inner_actions(obs, info) + tremor, -1.0, 1.0)


class JoystickShaping(Wrapper):
    """What a joystick does to an intended deflection x, in this order:

    1. dead zone ``d``: ``|x| <= d`` gives 0, larger deflections are rescaled to keep the
       full range: ``sgn(x) (|x| - d) / (1 - d)``;
    2. expo curve ``e`` (the radio-control convention): ``(1 - e) x + e x^3``, softer near
       the centre for e > 0, still 1 at full deflection;
    3. first-order lag with time constant ``tau`` (s), discretised exactly for a piecewise
       constant input: ``y_k = y_{k-1} + (1 - exp(-dt / tau)) (x_k - y_{k-1})``, starting
       from 0 at each episode (after tau seconds a step input has reached 1 - 1/e);
    4. quantisation to ``levels`` steps per unit: ``round(y levels) / levels`` (0: none).

    Args:
        inner: the operator holding the stick.
        dead_zone: d in [0, 1).
        expo: e in [0, 1].
        tau: lag time constant (s), >= 0 (0: none).
        levels: quantisation steps per unit deflection, integer >= 0 (0: none).
        dt: the env's control period (s).
    """

    batches_exactly = True

    def __init__(
        self,
        inner: BaseOperator,
        dead_zone: float = 0.05,
        expo: float = 0.0,
        tau: float = 0.0,
        levels: int = 0,
        dt: float = 0.05,
        seed: int | None = None,
    ) -> None:
        super().__init__(inner, seed)
        self.dead_zone = check_range("dead_zone", dead_zone, 0.0, 1.0 - 1e-9)
        self.expo = check_range("expo", expo, 0.0, 1.0)
        self.tau = check_range("tau", tau, 0.0, math.inf)
        if not isinstance(levels, (int, np.integer)) or levels < 0:
            raise ValueError(f"levels={levels!r} is invalid: must be an integer >= 0")
        self.levels = int(levels)
        self.dt = check_dt(dt)
        self.gain = 1.0 if self.tau == 0 else 1.0 - math.exp(-self.dt / self.tau)

    def allocate(self, n: int) -> None:
        self.output = np.zeros(n)

    def start_episodes(self, mask: np.ndarray, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.output[mask] = 0.0

    def shape(self, x: np.ndarray) -> np.ndarray:
        """Dead zone and expo curve (steps 1-2) of intended deflections x."""
        magnitude = np.abs(x)
        x = np.where(
            magnitude <= self.dead_zone, 0.0, np.sign(x) * (magnitude - self.dead_zone)
        ) / (1.0 - self.dead_zone)
        return (1.0 - self.expo) * x + self.expo * x**3

    def step_batch(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        shaped = self.shape(self.inner_actions(obs, info))
        self.output = self.output + self.gain * (shaped - self.output)
        if self.levels:
            return np.round(self.output * self.levels) / self.levels
        return self.output.copy()
