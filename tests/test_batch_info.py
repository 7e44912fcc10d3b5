"""The vector env's info dict: gymnasium's format, built on access, values fixed at the step."""

from __future__ import annotations

import copy
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers.vector import DictInfoToList, RecordEpisodeStatistics

import shared_env
from shared_env import SharedControlVectorEnv
from shared_env.sim.batch_info import BatchInfo

N = 5


def stepped(mode: str = "SameStep", steps: int = 60, seed: int = 4) -> SharedControlVectorEnv:
    vec = SharedControlVectorEnv(N, scenario="random", autoreset_mode=mode)
    vec.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        vec.step(rng.uniform(-1, 1, (N, 1)))
    return vec


def assert_entry_matches(value, expected) -> None:
    """A vector info entry for one env equals the single env's info value."""
    if expected is None:
        assert np.isnan(value).all()
    elif isinstance(expected, tuple):
        assert tuple(float(v) for v in value) == expected
    elif isinstance(expected, float) and math.isnan(expected):
        assert math.isnan(value)
    else:
        assert value == expected
        assert type(value.item() if isinstance(value, np.generic) else value) is type(expected)


def assert_matches_single_infos(infos: dict, vec: SharedControlVectorEnv, final: bool) -> None:
    for i in range(N):
        single = vec.state.info(i, final=final)
        own = {key for key in infos if not key.lstrip("_").startswith("final_")}
        assert set(single) | {"_" + key for key in single} == own
        for key, expected in single.items():
            if key == "reward_terms":
                for term, term_value in expected.items():
                    assert_entry_matches(infos[key][term][i], term_value)
            else:
                assert_entry_matches(infos[key][i], expected)


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_vector_info_equals_each_envs_info(mode):
    vec = SharedControlVectorEnv(N, scenario="random", autoreset_mode=mode)
    vec.reset(seed=1)
    rng = np.random.default_rng(1)
    finals = 0
    for _ in range(300):
        *_, infos = vec.step(rng.uniform(-1, 1, (N, 1)))
        assert isinstance(infos, dict)
        assert_matches_single_infos(infos, vec, final=False)
        if "final_info" in infos:
            finals += 1
            done = vec.state.done != 0
            assert np.array_equal(infos["_final_info"], done)
            assert_matches_single_infos(infos["final_info"], vec, final=True)
    assert finals > 0 or mode == "NextStep"


def test_values_are_those_of_their_step():
    vec = stepped()
    untouched = vec.state.infos()
    built = vec.state.infos().copy()
    rng = np.random.default_rng(0)
    for _ in range(40):
        vec.step(rng.uniform(-1, 1, (N, 1)))
    assert list(untouched) == list(built)
    for key, value in built.items():
        if key == "reward_terms":
            for term, term_value in value.items():
                assert np.array_equal(untouched[key][term], term_value)
        else:
            assert np.array_equal(untouched[key], value, equal_nan=value.dtype.kind == "f")


def test_entries_have_gymnasium_vector_format():
    infos = stepped().state.infos()
    for key in ("t", "zone", "collision", "active_obstacle", "pose", "goal_point"):
        assert len(infos[key]) == N and infos["_" + key].all()
    assert infos["zone"].dtype.kind == "U" and infos["collision"].dtype == bool
    assert infos["active_obstacle"].dtype == np.int64 and infos["pose"].shape == (N, 3)
    assert infos["reward_terms"]["_progress"].all()
    keys = list(infos)
    assert keys.index("_t") > keys.index("reward_terms")  # values first, then the masks


def test_masks_of_every_env_are_read_only_and_stay_true():
    vec = SharedControlVectorEnv(N, parallel=False)
    vec.reset(seed=0)
    _, _, _, _, first = vec.step(np.zeros(N))
    mask = first["_reward_terms"]
    assert mask.dtype == bool and mask.shape == (N,) and mask.all()
    with pytest.raises(ValueError, match="read-only"):
        mask[0] = False
    for _ in range(3):
        _, _, _, _, infos = vec.step(np.ones(N))
        assert infos["_t"].all() and infos["reward_terms"]["_progress"].all()
    assert mask.all()


