"""Output folders hold one run: an earlier run's files are removed, files written together are
written whole (Ctrl-C waits), and an interrupted run leaves its own configuration and nothing of
another run's."""

from __future__ import annotations

import json
import os
import signal

import pytest

import shared_env.cli as cli
from shared_env.analysis.io import deferred_interrupts, remove_outputs, write_json

SMALL = ["--config", '{"max_steps": 20, "guarantees": "ignore"}']


def test_remove_outputs_deletes_the_named_files_and_their_temporaries_only(tmp_path):
    names = ["config.json", "episodes.csv", "episode0_trajectory.png", "episode0.mp4"]
    kept = ["notes.txt", "episodes.csv.bak", "other_trajectory.png"]
    hidden = [".episode0.mp4.k2j3.mp4", ".config.json.abc.tmp"]
    for name in names + kept + hidden:
        (tmp_path / name).write_text("x")
    (tmp_path / "episode0_folder").mkdir()
    patterns = ("config.json", "episodes.csv", "episode0.*", "episode0_*")
    removed = remove_outputs(tmp_path, patterns)
    assert sorted(p.name for p in removed) == sorted(names + hidden)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([*kept, "episode0_folder"])
    assert remove_outputs(tmp_path / "missing", patterns) == []


def test_ctrl_c_waits_until_files_written_together_are_written(tmp_path):
    with pytest.raises(KeyboardInterrupt), deferred_interrupts():
        os.kill(os.getpid(), signal.SIGINT)
        write_json(tmp_path / "a.json", {"a": 1})
        write_json(tmp_path / "b.json", {"b": 2})
    assert json.loads((tmp_path / "b.json").read_text()) == {"b": 2}
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    with deferred_interrupts():  # nothing received: nothing raised afterwards
        write_json(tmp_path / "c.json", {})


def test_a_rollout_into_an_earlier_rollouts_folder_keeps_none_of_its_files(tmp_path):
    out = tmp_path / "out"
    first = ["rollout", "--scenario", "paper-single", "--operator", "idle", "--episodes", "2"]
    assert cli.main([*first, *SMALL, "--out", str(out)]) == 0
    stale = out / "episode0_stale.png"
    stale.write_text("from another run")
    second = ["rollout", "--scenario", "paper-room", "--operator", "worst-case", "--episodes", "1"]
    assert cli.main([*second, *SMALL, "--no-figures", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["config.json", "episodes.csv"]
    assert json.loads((out / "config.json").read_text())["operator"] == "worst-case"


def test_an_interrupted_rollout_leaves_its_configuration_and_no_other_runs_results(
    tmp_path, monkeypatch, capsys
):
    from shared_env.cli import rollout

    out = tmp_path / "out"
    argv = ["rollout", "--scenario", "paper-single", "--operator", "idle", "--episodes", "1"]
    assert cli.main([*argv, *SMALL, "--out", str(out)]) == 0
    calls = []
    real = rollout.run_episode

    def interrupted(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(rollout, "run_episode", interrupted)
    argv = ["rollout", "--scenario", "paper-room", "--operator", "worst-case", "--episodes", "3"]
    assert cli.main([*argv, *SMALL, "--out", str(out)]) == 130
    assert "interrupted" in capsys.readouterr().err
    config = json.loads((out / "config.json").read_text())
    assert config["operator"] == "worst-case" and config["episodes"] == 3
    assert not (out / "episodes.csv").exists()  # written when every episode is done
    figures = sorted(p.name for p in out.iterdir() if p.name.startswith("episode0_"))
    assert figures  # the new run's first episode, finished before the interruption
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_an_interrupted_video_leaves_no_file(tmp_path):
    pytest.importorskip("imageio")
    from agents import make_operator
    from shared_env import SharedControlEnv
    from shared_env.viz.video import RecordEpisodeVideo

    env = SharedControlEnv(scenario="paper-single", render_mode="rgb_array")
    recorder = RecordEpisodeVideo(env, tmp_path, episodes=(0,), fmt="gif", stride=4)
    obs, info = recorder.reset(seed=0)
    operator = make_operator("idle")
    for _ in range(6):
        recorder.step(operator.act(obs, info))
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".episode0")]
    recorder.abort()
    assert not list(tmp_path.iterdir())


def test_a_default_out_that_cannot_be_written_is_one_error_line(monkeypatch, capsys, tmp_path):
    from shared_env.analysis import paths

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(paths.os, "access", lambda path, mode: False)
    argv = ["rollout", "--scenario", "paper-single", "--operator", "idle", "--episodes", "1"]
    assert cli.main([*argv, *SMALL]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "is not writable (the default; choose a folder with --out)" in err
    assert not (tmp_path / "runs").exists()


def test_a_sweep_removes_an_earlier_sweeps_report_and_records_its_search(tmp_path):
    from shared_env.analysis.benchmark import REPORT_OUTPUTS, Sweep, run_sweep
    from shared_env.cli.benchmark import operator_factory

    assert "summary.*" in REPORT_OUTPUTS
    for name in ("summary.md", "summary.png", "tradeoff.png", "episodes.csv"):
        (tmp_path / name).write_text("an earlier sweep")
    sweep = Sweep.build(
        filters=["none"], operators=["idle"], scenarios=["paper-single"], seeds=[0], name="one"
    )
    run_sweep(sweep, tmp_path, operator_factory, workers=1, progress=False, report=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cells", "config.json"]
    assert "falsify" not in json.loads((tmp_path / "config.json").read_text())


def test_a_saved_model_never_sits_beside_another_models_record(tmp_path):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from agents.sb3 import save_sb3_model

    (tmp_path / "tiny.json").write_text('{"sha256": "of another model"}')
    model = PPO("MlpPolicy", "Pendulum-v1", n_steps=64, batch_size=64, device="cpu")
    path, digest = save_sb3_model(model, tmp_path, "tiny")
    assert path.name == "tiny.zip" and len(digest) == 64
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.zip"]
