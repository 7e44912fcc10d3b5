"""Batches of operators: N envs are N independent operators; same seed, same actions."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import agents
from agents import OPERATORS, JoystickShaping, Noisy, make_operator, parse_operator_spec
from agents.base import BaseOperator
from shared_env.config import EnvConfig
from shared_env.env import SharedControlEnv
from shared_env.vector import SharedControlVectorEnv

CONFIG = {"guarantees": "ignore"}
#: Operators without randomness or memory issues that need extra arguments.
NEEDS_ARGUMENTS = {"waypoints": {"points": [(2.0, 2.0), (3.0, 3.0)]}}
STOCHASTIC_OR_STATEFUL = [
    ("noisy", {"eps": 0.5}),
    ("laggy", {"p": 0.3}),
    ("delayed", {"tau": 0.15}),
    ("attention", {"lapse_rate": 1.0, "recovery_rate": 1.0}),
    ("tremor", {"frequency": 5.0, "amplitude": 0.3}),
    ("joystick", {"tau": 0.2, "expo": 0.3, "levels": 10}),
    ("random", {}),
    ("fajen-warren", {}),
    ("crossover", {}),
    ("persistent-turn", {}),
    ("bang-bang", {"frequency": 2.0}),
    ("waypoints", NEEDS_ARGUMENTS["waypoints"]),
]


def build(name: str, seed: int | None = None, **kwargs) -> BaseOperator:
    kwargs = {**NEEDS_ARGUMENTS.get(name, {}), **kwargs}
    if seed is not None:
        kwargs["seed"] = seed
    return make_operator(name, **kwargs)


@pytest.mark.parametrize("name, kwargs", STOCHASTIC_OR_STATEFUL)
def test_batch_of_n_equals_n_single_operators(name, kwargs):
    """Env i of a vector env seeded s with a batched operator seeded s acts like a single env
    seeded s + i with a single operator seeded s + i (up to each env's first episode end)."""
    n, seed, steps = 3, 11, 150
    vector = SharedControlVectorEnv(n, filter="harmonic", config=CONFIG)
    batched = build(name, seed, **kwargs)
    obs, info = vector.reset(seed=seed)
    batch_actions, alive = [], np.ones(n, dtype=bool)
    alive_history = []
    for _ in range(steps):
        actions = batched.act(obs, info)
        batch_actions.append(actions[:, 0].copy())
        alive_history.append(alive.copy())
        obs, _, terminated, truncated, info = vector.step(actions)
        alive &= ~(terminated | truncated)
    batch_actions = np.array(batch_actions)
    alive_history = np.array(alive_history)
    for i in range(n):
        env = SharedControlEnv(filter="harmonic", config=CONFIG)
        single = build(name, seed + i, **kwargs)
        obs, info = env.reset(seed=seed + i)
        for k in range(steps):
            if not alive_history[k, i]:
                break
            action = single.act(obs, info)
            assert action.shape == (1,)
            assert action[0] == batch_actions[k, i], (name, i, k)
            obs, _, terminated, truncated, info = env.step(action)


@pytest.mark.parametrize("name, kwargs", STOCHASTIC_OR_STATEFUL)
def test_same_seed_same_actions(name, kwargs):
    def actions_of(seed):
        env = SharedControlVectorEnv(4, config=CONFIG)
        op = build(name, seed, **kwargs)
        obs, info = env.reset(seed=3)
        out = []
        for _ in range(300):
            actions = op.act(obs, info)
            out.append(actions.copy())
            obs, _, _, _, info = env.step(actions)
        return np.array(out)

    first = actions_of(5)
    np.testing.assert_array_equal(first, actions_of(5))
    if name in ("noisy", "random", "laggy", "attention", "tremor"):
        assert not np.array_equal(first, actions_of(6))


def test_reset_with_a_seed_replays_the_episode():
    env = SharedControlEnv(config=CONFIG)
    op = Noisy(agents.GoalSeeking(), eps=0.5, seed=0)

    def episode():
        obs, info = env.reset(seed=2)
        op.reset(seed=9)
        actions = []
        for _ in range(100):
            action = op.act(obs, info)
            actions.append(float(action[0]))
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        return actions

    assert episode() == episode()


def test_autoreset_restarts_the_state_of_that_env_only():
    """A vector env in NEXT_STEP mode: the env that ended restarts its operator state at the
    observation with t == 0, the others carry on."""
    env = SharedControlVectorEnv(2, config={**CONFIG, "max_steps": 30})
    op = make_operator("bang-bang", frequency=1.0)
    obs, info = env.reset(seed=0)
    actions = []
    for _ in range(45):
        a = op.act(obs, info)
        actions.append(a[:, 0].copy())
        obs, _, _, _, info = env.step(a)
    actions = np.array(actions)
    # Both envs truncate at their 30th step; the next step is the reset step (its action is
    # ignored) and returns the t == 0 observation, so the square wave restarts at action 31.
    np.testing.assert_array_equal(actions[20:30], 1.0)
    np.testing.assert_array_equal(actions[30], -1.0)
    np.testing.assert_array_equal(actions[31:41], 1.0)
    np.testing.assert_array_equal(actions[41:45], -1.0)


@pytest.mark.parametrize("name", sorted(n for n in OPERATORS if not n.startswith("ppo-")))
def test_every_operator_builds_by_name_and_acts_on_batches(name):
    op = build(name, u_h_max=2.0, dt=0.05)
    env = SharedControlVectorEnv(5, config=CONFIG)
    obs, info = env.reset(seed=0)
    for _ in range(20):
        actions = op.act(obs, info)
        assert actions.shape == (5, 1) and actions.dtype == np.float32
        assert np.all(np.abs(actions) <= 1)
        obs, _, _, _, info = env.step(actions)


def test_unknown_operator_name_raises():
    with pytest.raises(ValueError, match="operator='nobody'"):
        make_operator("nobody")


def test_wrappers_by_name_pass_env_settings_to_the_inner_operator():
    op = make_operator("noisy", inner="crossover", u_h_max=3.0, dt=0.1, eps=0.2)
    assert op.inner.u_h_max == 3.0 and op.inner.dt == 0.1 and op.eps == 0.2


@settings(max_examples=60, deadline=None)
@given(
    x=st.lists(st.floats(-3, 3), min_size=1, max_size=8),
    dead_zone=st.floats(0, 0.9),
    expo=st.floats(0, 1),
)
def test_joystick_shape_is_odd_monotone_and_in_range(x, dead_zone, expo):
    op = JoystickShaping(agents.Idle(), dead_zone=dead_zone, expo=expo)
    values = np.clip(np.sort(np.asarray(x)), -1, 1)
    shaped = op.shape(values)
    assert np.all(np.abs(shaped) <= 1 + 1e-12)
    assert np.all(np.diff(shaped) >= -1e-12)
    np.testing.assert_allclose(op.shape(-values), -shaped, atol=1e-12)
    np.testing.assert_allclose(op.shape(np.array([1.0, -1.0])), [1.0, -1.0], atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(eps=st.floats(0, 1), seed=st.integers(0, 2**31))
def test_noisy_actions_stay_in_range(eps, seed):
    op = Noisy(agents.GoalSeeking(gain=50.0), eps=eps, seed=seed)
    obs = np.zeros((8, 18))
    obs[:, 6] = np.linspace(-3, 3, 8)
    actions = op.act(obs, {"t": np.zeros(8)})
    assert np.all(np.abs(actions) <= 1)


# --- built for the env's configuration ------------------------------------------------------
def _settings_seen(operator, found=None) -> list[tuple[str, str, float]]:
    """(operator class, attribute, value) of every dt and u_h_max held by an operator and the
    operators it wraps."""
    found = [] if found is None else found
    for attribute in ("dt", "u_h_max"):
        if hasattr(operator, attribute):
            found.append((type(operator).__name__, attribute, getattr(operator, attribute)))
    for child in ("inner", "approach"):
        if hasattr(operator, child):
            _settings_seen(getattr(operator, child), found)
    return found


@pytest.mark.filterwarnings("ignore::agents.TremorAliasingWarning")
@pytest.mark.parametrize("name", sorted(n for n in OPERATORS if not n.startswith("ppo-")))
def test_every_operator_takes_dt_and_u_h_from_the_env_configuration(name):
    config = EnvConfig.from_mapping({"dt": 0.1, "U_h": 3.0})
    operator = make_operator(name, config=config, **NEEDS_ARGUMENTS.get(name, {}))
    for owner, attribute, value in _settings_seen(operator):
        expected = 0.1 if attribute == "dt" else 3.0
        assert value == expected, f"{name}: {owner}.{attribute} = {value}, not {expected}"
    mapping = make_operator(name, config={"dt": 0.1, "U_h": 3.0}, **NEEDS_ARGUMENTS.get(name, {}))
    assert _settings_seen(mapping) == _settings_seen(operator)


def test_wrapped_and_approach_operators_get_the_configuration_too():
    config = {"dt": 0.1, "U_h": 3.0}
    delayed = make_operator("delayed", config=config, inner="crossover", tau=0.3)
    assert delayed.delay_steps == 3 and delayed.inner.delay_steps == 2  # 0.3 s, 0.2 s at 0.1 s
    assert delayed.inner.u_h_max == 3.0
    turn = make_operator("persistent-turn", config=config, approach="goal-seeking")
    assert turn.approach.u_h_max == 3.0


def test_explicit_env_settings_are_a_shorthand_and_must_agree_with_a_config():
    op = make_operator("crossover", u_h_max=3.0, dt=0.1)
    assert (op.u_h_max, op.dt) == (3.0, 0.1)
    same = make_operator("crossover", config={"dt": 0.1}, dt=0.1)
    assert same.dt == 0.1
    with pytest.raises(ValueError, match="dt=0.05 is invalid"):
        make_operator("crossover", config={"dt": 0.1}, dt=0.05)
    with pytest.raises(ValueError, match="config="):
        make_operator("idle", config=[1, 2])


def test_operator_specs_carry_keyword_arguments():
    assert parse_operator_spec("idle") == ("idle", {})
    assert parse_operator_spec("delayed(inner=worst-case, tau=0.3)") == (
        "delayed",
        {"inner": "worst-case", "tau": 0.3},
    )
    nested = make_operator(
        "noisy(inner=delayed(inner=crossover, tau=0.4), eps=0.5)", config={"dt": 0.2}
    )
    assert nested.eps == 0.5 and nested.inner.delay_steps == 2 and nested.inner.inner.dt == 0.2
    for bad in (
        "delayed(tau=0.3",
        "delayed(tau)",
        "delayed(tau=1, tau=2)",
        "idle)",
        "delayed(x=1)y",
    ):
        with pytest.raises(ValueError):
            make_operator(bad)
    with pytest.raises(ValueError, match="'tau' is given in the spec and as a keyword"):
        make_operator("delayed(tau=0.3)", tau=0.2)


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ("delayed(nosuch=1)", "delayed takes no argument 'nosuch'"),
        ("noisy(inner=delayed(tua=0.2), eps=0.5)", "delayed takes no argument 'tua'"),
        ("persistent-turn(approach=crossover(gian=2))", "crossover takes no argument 'gian'"),
        ("worst-case(tau=1)", "worst-case takes no argument 'tau'"),
        ("ppo-cooperative(bogus=1)", "ppo-cooperative takes no argument 'bogus'"),
        ("ppo-filter-aware(bogus=1)", "ppo-filter-aware takes no argument 'bogus'"),
        ("waypoints", r"waypoints needs points="),
        ("waypoints(points=[[1, 2], [3, true]])", r"points='\[\[1, 2\], \[3, true\]\]' is not a"),
        ("waypoints(points=[[1, 2]]])", r"unbalanced '\]'"),
        ("waypoints(points=[[1, 2], [3, 4])", r"unbalanced '\['"),
        ("waypoints(points=[x])", r"points='\[x\]' is not a list of numbers"),
        ("waypoints(points=[(1])", r"unbalanced '\]'"),
    ],
)
def test_an_argument_an_operator_does_not_take_is_named_before_anything_is_built(spec, expected):
    from agents import check_operator_spec

    with pytest.raises(ValueError, match=expected):
        check_operator_spec(spec)
    with pytest.raises(ValueError, match=expected):
        make_operator(spec)


