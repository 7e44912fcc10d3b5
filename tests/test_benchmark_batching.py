"""A benchmark cell's seeds stepped as one vector env record the episodes of one single env per
seed: the same columns, goal events, last info and metrics, bit for bit."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import shared_env.analysis.benchmark as benchmark
from agents import OPERATORS as NAMED_OPERATORS
from agents import GoalSeeking, Noisy, make_operator
from agents.base import BaseOperator, env_generators
from agents.sb3 import PPOOperator
from shared_env.analysis.benchmark import Sweep, cell_episodes, deterministic_columns, run_cell
from shared_env.analysis.metrics import episode_metrics
from shared_env.analysis.rollout import run_batch_episodes, run_episode
from shared_env.cli.benchmark import operator_factory
from shared_env.config import EnvConfig
from shared_env.env import SharedControlEnv
from shared_env.filters import FILTERS
from shared_env.vector import SharedControlVectorEnv

#: Operators with memory, randomness or both, and the scripted ones (name, keyword arguments).
OPERATORS = [
    ("worst-case", {}),
    ("goal-seeking", {}),
    ("delayed", {"inner": "worst-case", "tau": 0.3}),
    ("noisy", {"eps": 0.5}),
    ("laggy", {"p": 0.3}),
    ("attention", {"lapse_rate": 1.0, "recovery_rate": 1.0}),
    ("tremor", {"frequency": 2.0, "amplitude": 0.3}),
    ("joystick", {"tau": 0.2, "expo": 0.3, "levels": 10}),
    ("random", {}),
    ("fajen-warren", {}),
    ("persistent-turn", {}),
    ("bang-bang", {"frequency": 2.0}),
    ("toward-obstacle", {}),
    ("mirror", {}),
    ("keyed", {}),
    ("idle", {}),
]


def episodes_both_ways(filter_name, operator_spec, seeds, overrides, scenario="paper-room"):
    """(batched, single): one vector env over ``seeds`` and one single env per seed."""
    name, kwargs = operator_spec
    config = EnvConfig.from_mapping({**overrides, "guarantees": "ignore"})
    vector = SharedControlVectorEnv(
        len(seeds), scenario=scenario, filter=filter_name, config=config
    )
    batched = run_batch_episodes(vector, make_operator(name, config=config, **kwargs), seeds)
    env = SharedControlEnv(scenario=scenario, filter=filter_name, config=config)
    operator = make_operator(name, config=config, **kwargs)
    single = [run_episode(env, operator, seed=seed) for seed in seeds]
    return batched, single, config


def assert_same_episode(batched, single) -> None:
    assert len(batched) == len(single) > 0
    for key in single.records[0]:
        ours, theirs = batched.column(key), single.column(key)
        assert ours.dtype.kind == theirs.dtype.kind, key
        assert np.array_equal(ours, theirs, equal_nan=ours.dtype.kind == "f"), key
    assert batched.records == single.records
    assert batched.goal_events == single.goal_events
    assert batched.last_info == single.last_info
    assert batched.truncated == single.truncated
    assert batched.start == single.start and batched.target == single.target
    assert batched.bounds == single.bounds
    assert np.array_equal(batched.obstacles, single.obstacles)
    assert batched.start_clearance == single.start_clearance
    assert batched.start_center_distance == single.start_center_distance


def same_metrics(a, b, config) -> bool:
    dump = lambda t: json.dumps(episode_metrics(t, config), sort_keys=True)  # noqa: E731
    return dump(a) == dump(b)


@pytest.mark.parametrize("filter_name", sorted(FILTERS))
def test_every_filter_batched_records_the_single_env_episodes(filter_name):
    """Seeds out of order and far apart; the worst-case adversary and a noisy goal seeker."""
    for spec in (("worst-case", {}), ("noisy", {"inner": "goal-seeking", "eps": 0.6})):
        batched, single, config = episodes_both_ways(
            filter_name, spec, [7, 2, 30], {"max_steps": 300, "robot.position_noise": 0.005}
        )
        for ours, theirs in zip(batched, single, strict=True):
            assert_same_episode(ours, theirs)
            assert same_metrics(ours, theirs, config)


@pytest.mark.parametrize("spec", OPERATORS, ids=[name for name, _ in OPERATORS])
def test_every_operator_batched_records_the_single_env_episodes(spec):
    batched, single, config = episodes_both_ways("harmonic", spec, [4, 0, 9], {"max_steps": 400})
    for ours, theirs in zip(batched, single, strict=True):
        assert_same_episode(ours, theirs)
        assert same_metrics(ours, theirs, config)


#: Arguments an operator needs to be built by name.
NEEDS_ARGUMENTS = {"waypoints": {"points": [(2.0, 2.0), (3.0, 3.0)]}}


@pytest.mark.parametrize("name", sorted(n for n in NAMED_OPERATORS if not n.startswith("ppo-")))
def test_every_named_operator_that_says_it_batches_does(name):
    """Every operator of ``agents.OPERATORS`` with its defaults: batched like single envs if it
    says so (so a new operator is checked as soon as it is named), else a policy."""
    operator = make_operator(name, **NEEDS_ARGUMENTS.get(name, {}))
    if not operator.batch_matches_single:
        assert isinstance(operator, PPOOperator)
        return
    batched, single, _ = episodes_both_ways(
        "harmonic", (name, NEEDS_ARGUMENTS.get(name, {})), [6, 1, 13], {"max_steps": 200}
    )
    for ours, theirs in zip(batched, single, strict=True):
        assert_same_episode(ours, theirs)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seeds=st.lists(st.integers(0, 10**6), min_size=1, max_size=5, unique=True),
    spec=st.sampled_from(OPERATORS),
    filter_name=st.sampled_from(["harmonic", "cbf", "traded", "none"]),
    dt=st.sampled_from([0.05, 0.1]),
    max_steps=st.integers(1, 250),
    scenario=st.sampled_from(["paper-room", "random"]),
)
def test_batched_episodes_match_single_envs_over_random_cells(
    seeds, spec, filter_name, dt, max_steps, scenario
):
    batched, single, _ = episodes_both_ways(
        filter_name, spec, seeds, {"dt": dt, "max_steps": max_steps}, scenario
    )
    for ours, theirs in zip(batched, single, strict=True):
        assert_same_episode(ours, theirs)


class SharedStream(BaseOperator):
    """Claims to batch exactly but draws the whole batch from one stream: env i of a batch is
    not the operator reset with seed i."""

    batches_exactly = True

    def act_batch(self, obs, info):
        return self.rng.uniform(-1.0, 1.0, obs.shape[0])


def test_the_comparison_catches_an_operator_whose_batch_differs_from_single_operators():
    config = EnvConfig.from_mapping({"max_steps": 60, "guarantees": "ignore"})
    vector = SharedControlVectorEnv(3, filter="none", config=config)
    batched = run_batch_episodes(vector, SharedStream(), [0, 1, 2])
    env = SharedControlEnv(filter="none", config=config)
    single = [run_episode(env, SharedStream(), seed=seed) for seed in (0, 1, 2)]
    assert not np.array_equal(batched[1].column("u_h"), single[1].column("u_h"))
    with pytest.raises(AssertionError):
        assert_same_episode(batched[1], single[1])


class OneRowPolicy(BaseOperator):
    """Stands for an operator whose batch is not exact (a torch policy)."""

    batches_exactly = False

    def act_batch(self, obs, info):
        return np.zeros(obs.shape[0])


def test_batch_matches_single_covers_the_operators_an_operator_holds():
    assert make_operator("worst-case").batch_matches_single
    assert make_operator("delayed(inner=noisy, tau=0.2)").batch_matches_single
    assert make_operator("persistent-turn").batch_matches_single
    assert PPOOperator.batches_exactly is False
    assert not OneRowPolicy().batch_matches_single
    assert not Noisy(OneRowPolicy()).batch_matches_single
    assert not make_operator("delayed", inner=Noisy(OneRowPolicy())).batch_matches_single

    class Foreign:  # an inner operator from elsewhere, with act_batch only
        def act_batch(self, obs, info):
            return np.zeros(obs.shape[0])

    assert not Noisy(Foreign()).batch_matches_single


def test_a_seed_per_env_reseeds_each_stream_as_its_own_seed():
    parent = np.random.default_rng(0)
    by_list = [g.random(3) for g in env_generators([5, 9, 2], 3, parent, salt=7)]
    by_int = [env_generators(s, 1, parent, salt=7)[0].random(3) for s in (5, 9, 2)]
    assert all(np.array_equal(a, b) for a, b in zip(by_list, by_int, strict=True))
    with pytest.raises(ValueError, match="seed has 2 entries"):
        env_generators([1, 2], 3, parent)
    with pytest.raises(ValueError, match=r"seed=\[1, 2\] is invalid"):
        PPOOperator.reset(object.__new__(PPOOperator), [1, 2])


def test_run_batch_episodes_needs_one_seed_per_env():
    vector = SharedControlVectorEnv(2, config={"guarantees": "ignore"})
    with pytest.raises(ValueError, match="seeds has 3 entries: expected num_envs=2"):
        run_batch_episodes(vector, make_operator("idle"), [0, 1, 2])


class Opaque:
    """An operator known only by ``act`` and ``reset`` (no batch_matches_single)."""

    def __init__(self, inner):
        self.inner = inner

    def reset(self, seed=None):
        self.inner.reset(seed)

    def act(self, obs, info=None):
        return self.inner.act(obs, info)


CELL = Sweep.build(
    filters=("harmonic", "cbf"),
    operators=("worst-case", "delayed(inner=worst-case, tau=0.3)", "noisy(eps=0.4)"),
    scenarios=("paper-room",),
    seeds=(3, 0, 8, 1, 5),
    base={"max_steps": 250},
)


def test_cell_rows_are_the_same_batched_in_chunks_or_one_env_per_seed(monkeypatch):
    """The rows of run_cell do not depend on how the episodes were stepped: one vector env, vector
    envs of two seeds, or a single env per seed (an operator that does not say it batches)."""
    opaque = lambda name, config: Opaque(operator_factory(name, config))  # noqa: E731
    for cell in CELL.cells():
        batched = run_cell(cell, operator_factory)
        one_by_one = run_cell(cell, opaque)
        monkeypatch.setattr(benchmark, "BATCH_SEEDS", 2)
        chunked = run_cell(cell, operator_factory)
        monkeypatch.undo()
        assert [row["seed"] for row in batched] == list(cell.seeds)
        dump = lambda rows: json.dumps(deterministic_columns(rows), sort_keys=True)  # noqa: E731
        assert dump(batched) == dump(one_by_one) == dump(chunked), cell.label()
        assert all(row["filter_time_us"] > 0 for row in batched)


def test_cell_episodes_steps_a_vector_env_only_for_operators_that_batch(monkeypatch):
    made = []
    original = benchmark.SharedControlVectorEnv

    def counting(*args, **kwargs):
        made.append(args[0])
        return original(*args, **kwargs)

    monkeypatch.setattr(benchmark, "SharedControlVectorEnv", counting)
    (cell,) = Sweep.build(("none",), ("worst-case",), ("paper-room",), range(3)).cells()
    config = cell.config()
    cell_episodes(cell, operator_factory("worst-case", config))
    assert made == [3]
    cell_episodes(cell, Opaque(operator_factory("worst-case", config)))
    cell_episodes(cell, OneRowPolicy())
    assert made == [3]


class Jitter(BaseOperator):
    """A user's operator drawing the batch from ``self.rng``; it does not claim to batch."""

    def act_batch(self, obs, info):
        return self.rng.uniform(-1.0, 1.0, obs.shape[0])


