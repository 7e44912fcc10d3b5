"""Options of the scripts that become paths are checked before any work starts."""

from __future__ import annotations

from pathlib import Path

import pytest
from script_loading import load_script

from shared_env.analysis.paths import file_stem, input_file, output_folder

BAD_STEMS = ["../x", "a/b", "a\\b", "..", ".hidden", "", "x..y", "a\0b", "x" * 200]


@pytest.mark.parametrize("stem", BAD_STEMS)
def test_file_stem_rejects_separators_and_dot_dot(stem):
    with pytest.raises(ValueError, match="name=.* is invalid"):
        file_stem(stem)


@pytest.mark.parametrize("stem", ["ppo-cooperative", "run_2.v1", "A"])
def test_file_stem_accepts_plain_names(stem):
    assert file_stem(stem) == stem


def test_output_folder_rejects_files_and_paths_below_files(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    for bad in (afile, afile / "sub", "", "a\0b"):
        with pytest.raises(ValueError, match="out=.* is invalid"):
            output_folder(bad)
    assert output_folder(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"


def test_input_file_needs_an_existing_file_with_the_suffix(tmp_path):
    (tmp_path / "s.txt").write_text("{}")
    with pytest.raises(ValueError, match="no such file"):
        input_file(tmp_path / "missing.json", "--replay", (".json",))
    with pytest.raises(ValueError, match="expected a .json file"):
        input_file(tmp_path / "s.txt", "--replay", (".json",))


def _parse_error(script: str, argv: list[str], capsys) -> str:
    module = load_script(script)
    with pytest.raises(SystemExit) as exit_info:
        module.parse_args(argv)
    assert exit_info.value.code == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if "error:" in line]
    assert len(lines) == 1
    return lines[0]


@pytest.mark.parametrize("name", ["../x", "sub/x", ".."])
def test_train_operator_rejects_a_name_that_leaves_out(name, capsys, tmp_path):
    line = _parse_error("train_operator", ["cooperative", "--name", name], capsys)
    assert f"--name={name!r} is invalid" in line


def test_train_rejects_a_bad_name_before_training(tmp_path):
    from agents.training import TrainSpec, train

    pytest.importorskip("stable_baselines3")
    (tmp_path / "out").mkdir()
    with pytest.raises(ValueError, match=r"name='\.\./x' is invalid"):
        spec = TrainSpec(
            kind="cooperative",
            total_steps=8,
            num_envs=1,
            ppo={"n_steps": 8, "batch_size": 8, "n_epochs": 1},
        )
        train(spec, tmp_path / "out", "../x", progress=False)
    assert list(tmp_path.rglob("*")) == [tmp_path / "out"]


@pytest.mark.parametrize(
    ("script", "argv"),
    [
        ("train_operator", ["cooperative", "--out", "{file}"]),
        ("train_operator", ["cooperative", "--tensorboard", "{file}/tb"]),
        ("rollout", ["--out", "{file}"]),
        ("teleop", ["--out", "{file}"]),
        ("evaluate_operator", ["--out", "{file}/sub"]),
        ("benchmark", ["--out", "{file}"]),
    ],
)
def test_output_options_that_cannot_be_folders_are_rejected(script, argv, capsys, tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    line = _parse_error(script, [a.replace("{file}", str(afile)) for a in argv], capsys)
    assert "is invalid" in line and str(afile) in line


def test_rollout_replay_needs_an_existing_json(capsys, tmp_path):
    line = _parse_error("rollout", ["--replay", str(tmp_path / "none.json")], capsys)
    assert "--replay=" in line and "no such file" in line


@pytest.mark.parametrize("script", ["rollout", "teleop", "train_operator"])
def test_config_option_is_checked_up_front(script, capsys, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"dt": -1}')
    argv = (["cooperative"] if script == "train_operator" else []) + ["--config", str(bad)]
    line = _parse_error(script, argv, capsys)
    assert "dt=-1" in line


def test_train_leaves_no_partial_file_when_saving_fails(tmp_path, monkeypatch):
    pytest.importorskip("stable_baselines3")
    import agents.training as training

    def failing_save(self, path, *args, **kwargs):
        Path(path).write_bytes(b"half a model")
        raise OSError("disk full")

    monkeypatch.setattr(training.PPO, "save", failing_save)
    spec = training.TrainSpec(
        kind="cooperative",
        total_steps=8,
        num_envs=1,
        ppo={"n_steps": 8, "batch_size": 8, "n_epochs": 1},
    )
    with pytest.raises(OSError, match="disk full"):
        training.train(spec, tmp_path, "tiny", progress=False)
    assert list(tmp_path.iterdir()) == []