def test_a_single_env_info_is_read_as_a_batch_of_one():
    from agents.base import SingleEnvInfo, batch_info_of

    info = {"t": 0.5, "zone": "safe", "goal_point": None, "reward_terms": {"progress": 1.0}}
    batch = batch_info_of(info, True, 1)
    assert isinstance(batch, SingleEnvInfo)
    assert np.array_equal(batch["t"], [0.5]) and batch["t"] is batch["t"]
    assert batch["zone"].tolist() == ["safe"]
    assert batch["goal_point"].shape == (1, 2) and np.isnan(batch["goal_point"]).all()
    assert "reward_terms" not in batch and sorted(batch) == ["goal_point", "t", "zone"]
    assert len(batch) == 3 and batch.get("missing") is None and "t" in batch
    with pytest.raises(KeyError):
        batch["reward_terms"]
    vector_info = {"t": np.zeros(4)}
    assert batch_info_of(vector_info, False, 4) is vector_info
    assert batch_info_of(None, True, 1) == {}


def test_a_list_of_points_is_a_spec_value():
    spec = "waypoints(points=[[1, 0.5], [2.5, 1.5]], lookahead=0.2)"
    assert parse_operator_spec(spec) == (
        "waypoints",
        {"points": [[1, 0.5], [2.5, 1.5]], "lookahead": 0.2},
    )
    operator = make_operator(spec)
    assert operator.points.tolist() == [[1.0, 0.5], [2.5, 1.5]] and operator.lookahead == 0.2
    with pytest.raises(ValueError, match=r"points=\[\[1, 2\], \[3\]\] is invalid"):
        make_operator("waypoints(points=[[1, 2], [3]])")