class OffsetSeeker(GoalSeeking):
    """A user's subclass of a batching operator with state of its own, set at reset."""

    def reset(self, seed=None):
        super().reset(seed)
        self.bias = np.random.default_rng(seed).uniform(-0.3, 0.3)

    def step_batch(self, obs, info):
        return super().step_batch(obs, info) + self.bias


def test_a_class_batches_only_if_it_says_so_itself():
    """Subclasses inherit no claim: a user's operator takes the single-env path, rows unchanged."""
    assert not Jitter().batch_matches_single and not OffsetSeeker().batch_matches_single
    assert GoalSeeking().batch_matches_single
    (cell,) = Sweep.build(("harmonic",), ("custom",), ("paper-room",), (0, 1, 2)).cells()
    for made in (Jitter, OffsetSeeker):
        rows = run_cell(cell, lambda name, config, made=made: made())
        reference = run_cell(cell, lambda name, config, made=made: Opaque(made()))
        dump = lambda rows: json.dumps(deterministic_columns(rows), sort_keys=True)  # noqa: E731
        assert dump(rows) == dump(reference)


def test_same_step_autoreset_is_refused():
    vector = SharedControlVectorEnv(2, config={"guarantees": "ignore"}, autoreset_mode="SameStep")
    with pytest.raises(ValueError, match="autoreset_mode='SameStep' is invalid"):
        run_batch_episodes(vector, make_operator("idle"), [0, 1])


