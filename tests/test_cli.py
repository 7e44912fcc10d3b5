"""The ``shared-env`` command line: dispatch, clean errors, missing extras, fast help."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import tomllib
from script_loading import load_script

import shared_env.cli as cli
from shared_env.cli import common

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["--config", '{"max_steps": 20, "guarantees": "ignore"}', "--no-figures"]


def test_console_script_is_declared_and_resolves():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    module, _, name = project["scripts"]["shared-env"].partition(":")
    assert module == "shared_env.cli" and getattr(cli, name) is cli.main


def test_usage_and_unknown_commands(capsys):
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in cli.COMMANDS)
    assert cli.main([]) == 2
    assert cli.main(["roll"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown command 'roll'" in err[0]


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["rollout", "--filter", "nope"], "filter 'nope' is unknown"),
        (["rollout", "--operator", "nobody"], "operator 'nobody' is unknown"),
        (["rollout", "--scenario", "moon"], "scenario 'moon' is unknown"),
        (["rollout", "--scenario", "missing.toml"], "no such file"),
        (["rollout", "--model", "missing.zip"], "no such .zip file"),
        (["evaluate", "--operators", "goal-seeking", "nobody"], "operator 'nobody'"),
        (["evaluate", "--scenario", "moon"], "scenario 'moon'"),
        (["benchmark", "--filters", "harmonic,nope"], "filter 'nope'"),
        (["benchmark", "--operators", "delayed(tau=0.3),nobody"], "operator 'nobody'"),
        (["benchmark", "--scenarios", "paper-room,moon"], "scenario 'moon'"),
        (["falsify", "--filter", "nope"], "filter 'nope'"),
        (["falsify", "--scenario", "moon"], "scenario 'moon'"),
        (["teleop", "--filter", "nope"], "filter 'nope'"),
        (["train", "cooperative", "--scenario", "moon"], "scenario 'moon'"),
        (["train", "sprinter"], "invalid choice"),
        (["train", "cooperative", "--time-limit", "0"], "'0' is invalid: must be finite and > 0"),
        (["train", "cooperative", "--time-limit", "nan"], "'nan' is invalid"),
        (["train", "cooperative", "--time-limit", "soon"], "expected a number of seconds"),
        (["rollout", "--seed", "-5"], "'-5' is invalid: expected an integer >= 0"),
        (["rollout", "--out", "runs/" + "a" * 300], "a name in it is longer than 255 bytes"),
        (["train", "cooperative", "--num-envs", "0"], "'0' is invalid: expected an integer >= 1"),
        (["evaluate", "--threads", "0"], "'0' is invalid: expected an integer >= 1"),
        (["rollout", "--config", "missing.json"], "config='missing.json' is invalid: no such file"),
        (["rollout", "--operator", "delayed(nosuch=1)"], "delayed takes no argument 'nosuch'"),
        (["rollout", "--episodes", "0"], "'0' is invalid: expected an integer >= 1"),
        (["evaluate", "--episodes", "many"], "'many' is invalid: expected an integer >= 1"),
        (["benchmark", "--workers", "0"], "'0' is invalid: expected an integer >= 1"),
        (["benchmark", "--seeds", "0"], "'0' is invalid: expected an integer >= 1"),
        (["benchmark", "--first-seed", "-4"], "'-4' is invalid: expected an integer >= 0"),
        (["falsify", "--seed", "-1"], "'-1' is invalid: expected an integer >= 0"),
        (["falsify", "--population", "2"], "'2' is invalid: expected an integer >= 4"),
        (["falsify", "--budget", "0"], "'0' is invalid: expected an integer >= 1"),
        (["teleop", "--max-steps", "-1"], "'-1' is invalid: expected an integer >= 1"),
        (["train", "cooperative", "--steps", "-5"], "'-5' is invalid: expected an integer >= 1"),
    ],
)
def test_bad_names_end_with_one_error_line_and_status_2(argv, expected, capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "error:" in lines[0] and expected in lines[0]


def test_help_imports_no_heavy_module():
    code = (
        "import sys\n"
        "from shared_env.cli import main\n"
        f"for command in {sorted(cli.COMMANDS)!r}:\n"
        "    try:\n"
        "        main([command, '--help'])\n"
        "    except SystemExit:\n"
        "        pass\n"
        "heavy = ['torch', 'stable_baselines3', 'matplotlib', 'pandas', 'tqdm', 'cma', 'ray']\n"
        "print('LOADED', [m for m in heavy if m in sys.modules])\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True
    )
    assert "LOADED []" in result.stdout


def test_a_missing_extra_is_one_line_naming_the_extra(monkeypatch, capsys):
    real = common.importlib.util.find_spec
    monkeypatch.setattr(
        common.importlib.util,
        "find_spec",
        lambda name, *a: None if name == "tqdm" else real(name, *a),
    )
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["benchmark", "--preset", "smoke"])
    message = str(exit_info.value.code)
    assert "needs tqdm" in message and "install shared_env[bench]" in message


def test_a_module_missing_at_run_time_is_reported_by_extra(monkeypatch):
    def needs_pandas(argv):
        raise ModuleNotFoundError("No module named 'pandas'", name="pandas")

    monkeypatch.setattr("shared_env.cli.rollout.main", needs_pandas)
    with pytest.raises(common.MissingExtra, match=r"install shared_env\[bench\]"):
        cli.main(["rollout"])


def test_a_command_missing_from_the_installation_is_one_line(monkeypatch, capsys):
    monkeypatch.setitem(cli.COMMANDS, "reproduce", ("shared_env.no_such_module", "x"))
    assert cli.main(["reproduce"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not available" in err[0]


def test_reproduce_writes_the_report_into_out_and_the_script_into_docs(tmp_path, monkeypatch):
    from shared_env.analysis import reproduction

    written = []

    def write_report(out):
        written.append(Path(out))
        return Path(out) / "reproduction.md"

    monkeypatch.setattr(reproduction, "write_report", write_report)
    assert cli.main(["reproduce", "--out", str(tmp_path / "report")]) == 0
    assert cli.main(["reproduce"]) == 0
    assert load_script("reproduce_paper").main([]) == 0
    assert written == [tmp_path / "report", Path("runs/reproduce"), ROOT / "docs"]


@pytest.mark.parametrize(
    ("extra", "expected"),
    [(["--out", "FILE"], "it exists and is not a folder"), (["--samples", "0"], "'0' is invalid")],
)
def test_reproduce_checks_its_arguments_before_it_runs(extra, expected, tmp_path, capsys):
    argv = [tmp_path.joinpath("f").as_posix() if a == "FILE" else a for a in extra]
    tmp_path.joinpath("f").write_text("")
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["reproduce", *argv])
    assert exit_info.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "error:" in lines[0] and expected in lines[0]


@pytest.mark.parametrize("command", ["rollout", "falsify", "benchmark", "evaluate"])
def test_an_output_folder_that_cannot_be_one_is_refused_before_the_work(
    command, tmp_path, monkeypatch, capsys
):
    """``--out`` naming a file, or a folder this process cannot write into, is one ``error:``
    line before anything runs (a falsifier's search is not lost at the end)."""
    import os

    afile = tmp_path / "afile"
    afile.write_text("")
    locked = tmp_path / "locked"
    locked.mkdir()
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: Path(p) != locked and real_access(p, mode))
    for out, expected in [(afile, "it exists and is not a folder"), (locked / "x", "not writable")]:
        with pytest.raises(SystemExit) as exit_info:
            cli.main([command, "--out", str(out)])
        assert exit_info.value.code == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and "error:" in lines[0] and expected in lines[0]