def test_the_ppo_factories_take_ppo_operators_keywords_and_check_them_without_sb3():
    import inspect
    import subprocess
    import sys

    from agents import OPERATORS, PPO_MODELS
    from agents.sb3 import PPOOperator

    own = set(inspect.signature(PPOOperator).parameters)
    for name in PPO_MODELS:
        assert set(inspect.signature(OPERATORS[name]).parameters) == own, name
    code = (
        "import sys, agents\n"
        "try:\n"
        "    agents.check_operator_spec('ppo-adversary(determinstic=false)')\n"
        "except ValueError as error:\n"
        "    print(error)\n"
        "print('stable_baselines3' in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.splitlines()
    assert "ppo-adversary takes no argument 'determinstic'" in out[0]
    assert out[1] == "False"


def test_the_checks_of_a_spec_count_the_keywords_passed_beside_it():
    points = {"points": [[1.0, 2.0]]}
    assert make_operator("waypoints", **points).points.tolist() == [[1.0, 2.0]]
    noisy = make_operator("noisy(inner=waypoints, eps=0.2)", inner_kwargs=points)
    assert noisy.inner.points.tolist() == [[1.0, 2.0]]
    turn = make_operator("persistent-turn(approach=waypoints)", approach_kwargs=points)
    assert turn is not None
    with pytest.raises(ValueError, match="goal-seeking takes no argument 'foo'"):
        make_operator("goal-seeking", foo=1)
    with pytest.raises(ValueError, match=r"inner=delayed\(tua=0.2\): .*takes no argument 'tua'"):
        make_operator("noisy(inner=delayed(tua=0.2), eps=0.5)")


@pytest.mark.parametrize(
    "points",
    ["[[1" + "0" * 400 + ", 1]]", "[" * 400 + "]" * 400, "[" * 1200 + "]" * 1200],
)
def test_extreme_lists_in_a_spec_are_refused_by_name(points):
    with pytest.raises(ValueError, match="points="):
        make_operator(f"waypoints(points={points})")


def test_a_ppo_surrogate_takes_a_digest_to_check():
    pytest.importorskip("stable_baselines3")
    from agents import MODELS_DIR, shipped_model_sha256

    digest = shipped_model_sha256("ppo-cooperative")
    path = MODELS_DIR / "ppo-cooperative.zip"
    assert make_operator("ppo-cooperative", path=path, sha256=digest) is not None
    with pytest.raises(ValueError, match="refused"):
        make_operator("ppo-cooperative", path=path, sha256="0" * 64)
    with pytest.raises(ValueError, match="refused"):
        make_operator("ppo-cooperative", sha256="0" * 64)


@pytest.mark.parametrize(
    ("spec", "field"),
    [
        ("goal-seeking(gain=NaN)", "gain=nan"),
        ("goal-seeking(gain=0)", "gain=0"),
        ("goal-seeking(u_h_max=Infinity)", "U_h=inf"),
        ("worst-case(aim_gain=NaN)", "aim_gain=nan"),
    ],
)
def test_a_gain_that_is_not_a_positive_number_is_refused_by_name(spec, field):
    with pytest.raises(ValueError, match=field):
        make_operator(spec)


def test_a_scenario_argument_its_factory_does_not_take_is_a_scenario_error():
    import shared_env

    with pytest.raises(shared_env.ScenarioError, match="'paper-room' takes no argument 'foo'"):
        shared_env.make_scenario("paper-room", foo=1)
    assert shared_env.make_scenario("random", n_obstacles=2).random_obstacles == 2
