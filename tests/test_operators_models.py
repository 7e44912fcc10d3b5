"""Each operator model against its definition (closed forms, statistics, simulation)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from agents import (
    OPERATORS,
    Attention,
    BangBang,
    Crossover,
    Delayed,
    FajenWarren,
    GoalSeeking,
    Idle,
    JoystickShaping,
    Laggy,
    Mirror,
    Noisy,
    PersistentTurn,
    RandomOperator,
    TowardObstacle,
    Tremor,
    TremorAliasingWarning,
    Waypoints,
    make_operator,
)
from agents.base import BaseOperator, held_of_class
from agents.human import FAJEN_WARREN_2003, fajen_warren_acceleration, pure_pursuit_curvature
from shared_env.env import SharedControlEnv
from shared_env.sim import layout as K

D = K.observation_size(3)


def blank_obs(n: int = 1) -> np.ndarray:
    """Observations with the robot at the origin heading +x, obstacles absent."""
    obs = np.zeros((n, D))
    obs[:, 2] = 1.0
    obs[:, 4] = 0.3
    obs[:, 5] = 3.0
    for k in range(3):
        obs[:, K.OBS_HEAD + K.OBS_PER_OBSTACLE * k] = 100.0
    return obs


def run(op: BaseOperator, steps: int, n: int = 1, obs_fn=None, info_fn=None) -> np.ndarray:
    """Actions (steps, n) of ``op`` on a sequence of observations; t = k dt from step 0."""
    out = np.zeros((steps, n))
    for k in range(steps):
        obs = blank_obs(n) if obs_fn is None else obs_fn(k)
        info = {"t": np.full(n, float(k))} if info_fn is None else info_fn(k)
        out[k] = op.act(obs, info)[:, 0]
    return out


class Counter(BaseOperator):
    """Outputs a fresh value each call (k / 10^6), so a repeat is never a coincidence."""

    def __init__(self) -> None:
        super().__init__()
        self.k = 0

    def act_batch(self, obs, info):
        self.k += 1
        return np.full(obs.shape[0], self.k * 1e-6)


class Recorder(BaseOperator):
    """Returns 0 and records the observations it was shown."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[np.ndarray] = []

    def act_batch(self, obs, info):
        self.seen.append(obs.copy())
        return np.zeros(obs.shape[0])


def binomial_ok(hits: int, n: int, p: float, sigmas: float = 5.0) -> bool:
    return abs(hits - n * p) <= sigmas * math.sqrt(n * p * (1 - p)) + 1


# --- corruptions ----------------------------------------------------------------------------
@pytest.mark.parametrize("eps", [0.15, 0.5])
def test_noisy_replaces_at_rate_eps_with_uniform_actions(eps):
    actions = run(Noisy(Idle(), eps=eps, seed=1), 400, n=50).ravel()
    replaced = actions[actions != 0.0]
    assert binomial_ok(len(replaced), actions.size, eps)
    assert replaced.min() >= -1 and replaced.max() <= 1
    # Uniform on [-1, 1]: a quarter of the replacements in each quarter of the range.
    quarter = np.mean((replaced > 0) & (replaced < 0.5))
    assert abs(quarter - 0.25) < 5 * math.sqrt(0.25 * 0.75 / len(replaced))


@pytest.mark.parametrize("dt", [0.05, 0.1])
def test_laggy_repeats_with_probability_p_to_the_dt(dt):
    p = 0.2
    actions = run(Laggy(Counter(), p=p, dt=dt, seed=3), 400, n=50)
    repeats = int((actions[1:] == actions[:-1]).sum())
    q = p**dt
    assert binomial_ok(repeats, actions[1:].size, q)


def test_laggy_hold_time_in_seconds_does_not_depend_on_dt():
    p = 0.3
    held_one_second = []
    for dt in (0.02, 0.1):
        actions = run(Laggy(Counter(), p=p, dt=dt, seed=5), 200, n=200)
        steps = int(round(1.0 / dt))
        # Share of steps whose action is still the one held one second later.
        still = (actions[steps:] == actions[:-steps]).mean()
        held_one_second.append(still)
    assert held_one_second == pytest.approx([p, p], abs=0.03)