def test_ctrl_c_ends_a_command_with_one_line_and_status_130(monkeypatch, capsys):
    def interrupted(argv):
        raise KeyboardInterrupt

    monkeypatch.setattr("shared_env.cli.falsify.main", interrupted)
    assert cli.main(["falsify"]) == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == "shared-env falsify: interrupted"


def test_scripts_are_thin_wrappers_of_the_commands():
    from shared_env.cli import benchmark, evaluate, falsify, rollout, teleop, train

    pairs = {
        "rollout": rollout,
        "benchmark": benchmark,
        "falsify": falsify,
        "teleop": teleop,
        "train_operator": train,
        "evaluate_operator": evaluate,
    }
    for script, module in pairs.items():
        assert load_script(script).main is module.main


def test_rollout_takes_a_scenario_file(tmp_path, capsys):
    from shared_env.scenarios import paper_single

    path = paper_single().to_file(tmp_path / "single.toml")
    out = tmp_path / "out"
    argv = ["rollout", "--scenario", str(path), "--operator", "idle", "--episodes", "1"]
    assert cli.main([*argv, *SMALL, "--out", str(out)]) == 0
    written = json.loads((out / "config.json").read_text())
    assert written["scenario"]["name"] == "paper-single"


def test_a_scenario_whose_episodes_cannot_be_drawn_is_one_error_line(tmp_path, capsys):
    from shared_env.scenarios import Scenario

    crowded = Scenario(name="crowded", bounds=(0.0, 3.0, 0.0, 3.0), random_obstacles=12)
    path = crowded.to_file(tmp_path / "crowded.toml")
    argv = ["rollout", "--scenario", str(path), "--operator", "idle", "--episodes", "1"]
    assert cli.main([*argv, *SMALL, "--out", str(tmp_path / "out")]) == 2
    lines = [line for line in capsys.readouterr().err.strip().splitlines() if "note:" not in line]
    assert len(lines) == 1 and lines[0].startswith("shared-env rollout: error: scenario 'crowded'")
    assert "attempts" in lines[0]


