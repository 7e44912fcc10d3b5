"""PPO adversaries against any filter and the natural-versus-adversarial frontier."""

from __future__ import annotations

import json

import pandas as pd
import pytest

pytest.importorskip("stable_baselines3")

import agents.frontier as frontier_module  # noqa: E402
from agents.frontier import COLUMNS, evaluate_against, frontier, model_name  # noqa: E402
from agents.scripted import GoalSeeking  # noqa: E402
from agents.training import TrainSpec, make_training_env  # noqa: E402
from scripts.train_operator import main as train_main  # noqa: E402

TINY_PPO = {"n_steps": 32, "batch_size": 64, "n_epochs": 1}


def tiny_spec(**kwargs) -> TrainSpec:
    options = {"kind": "adversary", "total_steps": 64, "num_envs": 2, "ppo": TINY_PPO}
    options.update(kwargs)
    return TrainSpec(**options)


def test_an_adversary_trains_behind_the_filter_it_is_set_against():
    assert tiny_spec().filter == "harmonic"
    assert tiny_spec(against="cbf").filter == "cbf"
    env = make_training_env(tiny_spec(against="traded"))
    assert env.env.safety_filter.name == "traded"
    env.close()
    assert TrainSpec(kind="cooperative", against="cbf").filter == "none"


def test_an_unknown_filter_is_refused_naming_the_field():
    with pytest.raises(ValueError, match="against='nope'"):
        tiny_spec(against="nope")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["adversary", "--against", "nope"], "--against"),
        (["adversary", "--against", "cbf,none"], "one filter without --sweep"),
        (["cooperative", "--against", "cbf"], "kind 'adversary'"),
        (["adversary", "--sweep", "1,-2"], "--sweep"),
        (["adversary", "--sweep", "a"], "--sweep"),
    ],
)
def test_the_command_rejects_bad_adversary_options(argv, message, tmp_path):
    with pytest.raises(SystemExit, match=message):
        train_main([*argv, "--out", str(tmp_path)])


def test_the_reference_is_perfectly_natural_and_counts_add_up():
    result = evaluate_against(GoalSeeking(), "none", tiny_spec(against="none"), episodes=6)
    assert result["naturalness_gap"] == 0.0
    assert 0 <= result["collision_low"] <= result["collision_rate"] <= result["collision_high"]
    assert result["collision_rate"] + result["success_rate"] <= 1.0
    assert result["worst_least_clearance"] <= result["mean_least_clearance"]


@pytest.mark.slow
def test_the_sweep_writes_table_figures_and_reuses_its_models(tmp_path, monkeypatch):
    out, figures = tmp_path / "models", tmp_path / "figures"
    result = frontier(
        tiny_spec(), ["none"], [0.0, 1.0], out, figures=figures, episodes=4, progress=False
    )
    names = [r["operator"] for r in result["rows"]]
    assert names == ["goal-seeking", model_name("none", 0.0), model_name("none", 1.0)]
    assert (figures / "frontier-none.png").stat().st_size > 0
    table = pd.read_csv(figures / "frontier.csv")
    assert list(table.columns) == list(COLUMNS) and len(table) == 3
    assert "| none | goal-seeking | ref |" in (figures / "frontier.md").read_text()
    assert all(r["jerk_rms"] >= 0 for r in result["rows"])
    calibration = result["calibration"]["none"]
    assert calibration["reference"] == "keyed" and min(0.0, 1.0) <= calibration["weight"] <= 1.0
    assert "Calibrated naturalness" in (figures / "frontier.md").read_text()
    record = json.loads((out / "frontier.json").read_text())
    assert [m["name"] for m in record["models"]] == names[1:]
    assert json.loads((out / f"{names[2]}.json").read_text())["spec"]["naturalness"] == 1.0

    def refuse(*args, **kwargs):
        raise AssertionError("a model with a matching record was trained again")

    monkeypatch.setattr(frontier_module, "train", refuse)
    again = frontier(
        tiny_spec(), ["none"], [0.0, 1.0], out, figures=figures, episodes=4, progress=False
    )
    assert again["rows"] == result["rows"]


def test_the_calibration_line_names_the_weight_and_whether_it_was_bracketed():
    from agents.frontier import calibration_text

    found = {"reference": "keyed", "bandwidth_hz": 0.5, "jerk_rms": 100.0, "weight": 0.42}
    text = calibration_text({"harmonic": {**found, "bracketed": True}})
    assert "w = 0.42" in text and "interpolated" in text and "`harmonic`" in text
    assert "not bracketed" in calibration_text({"none": {**found, "bracketed": False}})
    assert calibration_text({}) == ""