def test_laggy_from_per_step_probability():
    p = Laggy.per_second(0.85, 0.1)
    assert Laggy(Idle(), p=p, dt=0.1).repeat_probability == pytest.approx(0.85)


def test_laggy_takes_the_new_action_at_an_episode_start():
    op = Laggy(Counter(), p=0.999, dt=0.05, seed=0)
    first = run(op, 5)[:, 0]
    restart = op.act(blank_obs(), {"t": np.zeros(1)})[0]
    assert restart != first[-1]


@pytest.mark.parametrize("tau", [0.0, 0.05, 0.2, 0.33])
def test_delayed_acts_on_the_observation_tau_seconds_old(tau):
    dt = 0.05
    recorder = Recorder()
    op = Delayed(recorder, tau=tau, dt=dt)
    m = int(round(tau / dt))

    def obs_fn(k):
        obs = blank_obs(2)
        obs[:, 6] = k
        return obs

    # Env 1 starts a new episode at step 7.
    def info_fn(k):
        return {"t": np.array([k * dt, (k - 7) * dt if k >= 7 else k * dt])}

    run(op, 20, n=2, obs_fn=obs_fn, info_fn=info_fn)
    seen = np.array([s[:, 6] for s in recorder.seen])
    for k in range(20):
        assert seen[k, 0] == max(k - m, 0)
        expected_1 = max(k - m, 7) if k >= 7 else max(k - m, 0)
        assert seen[k, 1] == expected_1


def test_crossover_model_delays_the_bearing():
    op = Crossover(gain=2.0, u_h_max=2.0, reaction_delay=0.2, dt=0.05)

    def obs_fn(k):
        obs = blank_obs()
        obs[:, 6] = 0.01 * k
        return obs

    actions = run(op, 12, obs_fn=obs_fn)[:, 0]
    expected = [0.01 * max(k - 4, 0) for k in range(12)]
    np.testing.assert_allclose(actions, expected, atol=1e-12)
    assert GoalSeeking().delay_steps == 0


def test_attention_lapse_share_and_duration_match_the_markov_chain():
    lapse, recover, dt = 0.5, 2.0, 0.05
    op = Attention(
        Counter(), lapse_rate=lapse, recovery_rate=recover, mode="release", dt=dt, seed=2
    )
    actions = run(op, 4000, n=20)
    lapsing = actions == 0.0
    share = lapsing.mean()
    assert share == pytest.approx(lapse / (lapse + recover), abs=0.03)
    durations = []
    for column in lapsing.T:
        run_length = 0
        for flag in column:
            if flag:
                run_length += 1
            elif run_length:
                durations.append(run_length * dt)
                run_length = 0
    # Discrete-time geometric lapse length: mean dt / p_recover.
    assert np.mean(durations) == pytest.approx(dt / (1 - math.exp(-recover * dt)), rel=0.1)


def test_attention_hold_repeats_the_last_attentive_action():
    op = Attention(Counter(), lapse_rate=2.0, recovery_rate=2.0, mode="hold", dt=0.05, seed=4)
    actions = run(op, 2000)[:, 0]
    changes = np.diff(actions) != 0
    # While lapsing the action is frozen, so some steps repeat and none goes back in time.
    assert 0.2 < 1 - changes.mean() < 0.8
    assert np.all(np.diff(actions) >= 0)


def test_tremor_has_frequency_f_and_amplitude_a():
    f, amplitude, dt = 6.0, 0.2, 0.005
    actions = run(Tremor(Idle(), frequency=f, amplitude=amplitude, dt=dt, seed=0), 2000)[:, 0]
    spectrum = np.abs(np.fft.rfft(actions))
    frequencies = np.fft.rfftfreq(len(actions), dt)
    assert frequencies[np.argmax(spectrum)] == pytest.approx(f, abs=0.1)
    assert actions.max() == pytest.approx(amplitude, rel=0.01)