def test_rollout_takes_a_scenario_with_a_named_start(tmp_path):
    out = tmp_path / "out"
    argv = ["rollout", "--scenario", "paper-single:Z2", "--operator", "idle", "--episodes", "1"]
    assert cli.main([*argv, *SMALL, "--out", str(out)]) == 0
    rows = (out / "episodes.csv").read_text().splitlines()
    assert len(rows) == 2


def test_rollout_takes_waypoints_from_the_operator_spec(tmp_path):
    out = tmp_path / "out"
    spec = "waypoints(points=[[2.0, 1.5], [3.0, 3.0]], lookahead=0.4)"
    argv = ["rollout", "--scenario", "paper-single", "--operator", spec, "--episodes", "1"]
    assert cli.main([*argv, *SMALL, "--out", str(out)]) == 0
    assert json.loads((out / "config.json").read_text())["operator"] == spec


# --- benchmark output folders -------------------------------------------------------------


def benchmark_args(*extra: str) -> list[str]:
    tiny = ["--filters", "none", "--operators", "idle", "--scenarios", "paper-single"]
    tiny += ["--variant", "paper:", "--seeds", "1", "--set", "max_steps=20", "--workers", "1"]
    return [*tiny, "--no-progress", *extra]


def test_each_changed_sweep_gets_its_own_default_folder():
    from shared_env.cli.benchmark import build_sweep, default_out, parse_args

    def folder(*argv: str) -> str:
        args = parse_args(list(argv))
        return default_out(build_sweep(args), args.preset)

    assert folder() == "runs/benchmark-default"
    assert folder("--preset", "smoke") == "runs/benchmark-smoke"
    changed = folder("--axis", "dt=0.02,0.1")
    assert changed.startswith("runs/benchmark-default-") and changed != "runs/benchmark-default"
    assert folder("--axis", "dt=0.02,0.1") == changed
    assert folder("--axis", "dt=0.02,0.05") != changed


@pytest.mark.slow
def test_ray_engine_with_every_cell_cached_says_it_reused_them(tmp_path, capsys):
    out = tmp_path / "bench"
    assert cli.main(["benchmark", *benchmark_args("--out", str(out))]) == 0
    assert "ran 1 cells, reused 0" in capsys.readouterr().out
    assert cli.main(["benchmark", *benchmark_args("--out", str(out), "--engine", "ray")]) == 0
    text = capsys.readouterr().out
    assert "ran 0 cells, reused 1" in text
    assert "every cell was reused" in text and "Ray was not started" in text


# --- train, and models by path ------------------------------------------------------------


def test_train_kinds_match_the_trainer():
    training = pytest.importorskip("agents.training")
    from shared_env.cli.train import KINDS

    assert KINDS == training.KINDS


@pytest.mark.parametrize(
    ("ppo", "match"),
    [
        ("{bad", "not JSON"),
        ("[1]", "JSON object"),
        ('{"n_stepz": 3}', "not PPO keywords"),
        ('{"seed": 3}', "set by --seed"),
        ('{"policy_kwargs": 3}', "policy_kwargs must be an object"),
    ],
)
def test_bad_ppo_overrides_are_one_line(ppo, match, capsys):
    pytest.importorskip("stable_baselines3")
    assert cli.main(["train", "cooperative", "--ppo", ppo, "--no-progress"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines[-1].startswith("shared-env train: error: ") and match in lines[-1]


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["rollout", "--scenario", "paper-single", "--start", "Z9"], "named starts are"),
        (["falsify", "--families", "spiral"], "'spiral' is not one of"),
        (["benchmark", "--set", "dt=0.1,0.2"], "one value only"),
        (["benchmark", "--operators", "noisy(eps=2)", "--seeds", "1"], "eps=2"),
        (["benchmark", "--operators", "waypoints(points=[])", "--seeds", "1"], "points=[]"),
    ],
)
def test_a_bad_value_found_after_parsing_is_one_error_line_and_status_2(argv, expected, capsys):
    assert cli.main(argv) == 2
    lines = [line for line in capsys.readouterr().err.strip().splitlines() if "note:" not in line]
    assert len(lines) == 1 and lines[0].startswith(f"shared-env {argv[0]}: error: ")
    assert expected in lines[0]