def test_behaves_as_a_dict():
    vec = stepped()
    infos = vec.state.infos()
    reference = vec.state.infos().copy()
    assert type(reference) is dict
    assert len(infos) == len(reference)
    assert "t" in infos and "_t" in infos and "missing" not in infos
    assert infos.get("missing", 7) == 7 and infos.get("t") is not None
    infos["episode"] = {"r": np.zeros(N)}
    infos["t"] = "replaced"
    assert infos.pop("t") == "replaced" and "t" not in infos
    del infos["zone"]
    assert "zone" not in infos and len(infos) == len(reference) - 1
    assert list(infos)[-1] == "episode"
    assert set(dict(infos)) == set(reference) - {"t", "zone"} | {"episode"}
    assert set({**infos}) == set(dict(infos))
    for clone in (copy.copy(infos), copy.deepcopy(infos), pickle.loads(pickle.dumps(infos))):
        assert type(clone) is dict and set(clone) == set(dict(infos))
        assert np.array_equal(clone["collision"], reference["collision"])
    merged = infos | {"extra": 1}
    assert merged["extra"] == 1 and "extra" not in infos
    assert "collision" in repr(infos)
    with pytest.raises(KeyError):
        _ = infos["missing"]
    with pytest.raises(KeyError):
        del infos["missing"]


def test_equality_builds_every_entry():
    def double(recipe):
        return 2 * recipe

    assert BatchInfo({"a": 1, "b": 2}, double) == {"a": 2, "b": 4}
    plain = {"a": 2, "b": 4}
    assert plain == BatchInfo({"a": 1, "b": 2}, double)  # noqa: SIM300 - the reflected ==
    assert BatchInfo({"a": 1, "b": 2}, double) != {"a": 2}
    assert BatchInfo({"a": 1}, double) == BatchInfo({"a": 2}, lambda recipe: recipe)


@pytest.mark.parametrize(
    "change",
    [
        lambda info: info["a"],
        lambda info: info.__setitem__("b", 0),
        lambda info: info.__delitem__("c"),
        lambda info: info.pop("a"),
        lambda info: info.setdefault("b"),
        lambda info: info.update({"c": 5}),
        lambda info: info.clear(),
        lambda info: info.popitem(),
        lambda info: list(info),
    ],
    ids=["read", "set", "del", "pop", "setdefault", "update", "clear", "popitem", "iterate"],
)
def test_the_recipes_are_shared_and_never_written(change):
    recipes = {"a": 1, "b": 2, "c": 3}
    info = BatchInfo(recipes, lambda recipe: 10 * recipe)
    other = BatchInfo(recipes, lambda recipe: 10 * recipe)
    change(info)
    assert recipes == {"a": 1, "b": 2, "c": 3}
    assert other == {"a": 10, "b": 20, "c": 30}


def test_unread_entries_are_not_built():
    calls = []

    def make(recipe):
        calls.append(recipe)
        return recipe * 2

    info = BatchInfo({"a": 1, "b": 2, "_a": 3}, make)
    assert info["b"] == 4 and calls == [2]
    assert info["b"] == 4 and calls == [2]
    assert list(info) == ["a", "b", "_a"] and sorted(calls) == [1, 2, 3]


@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_gymnasium_vector_wrappers(mode):
    vec = gym.make_vec(
        shared_env.ENV_ID,
        num_envs=3,
        vectorization_mode="vector_entry_point",
        scenario="random",
        autoreset_mode=mode,
        max_episode_steps=50,
    )
    env = DictInfoToList(RecordEpisodeStatistics(vec))
    env.reset(seed=2)
    episodes = 0
    for _ in range(120):
        *_, infos = env.step(np.ones((3, 1)))
        assert isinstance(infos, list) and len(infos) == 3
        assert all("collision" in info for info in infos)
        episodes += sum("episode" in info for info in infos)
    assert episodes >= 6


def test_single_env_info_is_built_on_reading_and_equals_the_full_info():
    env = shared_env.SharedControlEnv(scenario="random", config={"guarantees": "ignore"})
    env.reset(seed=2)
    rng = np.random.default_rng(2)
    kept = []
    for step in range(300):
        _, _, terminated, truncated, info = env.step(rng.uniform(-1.5, 1.5, 1))
        full = env.state.info(0)
        assert isinstance(info, dict)
        if step % 3 == 0:  # some infos read at once, others only after later steps
            assert list(info) == list(full) and info == full
            for key, value in full.items():
                assert type(info[key]) is type(value)
        else:
            kept.append((info, full))
        if terminated or truncated:
            env.reset()
    for info, full in kept:  # each is a snapshot of its own step
        assert info == full