def test_tremor_warns_when_dt_is_too_coarse():
    with pytest.warns(TremorAliasingWarning, match="Nyquist"):
        Tremor(Idle(), frequency=12.0, dt=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Tremor(Idle(), frequency=6.0, dt=0.05)


def test_joystick_dead_zone_expo_and_quantisation_closed_form():
    op = JoystickShaping(Idle(), dead_zone=0.1, expo=0.5)
    x = np.array([-1.0, -0.55, -0.1, 0.0, 0.05, 0.1, 0.55, 1.0])
    y = (np.abs(x) > 0.1) * np.sign(x) * (np.abs(x) - 0.1) / 0.9
    np.testing.assert_allclose(op.shape(x), 0.5 * y + 0.5 * y**3, atol=1e-12)

    class Constant(BaseOperator):
        def act_batch(self, obs, info):
            return np.full(obs.shape[0], 0.37)

    quantised = JoystickShaping(Constant(), dead_zone=0.0, levels=4)
    assert run(quantised, 1)[0, 0] == 0.25


def test_joystick_lag_reaches_one_minus_one_over_e_after_tau():
    class Full(BaseOperator):
        def act_batch(self, obs, info):
            return np.ones(obs.shape[0])

    tau, dt = 0.5, 0.05
    actions = run(JoystickShaping(Full(), dead_zone=0.0, tau=tau, dt=dt), 40)[:, 0]
    k = np.arange(1, 41)
    np.testing.assert_allclose(actions, 1 - np.exp(-k * dt / tau), atol=1e-12)
    assert actions[9] == pytest.approx(1 - math.exp(-1))


# --- competent operators ----------------------------------------------------------------------
def test_pure_pursuit_arc_passes_through_the_point():
    rng = np.random.default_rng(0)
    for _ in range(50):
        x, y, theta = rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi)
        px, py = rng.uniform(-2, 2), rng.uniform(-2, 2)
        kappa = float(pure_pursuit_curvature(*(np.array([v]) for v in (x, y, theta, px, py)))[0])
        # The circle of curvature kappa tangent to the heading: centre at distance 1/kappa to
        # the left of the robot. The point lies on it.
        if abs(kappa) < 1e-9:
            continue
        cx = x - math.sin(theta) / kappa
        cy = y + math.cos(theta) / kappa
        assert math.hypot(px - cx, py - cy) == pytest.approx(1 / abs(kappa), rel=1e-9)


def test_waypoints_visits_every_point_in_the_env():
    import shared_env  # noqa: F401 - registers the env
    from shared_env.env import SharedControlEnv

    env = SharedControlEnv(scenario="paper-room", filter="none", config={"guarantees": "ignore"})
    obs, info = env.reset(seed=0, options={"start": (0.7, 0.7, 0.0), "target": (4.8, 4.8)})
    points = [(1.5, 2.5), (3.0, 2.7), (4.8, 2.7)]
    op = Waypoints(points, lookahead=0.3)
    closest = [math.inf] * len(points)
    for _ in range(1200):
        obs, _, terminated, truncated, info = env.step(op.act(obs, info))
        for j, (px, py) in enumerate(points):
            closest[j] = min(closest[j], math.hypot(obs[0] - px, obs[1] - py))
        if terminated or truncated:
            break
    assert info["success"]
    assert max(closest) <= 0.3 + 0.3 * 0.05