def test_seeds_per_env_then_an_unseeded_reset_and_another_batch_size():
    # 10 steps of 15 mm cannot reach a wall (0.3 m margin) or an obstacle from a sampled start,
    # so the unseeded episode runs to the step limit whatever start it draws.
    config = EnvConfig.from_mapping({"max_steps": 10, "guarantees": "ignore"})
    operator = make_operator("noisy(inner=random)")
    run_batch_episodes(SharedControlVectorEnv(3, config=config), operator, [1, 2, 3])
    trajectory = run_episode(SharedControlEnv(config=config), operator)
    assert len(trajectory) == 10


def test_episode_columns_hand_out_copies():
    config = EnvConfig.from_mapping({"max_steps": 20, "guarantees": "ignore"})
    (episode,) = run_batch_episodes(
        SharedControlVectorEnv(1, config=config), make_operator("goal-seeking"), [0]
    )
    episode.column("u_h")[:] = 99.0
    assert not np.any(episode.column("u_h") == 99.0)


class Warns(BaseOperator):
    batches_exactly = True

    def act_batch(self, obs, info):
        warnings.warn("operator says something", UserWarning, stacklevel=1)
        return np.zeros(obs.shape[0])


def test_warnings_of_a_batched_operator_reach_the_caller():
    (cell,) = Sweep.build(("none",), ("w",), ("paper-room",), (0, 1), base={"max_steps": 5}).cells()
    with pytest.warns(UserWarning, match="operator says something"):
        cell_episodes(cell, Warns())
