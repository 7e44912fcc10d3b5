"""Configuration values outside their physical range, of the wrong type or given twice."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from shared_env import EnvConfig, SharedControlEnv, load_config
from shared_env.config import ConfigError, overrides_from_text

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    ("overrides", "named"),
    [
        ({"controller": {"goal_clearance": 3e10}}, "controller.goal_clearance=30000000000.0"),
        ({"goal_clearance": 1e300}, "controller.goal_clearance=1e+300"),
        ({"obstacles_observed": 10**9}, "obstacles_observed=1000000000"),
        ({"obstacles_observed": 1e9}, "obstacles_observed=1000000000"),
        ({"robot": {"radius": 1e300}}, "robot.radius=1e+300"),
        ({"dt": 1e6}, "dt=1000000.0"),
        ({"dt": 1e-300}, "dt=1e-300"),
        ({"U_h": 1e300}, "U_h=1e+300"),
        ({"robot": {"v": 1e30}}, "robot.v=1e+30"),
        ({"robot": {"v_max": 1e30}}, "robot.v_max=1e+30"),
        ({"robot": {"speed_noise": 1e30}}, "robot.speed_noise=1e+30"),
        ({"robot": {"omega_max": 1e30}}, "robot.omega_max=1e+30"),
        ({"robot": {"actuator_tau": 1e30}}, "robot.actuator_tau=1e+30"),
        ({"robot": {"position_noise": 1e30}}, "robot.position_noise=1e+30"),
        ({"robot": {"heading_noise": 1e30}}, "robot.heading_noise=1e+30"),
        ({"k_a1": 1e300}, "controller.k_a1=1e+300"),
        ({"k_a2": 1e300}, "controller.k_a2=1e+300"),
        ({"beta": 1e300}, "controller.beta=1e+300"),
        ({"gamma": 1e300}, "controller.gamma=1e+300"),
        ({"eps": 1e300}, "controller.eps=1e+300"),
        ({"history": 10**8}, "controller.history=100000000"),
        ({"goal_horizon": 1e300}, "controller.goal_horizon=1e+300"),
        ({"singular_offset": 1e300}, "controller.singular_offset=1e+300"),
        ({"singular_band": 1e300}, "controller.singular_band=1e+300"),
        ({"max_steps": 10**12}, "max_steps=1000000000000"),
        ({"max_steps": 1e300}, "max_steps=1e+300"),
        ({"target_radius": 1e300}, "target_radius=1e+300"),
        ({"reward": {"reach": 1e300}}, "reward.reach=1e+300"),
    ],
)
def test_values_outside_the_physical_range_are_rejected(overrides, named):
    with pytest.raises(ConfigError, match=named.replace(".", r"\.").replace("+", r"\+")):
        EnvConfig.from_mapping(overrides)


@pytest.mark.parametrize(
    ("overrides", "named"),
    [
        ({"max_steps": True}, "max_steps=True"),
        ({"omega_max": True}, "robot.omega_max=True"),
        ({"dt": False}, "dt=False"),
        ({"history": True}, "controller.history=True"),
        ({"obstacles_observed": np.bool_(True)}, "obstacles_observed="),
        ({"reward": {"reach": True}}, "reward.reach=True"),
        ({"dt": {}}, "dt={}"),
        ({"controller": {"k_a1": {"x": 1}}}, "controller.k_a1="),
        ({"robot": 5}, "robot=5"),
        ({"robot": {"profile": ["x"]}}, "robot profile \\['x'\\]"),
        ({"robot.profile": {"a": 1}}, "robot profile {'a': 1}"),
        ({"k_a1": 1.0, "controller.k_a1": 2.0}, "controller.k_a1 is given twice"),
        ({"k_a1": 1.0, "controller": {"k_a1": 2.0}}, "controller.k_a1 is given twice"),
        ({"omega_max": 1.0, "robot.omega_max": 1.0}, "robot.omega_max is given twice"),
        ({"guarantees": ["warn"]}, "guarantees="),
        ({"reward": {"kind": ["operator"]}}, "reward.kind="),
        ({"dt": "0.05"}, "dt='0.05'"),
        ({"dt": 1j}, "dt=1j"),
        ({"dt": None}, "dt=None"),
    ],
)
def test_values_of_the_wrong_type_are_rejected(overrides, named):
    with pytest.raises(ConfigError, match=named):
        EnvConfig.from_mapping(overrides)


def test_a_mapping_is_required_at_the_top():
    for bad in (["x"], 3, "dt"):
        with pytest.raises(ConfigError, match="give a mapping"):
            EnvConfig.from_mapping(bad)


def test_numpy_numbers_are_accepted_as_numbers():
    config = EnvConfig.from_mapping({"history": np.int64(5), "dt": np.float64(0.02)})
    assert config.controller.history == 5 and type(config.controller.history) is int
    assert config.dt == 0.02 and type(config.dt) is float


def test_profile_values_may_be_overridden_once():
    config = EnvConfig.from_mapping({"robot": "irobot-create", "robot.omega_max": 1.0})
    assert config.robot.omega_max == 1.0 and config.robot.radius == 0.17
    with pytest.raises(ConfigError, match="robot.profile is given twice"):
        EnvConfig.from_mapping({"robot": "irobot-create", "robot.profile": "ideal"})


@pytest.mark.parametrize(
    ("suffix", "text", "expected"),
    [
        (".yaml", "dt: [0.05\n", "unreadable"),
        (".yaml", "- 1\n- 2\n", "top level is a list"),
        (".yaml", "3\n", "top level is a int"),
        (".json", "[1]", "top level is a list"),
        (".json", "{oops", "unreadable"),
        (".toml", "dt = = 1", "unreadable"),
        (".yaml", "dt: -1\n", "dt=-1"),
    ],
)
def test_bad_config_files_are_config_errors_naming_the_file(tmp_path, suffix, text, expected):
    path = tmp_path / f"bad{suffix}"
    path.write_text(text)
    with pytest.raises(ConfigError, match=expected) as error:
        load_config(path)
    assert str(path) in str(error.value)
    with pytest.raises(ConfigError, match=expected):
        overrides_from_text(str(path))


def test_pyyaml_is_a_declared_dependency():
    text = (ROOT / "pyproject.toml").read_text()
    dependencies = text.split("dependencies = [", 1)[1].split("]", 1)[0].lower()
    assert "pyyaml" in dependencies


def test_the_env_rejects_hanging_values():
    with pytest.raises(ConfigError, match="goal_clearance"):
        SharedControlEnv(config={"controller.goal_clearance": 3e10})


GOAL_SCRIPT = """
import math
import numpy as np
from shared_env.model.goal import push_into_safe_set
room = np.array([[x, y, 0.37, 0.9, 1.1] for x, y in ((1.4, 4.0), (4.1, 3.9), (2.7, 1.5))])
p = (4.715723521231632, 0.18472066418005395)
g = (4.945188891529519, 1.9700345424194108)
for clearance in (3e10, 1e300, float("inf"), float("nan")):
    gx, gy = push_into_safe_set(*p, *g, room, 3, clearance)
    print(clearance, gx, gy)
gx, gy = push_into_safe_set(*p, *g, room, 3, 3e10)
assert math.isfinite(gx) and math.hypot(gx - p[0], gy - p[1]) >= 3e10
"""


@pytest.mark.parametrize("disable_jit", ["0", "1"])
def test_goal_point_search_is_bounded_whatever_the_clearance(disable_jit):
    """Discs far larger than the goal margin once kept the search running forever (compiled
    code cannot be interrupted, hence the separate process with a timeout)."""
    env = dict(os.environ, NUMBA_DISABLE_JIT=disable_jit)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    result = subprocess.run(
        [sys.executable, "-c", GOAL_SCRIPT],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=True,
    )
    assert len(result.stdout.splitlines()) == 4