def test_fajen_warren_acceleration_matches_the_equation():
    rng = np.random.default_rng(1)
    p = FAJEN_WARREN_2003
    for _ in range(20):
        phi_dot, goal_angle, goal_distance = rng.normal(), rng.uniform(-3, 3), rng.uniform(0, 5)
        angles, distances = rng.uniform(-3, 3, 3), rng.uniform(0, 4, 3)
        expected = -p["b"] * phi_dot - p["k_g"] * goal_angle * (
            math.exp(-p["c_1"] * goal_distance) + p["c_2"]
        )
        for a, d in zip(angles, distances, strict=True):
            expected += p["k_o"] * a * math.exp(-p["c_3"] * abs(a)) * math.exp(-p["c_4"] * d)
        got = fajen_warren_acceleration(
            np.array([phi_dot]),
            np.array([goal_angle]),
            np.array([goal_distance]),
            angles[None],
            distances[None],
            **p,
        )
        assert got[0] == pytest.approx(expected, rel=1e-12)


def test_fajen_warren_heading_follows_the_damped_oscillator():
    """Obstacles far away and the goal distance frozen: phi'' = -b phi' - k (phi - psi_g), a
    damped oscillator with a closed-form solution."""
    dt, phi0, d_g = 0.001, 0.3, 5.0
    p = FAJEN_WARREN_2003
    op = FajenWarren(dt=dt, u_h_max=2.0)
    phi = phi0
    headings = []
    for k in range(3000):
        obs = blank_obs()
        obs[0, 2], obs[0, 3] = math.cos(phi), math.sin(phi)
        obs[0, 5], obs[0, 6] = d_g, -phi
        phi_dot = 2.0 * float(op.act(obs, {"t": np.array([k * dt])})[0, 0])
        phi += phi_dot * dt
        headings.append(phi)
    stiffness = p["k_g"] * (math.exp(-p["c_1"] * d_g) + p["c_2"])
    zeta_omega, omega_d = p["b"] / 2, math.sqrt(stiffness - p["b"] ** 2 / 4)
    t = dt * np.arange(1, 3001)
    exact = (
        phi0
        * np.exp(-zeta_omega * t)
        * (np.cos(omega_d * t) + zeta_omega / omega_d * np.sin(omega_d * t))
    )
    np.testing.assert_allclose(headings, exact, atol=5e-3)


def test_fajen_warren_turns_away_from_an_obstacle_ahead():
    obs = blank_obs()
    obs[0, 6] = 0.0
    base = K.OBS_HEAD
    obs[0, base : base + 3] = (0.5, 0.1, 0.3)  # slightly to the left
    action = FajenWarren().act(obs, {"t": np.zeros(1)})[0, 0]
    assert action < 0


# --- adversaries ------------------------------------------------------------------------------
def test_persistent_turn_holds_full_turn_toward_the_obstacle_after_entering_danger():
    op = PersistentTurn()
    zones = ["safe"] * 5 + ["danger"] * 3 + ["safe"] * 5
    bearings = [0.4] * 5 + [-0.3] * 3 + [0.9] * 5

    def obs_fn(k):
        obs = blank_obs()
        obs[0, 6] = 0.2
        obs[0, K.OBS_HEAD + 1] = bearings[k]
        return obs

    def info_fn(k):
        return {"t": np.array([k * 0.05]), "zone": np.array([zones[k]])}

    actions = run(op, 13, obs_fn=obs_fn, info_fn=info_fn)[:, 0]
    np.testing.assert_allclose(actions[:5], 0.2)  # goal seeking: 2 * 0.2 / 2
    np.testing.assert_allclose(actions[5:], -1.0)  # toward the obstacle on the right, held
    left = PersistentTurn(direction="left")
    assert run(left, 13, obs_fn=obs_fn, info_fn=info_fn)[-1, 0] == 1.0


def test_toward_obstacle_and_mirror():
    obs = blank_obs(2)
    obs[:, K.OBS_HEAD + 1] = (0.1, -0.5)
    obs[:, K.OBS_HEAD + 2] = 0.3
    obs[:, 6] = (0.3, -0.2)
    np.testing.assert_allclose(TowardObstacle(gain=5.0).act(obs)[:, 0], (0.5, -1.0))
    np.testing.assert_allclose(Mirror().act(obs)[:, 0], (-0.3, 0.2), rtol=1e-6)