@pytest.mark.slow
def test_train_with_a_network_size_then_evaluate_and_rollout_the_model(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    models = tmp_path / "models"
    ppo = {"n_steps": 16, "batch_size": 32, "n_epochs": 1, "policy_kwargs": {"net_arch": [8, 4]}}
    argv = ["train", "cooperative", "--steps", "32", "--num-envs", "2", "--no-progress"]
    argv += ["--ppo", json.dumps(ppo), "--out", str(models), "--name", "tiny"]
    assert cli.main(argv) == 0
    record = json.loads((models / "tiny.json").read_text())
    assert record["spec"]["net_arch"] == [8, 4]
    from agents.sb3 import load_sb3_model

    model = load_sb3_model(models / "tiny.zip")
    layers = [
        m.out_features for m in model.policy.mlp_extractor.policy_net if hasattr(m, "out_features")
    ]
    assert layers == [8, 4]

    evaluation = tmp_path / "evaluation"
    argv = ["evaluate", "--model", str(models / "tiny.zip"), "--episodes", "2"]
    argv += ["--config", '{"max_steps": 20}', "--out", str(evaluation)]
    assert cli.main(argv) == 0
    assert "tiny" in (evaluation / "evaluation.csv").read_text()
    settings = json.loads((evaluation / "evaluation.json").read_text())
    assert settings["operators"] == ["tiny"]

    rollout = tmp_path / "rollout"
    argv = ["rollout", "--model", str(models / "tiny.zip"), "--episodes", "1"]
    assert cli.main([*argv, *SMALL, "--out", str(rollout)]) == 0
    assert json.loads((rollout / "config.json").read_text())["model"] == str(models / "tiny.zip")


def test_guarantee_warnings_of_a_command_are_one_note_each(capsys):
    import warnings

    from shared_env import GuaranteeWarning

    with warnings.catch_warnings(record=True) as shown_as_usual:
        warnings.simplefilter("always")
        with common.guarantee_notes():
            for _ in range(3):
                warnings.warn("Eq. (28) fails", GuaranteeWarning, stacklevel=1)
            warnings.warn("something else", UserWarning, stacklevel=1)
            with pytest.warns(GuaranteeWarning):
                warnings.warn("recorded", GuaranteeWarning, stacklevel=1)
        warnings.warn("after the block", GuaranteeWarning, stacklevel=1)
    err = capsys.readouterr().err.splitlines()
    assert err == ["note: Eq. (28) fails"]
    assert [str(w.message) for w in shown_as_usual] == ["something else", "after the block"]


def test_a_command_says_once_per_machine_that_the_first_run_compiles(tmp_path, monkeypatch, capsys):
    """No marker for these sources: the note; a compiled entry leaves the marker; then none."""
    from shared_env.sim import jit

    monkeypatch.setattr(jit, "_marker_folder", lambda: tmp_path / "cache")
    monkeypatch.setattr(jit, "_MARKED", [])
    note = "note: the first run of this version on this machine compiles the step kernel"
    assert not jit.kernel_compiled()
    assert cli.main(["rollout", "--episodes", "1", *SMALL, "--out", str(tmp_path / "a")]) == 0
    assert note in capsys.readouterr().err
    assert jit.kernel_compiled() and list((tmp_path / "cache").glob("kernel-*.compiled"))
    assert cli.main(["rollout", "--episodes", "1", *SMALL, "--out", str(tmp_path / "b")]) == 0
    assert note not in capsys.readouterr().err
    (next((tmp_path / "cache").glob("kernel-*.compiled"))).unlink()
    with pytest.raises(SystemExit):
        cli.main(["rollout", "--help"])
    assert note not in capsys.readouterr().out + capsys.readouterr().err


def test_the_cache_and_the_marker_go_to_a_folder_that_takes_a_file(tmp_path):
    from shared_env.sim import jit

    assert jit._writable(tmp_path / "new" / "cache") and (tmp_path / "new" / "cache").is_dir()
    assert not list((tmp_path / "new" / "cache").iterdir())  # the probe is removed
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert not jit._writable(blocker / "cache")  # under a file: no folder can be made


def test_probes_of_one_folder_at_once_all_find_it_writable(tmp_path):
    """Threads (like pool workers starting together) probing one folder: none removes another's
    probe file, so none concludes that the folder is read-only and caches elsewhere. With one
    probe name shared by all, about one probe in six failed here."""
    from shared_env.sim import jit

    results: list[bool] = []

    def probe() -> None:
        results.extend(jit._writable(tmp_path) for _ in range(2000))

    threads = [threading.Thread(target=probe) for _ in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert results.count(False) == 0 and len(results) == 8000
    assert not list(tmp_path.iterdir())
