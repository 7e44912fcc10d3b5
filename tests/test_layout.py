"""The declarative data layout (shared_env.sim.layout) and what is derived from it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import shared_env
from shared_env.config import EnvConfig
from shared_env.filters import FilterStep, HarmonicFilter, make_filter
from shared_env.sim import layout as L
from shared_env.sim.layout import O, ObservationSpec, P, make_params


def test_every_parameter_source_is_a_config_field_and_reaches_the_vector():
    config = EnvConfig()
    for param in L.PARAMETERS:
        if param.source is None:
            continue
        value = config
        for part in param.source.split("."):
            assert hasattr(value, part), f"{param.slot}: {param.source} is not a config field"
            value = getattr(value, part)
    changed = config.replace({"k_a1": 2.5, "robot.omega_max": 1.25, "controller.beta": 0.3})
    params = make_params(changed, make_filter("harmonic"))
    assert params[P.K_A1] == 2.5
    assert params[P.OMEGA_MAX] == 1.25
    assert params[P.BETA] == 0.3
    assert params[P.FILTER] == HarmonicFilter.code


def test_python_filter_marks_the_external_code():
    assert make_params(EnvConfig())[P.FILTER] == L.FILTER_EXTERNAL


def test_slots_are_unique_and_dense():
    for table, enum in ((L.PARAMETERS, P), (L.OUTPUTS, O), (L.FLOAT_STATE, L.S)):
        assert [m.value for m in enum] == list(range(len(table)))
        assert len({row.slot for row in table}) == len(table)


def test_info_keys_come_from_the_output_table():
    env = shared_env.SharedControlEnv(config={"guarantees": "ignore"})
    _, info = env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.2]))
    expected = set(L.INFO_OUTPUTS) | set(L.STATE_INFO) | {"reward_terms"}
    assert set(info) == expected
    assert set(info["reward_terms"]) == set(L.REWARD_OUTPUTS)
    assert set(L.RECORDED_KEYS) <= set(info)


def test_filter_step_fields_are_the_tables_filter_diagnostics():
    names = [f.name for f in dataclasses.fields(FilterStep)]
    diagnostics = [o.info for o in L.FILTER_OUTPUTS if o.step_field]
    assert names == ["omega", "u_h", *diagnostics, "goal_point"]
    step = FilterStep(omega=0.1, u_h=0.2)
    assert step.zone == "safe" and step.active_obstacle == -1 and step.feasible


def test_a_direct_filter_call_returns_a_filter_step_equal_to_one_built_by_init():
    from shared_env.filters.base import FILTER_STEP_FIELDS, RobotState
    from shared_env.scenarios import make_scenario

    episode = make_scenario("paper-single").sample(np.random.default_rng(0))
    harmonic = HarmonicFilter()
    start = RobotState(*episode.start, harmonic.config.robot.v, 0.0, 0.0)
    harmonic.reset(episode, start, None)
    steps = [harmonic(start, u_h, harmonic.config.dt)[1] for u_h in (0.3, -0.2, 0.0)]
    for step in steps:
        assert set(vars(step)) == set(FILTER_STEP_FIELDS)
        built = FilterStep(**{name: getattr(step, name) for name in FILTER_STEP_FIELDS})
        assert step == built and repr(step) == repr(built) and hash(step) == hash(built)
        assert dataclasses.asdict(step) == dataclasses.asdict(built)
        assert dataclasses.replace(step, k_s=0.5).k_s == 0.5
        with pytest.raises(dataclasses.FrozenInstanceError):
            step.k_s = 0.5


@pytest.mark.parametrize("k", [0, 1, 3, 5])
def test_observation_spec_matches_the_env(k):
    env = shared_env.SharedControlEnv(
        config={"obstacles_observed": k, "guarantees": "ignore"}, scenario="random"
    )
    obs, _ = env.reset(seed=1)
    spec = env.obs_spec
    assert spec.size == obs.shape[0] == env.observation_space.shape[0]
    low, high = spec.bounds()
    np.testing.assert_array_equal(low, env.observation_space.low)
    np.testing.assert_array_equal(high, env.observation_space.high)
    assert len(spec.names()) == spec.size
    x, y, theta = env.state.pose(0)
    assert obs[spec.x] == np.float32(x) and obs[spec.y] == np.float32(y)
    assert np.isclose(np.arctan2(obs[spec.sin_theta], obs[spec.cos_theta]), theta, atol=1e-6)
    assert obs[..., spec.obstacle_clearance].shape == (k,)
    if k:
        clearances = obs[spec.obstacle_clearance]
        assert np.all(np.diff(clearances) >= 0)  # ordered by clearance
    assert ObservationSpec.of(obs).k_obstacles == k
    assert ObservationSpec.of(obs[None, :]).k_obstacles == k


def test_observation_spec_of_shares_one_instance_per_length():
    first = ObservationSpec.of(np.zeros(18))
    assert ObservationSpec.of(np.zeros((4, 18))) is first
    assert first.k_obstacles == 3 and ObservationSpec.of(np.zeros(12)).k_obstacles == 1

    class Named(ObservationSpec):
        pass

    assert type(Named.of(np.zeros(18))) is Named  # a subclass gets instances of its own


def test_observation_spec_rejects_a_foreign_length():
    with pytest.raises(ValueError, match="observation length 5"):
        ObservationSpec.of(np.zeros(5))


def test_a_filter_object_passed_in_is_copied_not_changed():
    own = HarmonicFilter(EnvConfig(), hysteresis=False)
    before = own.config
    env = shared_env.SharedControlEnv(filter=own, config={"dt": 0.1, "guarantees": "ignore"})
    vec = shared_env.SharedControlVectorEnv(
        2, filter=own, config={"dt": 0.02, "guarantees": "ignore"}
    )
    assert own.config is before and own.config.dt == 0.05
    assert env.safety_filter is not own and env.safety_filter.config.dt == 0.1
    assert vec.safety_filter is not own and vec.safety_filter.config.dt == 0.02
    assert not env.safety_filter.hysteresis


def test_a_row_read_as_scalars_equals_the_columns_read_as_arrays():
    rng = np.random.default_rng(0)
    rows = rng.uniform(-3.0, 3.0, (20, len(O)))
    rows[:, [col for col, kind in L.INFO_OUTPUTS.values() if kind in ("zone", "index")]] = (
        rng.integers(0, 3, (20, 1))
    )
    by_kind = L.outputs_by_kind((key, col, kind) for key, (col, kind) in L.INFO_OUTPUTS.items())
    assert sum(len(v) for v in by_kind.values()) == len(L.INFO_OUTPUTS)
    for k, row in enumerate(rows):
        values = L.read_outputs(row.tolist(), by_kind)
        for key, (col, kind) in L.INFO_OUTPUTS.items():
            expected = L.output_column(kind, rows[:, col])[k]
            assert values[key] == expected and type(values[key]) is type(expected.item()), key


@pytest.mark.parametrize("k", [0, 1, 3])
def test_an_obstacle_beyond_the_observed_ones_raises_naming_obstacles_observed(k):
    spec = ObservationSpec(k)
    for j in range(k):
        assert spec.obstacle(j) == L.OBS_HEAD + L.OBS_PER_OBSTACLE * j
    for j in (k, -1):
        with pytest.raises(ValueError, match=f"obstacles_observed={k} is too few"):
            spec.obstacle(j)