def test_bang_bang_switches_every_half_period():
    actions = run(BangBang(frequency=1.0, dt=0.05), 60)[:, 0]
    np.testing.assert_array_equal(actions, np.tile(np.repeat([1.0, -1.0], 10), 3))
    with pytest.raises(ValueError, match="frequency"):
        BangBang(frequency=10.0, dt=0.05)


def test_random_operator_is_uniform_on_the_range():
    actions = run(RandomOperator(seed=0), 500, n=20).ravel()
    assert actions.min() >= -1 and actions.max() <= 1
    assert abs(actions.mean()) < 5 * math.sqrt(1 / 3 / actions.size)


@pytest.mark.parametrize(
    "build, message",
    [
        (lambda: Noisy(Idle(), eps=1.5), "eps=1.5"),
        (lambda: Laggy(Idle(), p=1.0), "p=1.0"),
        (lambda: Delayed(Idle(), tau=-0.1), "tau=-0.1"),
        (lambda: Attention(Idle(), mode="sleep"), "mode='sleep'"),
        (lambda: Tremor(Idle(), frequency=0.0), "frequency=0.0"),
        (lambda: JoystickShaping(Idle(), levels=-1), "levels=-1"),
        (lambda: Waypoints([]), "points"),
        (lambda: FajenWarren(k_g=-1.0), "k_g=-1.0"),
        (lambda: PersistentTurn(direction="up"), "direction='up'"),
        (lambda: Laggy(Idle(), dt=0.0), "dt=0.0"),
        (lambda: Noisy("goal-seeking"), "inner='goal-seeking'"),
    ],
)
def test_bad_parameters_raise_naming_the_field(build, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(".", r"\.")):
        build()


@pytest.mark.parametrize("k_observed", [0, 1])
@pytest.mark.parametrize("name", sorted(OPERATORS))
def test_every_named_operator_acts_or_names_obstacles_observed(name, k_observed):
    """With fewer observed obstacles than the defaults, an operator either acts (in [-1, 1])
    or raises a ValueError that names obstacles_observed (never an IndexError), and only the
    operators that read obstacle triples, or policies trained on three, raise it."""
    config = {"obstacles_observed": k_observed, "guarantees": "ignore"}
    env = SharedControlEnv(config=config, scenario="paper-room")
    obs, info = env.reset(seed=3)
    arguments = {"points": [(2.0, 2.0), (3.0, 3.0)]} if name == "waypoints" else {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        operator = make_operator(name, **arguments)
    operator.reset(seed=0)
    try:
        for _ in range(3):
            action = operator.act(obs, info)
            assert action.shape == (1,) and np.all(np.abs(action) <= 1.0)
            obs, _, _, _, info = env.step(action)
    except ValueError as error:
        assert "obstacles_observed" in str(error)
        reads_obstacles = {"persistent-turn", "toward-obstacle", "worst-case"}
        assert name in reads_obstacles or name.startswith(("ppo-", "bc-")), name
        assert k_observed == 0 or name.startswith(("ppo-", "bc-")), name


def test_nested_wrappers_of_one_class_draw_different_numbers():
    """noisy(noisy(noisy(idle))) reset with one seed: each level has streams of its own (the
    salt counts the operators of its class it holds), and the innermost draws like a lone
    noisy(idle), so that operators without such nesting keep their streams."""
    nested = make_operator("noisy(inner=noisy(inner=noisy(inner=idle, eps=1.0), eps=1.0), eps=1.0)")
    alone = make_operator("noisy(inner=idle, eps=1.0)")
    levels = [nested, nested.inner, nested.inner.inner]
    for op in (nested, alone):
        op.reset(seed=5)
        op.act(blank_obs(3), {"t": np.zeros(3)})
    draws = [[rng.random() for rng in op.rngs] for op in levels]
    assert len({tuple(d) for d in draws}) == 3
    assert draws[2] == [rng.random() for rng in alone.rngs]
    held = Noisy(Noisy(Idle()))
    assert [held.stream_salt() - held.inner.stream_salt(), held_of_class(held, Idle)] == [1, 1]
