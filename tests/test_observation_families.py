"""The falsifier's observation-only input families: their inputs, their search, their replay."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from script_loading import load_script

import shared_env
from shared_env.analysis.falsify import FAMILIES, OBSERVATION_FAMILIES, FamilyPolicy, falsify
from shared_env.analysis.falsify.families import (
    FEEDBACK_GAIN,
    HALF_PERIOD,
    SWITCH_CLEARANCE,
    family_parameters,
)
from shared_env.sim.layout import ObservationSpec

SPEC = ObservationSpec(3)


@pytest.fixture(autouse=True)
def _quiet_guarantees():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", shared_env.GuaranteeWarning)
        yield


def observation(clearance: float, bearing: float, rows: int = 1) -> np.ndarray:
    obs = np.zeros((rows, SPEC.size), dtype=np.float32)
    obs[:, SPEC.obstacle(0)] = clearance
    obs[:, SPEC.obstacle(0) + 1] = bearing
    return obs


def act(policy: FamilyPolicy, obs: np.ndarray) -> list[float]:
    n = obs.shape[0]
    # The zone, active obstacle and theta_tilde say "deep inside a field": the observation
    # families must ignore them.
    return policy.act(obs, np.full(n, "danger"), np.zeros(n, dtype=int), np.ones(n)).tolist()


def test_the_observation_families_are_registered_with_their_sizes():
    assert set(OBSERVATION_FAMILIES) <= set(FAMILIES)
    assert [FAMILIES[f] for f in OBSERVATION_FAMILIES] == [2, 4, 5]


def test_parameters_span_their_documented_ranges():
    low = family_parameters("feedback-then-bang-bang", np.zeros(5))
    high = family_parameters("feedback-then-bang-bang", np.ones(5))
    assert low == (-FEEDBACK_GAIN, -1.0, 0.0, -1.0, HALF_PERIOD[0])
    assert high == (FEEDBACK_GAIN, 1.0, SWITCH_CLEARANCE, 1.0, HALF_PERIOD[1])
    assert family_parameters("bearing-feedback", np.array([0.5, 0.75])) == (0.0, 0.5)


def test_bearing_feedback_steers_at_the_nearest_obstacle_with_a_bias():
    policy = FamilyPolicy("bearing-feedback", np.array([[2.0, 0.1], [8.0, 0.0]]), dt=0.05)
    obs = observation(0.5, 0.2, rows=2)
    assert act(policy, obs) == [float(np.float32(0.5)), 1.0]


def test_feedback_then_constant_switches_once_below_the_switch_clearance():
    policy = FamilyPolicy("feedback-then-constant", np.array([[1.0, 0.0, 0.4, -0.6]]), dt=0.05)
    seen = [act(policy, observation(c, 0.3))[0] for c in (0.9, 0.5, 0.39, 0.8, 2.0)]
    f32 = lambda v: float(np.float32(v))  # noqa: E731
    assert seen == [f32(0.3), f32(0.3), f32(-0.6), f32(-0.6), f32(-0.6)]


def test_feedback_then_bang_bang_alternates_each_half_period():
    policy = FamilyPolicy("feedback-then-bang-bang", np.array([[0.0, 0.2, 1.0, 0.7, 0.1]]), dt=0.05)
    first = act(policy, observation(2.0, 0.0))[0]
    seen = [act(policy, observation(0.5, 0.0))[0] for _ in range(8)]
    f32 = lambda v: float(np.float32(v))  # noqa: E731
    assert first == f32(0.2)
    assert seen == [f32(0.7)] * 2 + [f32(-0.7)] * 2 + [f32(0.7)] * 2 + [f32(-0.7)] * 2


def test_restart_forgets_the_switch():
    policy = FamilyPolicy("feedback-then-constant", np.array([[0.0, 0.1, 0.4, -1.0]]), dt=0.05)
    assert act(policy, observation(0.1, 0.0)) == [-1.0]
    policy.restart(0, (0.0, 0.1, 0.4, -1.0))
    assert act(policy, observation(0.9, 0.0)) == [float(np.float32(0.1))]


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_a_family_that_reads_the_nearest_obstacle_needs_one_observed(family):
    """Without obstacle triples (obstacles_observed=0) a family that reads the nearest
    obstacle raises naming obstacles_observed instead of reading the tail in its place; the
    others act. An aiming step (the safe zone) reads the bearing too."""
    policy = FamilyPolicy(family, np.zeros((1, FAMILIES[family])), dt=0.05)
    obs = np.zeros((1, ObservationSpec(0).size), dtype=np.float32)
    reads = family in OBSERVATION_FAMILIES or family == "worst-case-bias"
    outside = (np.full(1, "safe"), np.full(1, -1), np.zeros(1))
    if reads:
        with pytest.raises(ValueError, match="obstacles_observed=0 is too few"):
            policy.act(obs, *outside)
    else:
        assert np.isfinite(policy.act(obs, *outside)).all()


def test_bearing_feedback_finds_the_unfiltered_collision():
    result = falsify(
        "none",
        families=["bearing-feedback"],
        starts=["aimed"],
        budget=200,
        progress=False,
        stop_below=0.0,
    )
    assert result.collision and result.worst_clearance < 0
    assert result.best.family == "bearing-feedback"


@pytest.mark.parametrize("family", OBSERVATION_FAMILIES)
def test_a_worst_case_of_each_family_replays_exactly(tmp_path, capsys, family):
    result = falsify(
        "cbf",
        config={"dt": 0.1},
        families=[family],
        starts=["aimed"],
        budget=48,
        progress=False,
    )
    result.write(tmp_path / "case", figures=False)
    rollout = load_script("rollout")
    code = rollout.main(
        ["--replay", str(tmp_path / "case" / "worst_case.json"), "--out", str(tmp_path / "r")]
        + ["--no-figures"]
    )
    assert code == 0
    assert "replay matches the recording" in capsys.readouterr().out
