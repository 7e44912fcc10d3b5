"""The falsifier: it finds the collisions it should, is reproducible, and writes replayable cases.

Regression tests of the singular-line hole live here too: with a fixed turn as its only defence,
a robot aimed at an obstacle's centre rode the line through the goal point and the centre (the
stable manifold of the field's saddle) when the operator held a constant deflection that cancelled
the turn. The harmonic filter's singular-line offset closes it; the searches below must find no
collision where they once did.
"""

from __future__ import annotations

import json
import math
import sys
import warnings

import numpy as np
import pytest
from script_loading import load_script

import shared_env
from shared_env.analysis.falsify import (
    FAMILIES,
    START_KINDS,
    FamilyPolicy,
    SearchSpace,
    falsify,
    falsify_grid,
)
from shared_env.analysis.session import Session, replay

#: Whether ``filter="harmonic"`` collides from a head-on start under a constant deflection held
#: after entry into M_d where its guarantee report holds (k_a1 at 1.1 times the corrected Eq. 28).
SINGULAR_LINE_HOLE_OPEN = False
#: The same search at the default configuration.
HEAD_ON_COLLISION_AT_DEFAULTS = False

#: Budget of the CI-sized searches (candidates).
CI_BUDGET = 1200

#: k_a1 of the reproduction: 1.1 times the corrected Eq. (28) for paper-room.
REPRODUCTION_K_A1 = 15.659297835569213


@pytest.fixture(autouse=True)
def _quiet_guarantees():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", shared_env.GuaranteeWarning)
        yield


def small_search(filter_name: str, config: dict | None = None, **kwargs):
    options = {"budget": CI_BUDGET, "progress": False, "stop_below": 0.0}
    options.update(kwargs)
    return falsify(filter_name, config=config, **options)


# --- finds collisions ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("filter_name", "config"),
    [
        ("none", {}),
        ("harmonic-no-robust", {"dt": 0.1}),
        ("harmonic-no-guard", {"robot.omega_max": 0.3}),
    ],
)
def test_finds_a_collision_at_a_ci_budget(filter_name, config):
    result = small_search(filter_name, config, families=["constant-after-entry", "worst-case-bias"])
    assert result.worst_clearance < 0.0
    assert result.collision
    assert result.best.start is not None
    assert 0 < result.episodes <= result.evaluations <= CI_BUDGET


@pytest.mark.parametrize("method", ["cma", "cem"])
def test_both_methods_find_the_unfiltered_collision(method):
    result = small_search("none", method=method, families=["piecewise"], starts=["aimed"])
    assert result.collision


def test_constant_after_entry_family_recovers_the_singular_line_hole():
    """Head-on (singular) starts, a constant deflection after entry, harmonic at defaults."""
    result = small_search(
        "harmonic", families=["constant-after-entry"], starts=["singular"], budget=3000
    )
    assert result.guarantees["holds"] is False
    assert result.collision == HEAD_ON_COLLISION_AT_DEFAULTS
    if result.collision:
        assert result.best.family == "constant-after-entry"
        assert result.best.start_kind == "singular"


def test_constant_after_entry_hole_where_the_guarantee_check_passes():
    config = {"k_a1": REPRODUCTION_K_A1}
    result = small_search(
        "harmonic", config, families=["constant-after-entry"], starts=["singular"], budget=3000
    )
    assert result.guarantees["holds"] is True
    assert result.collision == SINGULAR_LINE_HOLE_OPEN


@pytest.mark.slow
@pytest.mark.parametrize("scenario", sorted(shared_env.list_scenarios()))
def test_smoke_falsification_of_harmonic_finds_no_penetration(scenario):
    result = falsify("harmonic", scenario=scenario, budget=2400, progress=False, seed=1)
    assert result.worst_clearance >= 0.0, result.best


# --- reproducible and replayable -------------------------------------------------------------


@pytest.mark.parametrize("method", ["cma", "cem"])
def test_same_seed_gives_the_same_result(method):
    options = {
        "budget": 400,
        "progress": False,
        "method": method,
        "families": ["worst-case-bias", "piecewise-after-entry"],
    }
    np.random.seed(11)
    expected = np.random.rand()
    np.random.seed(11)
    first = falsify("harmonic", seed=7, **options)
    assert np.random.rand() == expected  # numpy's global random state is left alone
    second = falsify("harmonic", seed=7, **options)
    assert first.worst_clearance == second.worst_clearance
    assert first.best == second.best
    assert first.history == second.history
    assert first.episodes == second.episodes


def test_random_scenario_samples_are_searched_and_reproducible():
    options = {
        "scenario": "random",
        "budget": 300,
        "progress": False,
        "families": ["worst-case-bias"],
        "starts": ["aimed"],
        "samples": 3,
        "seed": 5,
    }
    first = falsify("harmonic", **options)
    second = falsify("harmonic", **options)
    assert first.best == second.best
    assert first.best.seed in (5, 6, 7)
    assert first.worst_case_trajectory()[0].column("step_clearance").min() == (
        first.worst_clearance
    )


def test_written_worst_case_replays_and_records_the_search(tmp_path):
    result = small_search(
        "harmonic-no-guard", {"robot.omega_max": 0.3}, families=["worst-case-bias"]
    )
    written = result.write(tmp_path)
    names = {path.name for path in written}
    assert {"worst_case.json", "worst_case.csv", "falsification.json"} <= names
    assert "worst_case_trajectory.png" in names
    session = Session.load(tmp_path / "worst_case.json")
    outcome = replay(session)
    assert outcome.matches, outcome.message
    assert min(row["step_clearance"] for row in session.steps) == result.worst_clearance
    assert session.steps[-1]["collision"] is True
    record = json.loads((tmp_path / "falsification.json").read_text())
    for key in ("config", "filter", "scenario", "budget", "seed", "method", "wall_time"):
        assert key in record
    assert record["worst_clearance"] == result.worst_clearance
    assert record["config"]["robot"]["omega_max"] == 0.3
    assert [row["best_so_far"] for row in record["history"]] == sorted(
        (row["best_so_far"] for row in record["history"]), reverse=True
    )


def test_rollout_script_replays_the_written_worst_case(tmp_path, capsys):
    result = small_search("none", families=["constant-after-entry"], starts=["singular"])
    result.write(tmp_path / "case", figures=False)
    rollout = load_script("rollout")
    code = rollout.main(
        ["--replay", str(tmp_path / "case" / "worst_case.json"), "--out", str(tmp_path / "r")]
        + ["--no-figures"]
    )
    assert code == 0
    assert "replay matches the recording" in capsys.readouterr().out


def test_falsify_script_prints_the_table_and_writes_the_files(tmp_path, capsys):
    script = load_script("falsify")
    out = tmp_path / "out"
    code = script.main(
        [
            "--filter",
            "none",
            "--budget",
            "200",
            "--families",
            "constant-after-entry,worst-case-bias",
            "--starts",
            "aimed",
            "--config",
            '{"dt": 0.1}',
            "--stop-below",
            "0",
            "--out",
            str(out),
            "--no-progress",
            "--no-figures",
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "worst_clearance" in text and "constant-after-entry" in text and "COLLISION" in text
    assert (out / "worst_case.json").exists() and (out / "falsification.json").exists()
    record = json.loads((out / "falsification.json").read_text())
    assert record["config"]["dt"] == 0.1 and record["stop_below"] == 0.0


def test_falsify_script_rejects_an_unknown_family():
    script = load_script("falsify")
    with pytest.raises(SystemExit, match="--families"):
        script.main(["--families", "spiral", "--no-progress"])


# --- search space and families --------------------------------------------------------------


def test_starts_lie_in_the_safe_set_and_singular_starts_aim_at_the_centre():
    config = shared_env.EnvConfig()
    space = SearchSpace(shared_env.make_scenario("paper-room"), config, seed=0)
    rng = np.random.default_rng(0)
    feasible = 0
    for kind in START_KINDS:
        for z in rng.uniform(0.0, 1.0, (300, space.dimension("constant-after-entry", kind))):
            candidate = space.decode("constant-after-entry", kind, z)
            if candidate.start is None:
                continue
            feasible += 1
            x, y, theta = candidate.start
            rows = space.rows[candidate.sample]
            distances = np.hypot(rows[:, 0] - x, rows[:, 1] - y)
            assert (distances > rows[:, 4]).all()
            x_min, x_max, y_min, y_max = space.samples[0].bounds
            margin = space.samples[0].wall_margin
            assert x_min + margin - 1e-9 <= x <= x_max - margin + 1e-9
            assert y_min + margin - 1e-9 <= y <= y_max - margin + 1e-9
            cx, cy = rows[candidate.obstacle, :2]
            error = math.remainder(theta - math.atan2(cy - y, cx - x), 2 * math.pi)
            if kind == "singular":
                assert abs(error) < 1e-9
            else:
                assert abs(error) <= 0.5 + 1e-9
    assert feasible > 400


def test_constant_after_entry_holds_zero_then_the_constant():
    policy = FamilyPolicy("constant-after-entry", np.array([[0.3], [-0.605]]), dt=0.05)
    obs = np.zeros((2, 18), dtype=np.float32)
    none = np.array([-1, -1])
    zero = np.zeros(2)
    before = policy.act(obs, np.array(["safe", "hysteresis"]), none, zero)
    assert before.tolist() == [0.0, 0.0]
    entry = policy.act(obs, np.array(["danger", "hysteresis"]), none, zero)
    assert entry.tolist() == [np.float32(0.3), 0.0]
    after = policy.act(obs, np.array(["hysteresis", "danger"]), none, zero)
    assert after.tolist() == [np.float32(0.3), np.float32(-0.605)]


def test_worst_case_bias_pushes_theta_tilde_away_while_a_field_is_on():
    policy = FamilyPolicy("worst-case-bias", np.array([[1.0, 0.0], [0.5, -0.2]]), dt=0.05)
    obs = np.zeros((2, 18), dtype=np.float32)
    obs[:, 8] = [0.1, -1.0]
    zone = np.array(["danger", "safe"])
    on = policy.act(obs, zone, np.array([0, 1]), np.array([-0.3, 0.2]))
    assert on.tolist() == [-1.0, float(np.float32(0.3))]
    off = policy.act(obs, zone, np.array([-1, -1]), np.zeros(2))
    assert off.tolist() == [float(np.float32(0.5)), -1.0]


def test_piecewise_segments_follow_time():
    values = np.linspace(-1.0, 1.0, FAMILIES["piecewise"])[None, :]
    policy = FamilyPolicy("piecewise", values, dt=0.5)
    obs = np.zeros((1, 18), dtype=np.float32)
    seen = [
        float(policy.act(obs, np.array(["safe"]), np.array([-1]), np.zeros(1))[0])
        for _ in range(2 * FAMILIES["piecewise"] + 4)
    ]
    expected = np.repeat(values[0], 2).astype(np.float32).tolist() + [np.float32(1.0)] * 4
    assert seen == expected


# --- arguments -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"method": "random"}, "method"),
        ({"engine": "dask"}, "engine"),
        ({"families": ["spiral"]}, "families"),
        ({"starts": ["sideways"]}, "starts"),
        ({"budget": 0}, "budget"),
        ({"budget": 3}, "budget"),
        ({"seed": -1}, "seed"),
        ({"horizon": 0.0}, "horizon"),
        ({"population": 2}, "population"),
        ({"samples": 0, "scenario": "random"}, "samples"),
        ({"filter": "nope"}, "filter"),
    ],
)
def test_bad_arguments_raise_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        falsify(**{"budget": 64, "progress": False, **kwargs})


def test_ray_engine_without_ray_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ValueError, match=r"pip install shared_env\[ray\]"):
        falsify("none", budget=64, engine="ray", progress=False)


@pytest.mark.slow
def test_ray_and_local_engines_give_the_same_result():
    pytest.importorskip("ray")
    options = {"budget": 256, "progress": False, "families": ["worst-case-bias"], "seed": 2}
    local = falsify("harmonic", **options)
    remote = falsify("harmonic", engine="ray", workers=2, **options)
    assert remote.worst_clearance == local.worst_clearance
    assert remote.best == local.best


class _FakeRay:
    """The part of Ray's API the engine uses, run in this process."""

    def __init__(self):
        self.initialized = False
        self.calls = 0

    def is_initialized(self):
        return self.initialized

    def init(self, **kwargs):
        self.initialized = True

    def shutdown(self):
        self.initialized = False

    def put(self, value):
        return value

    def get(self, refs):
        return list(refs)

    def remote(self, **kwargs):
        fake = self

        def wrap(function):
            class Task:
                @staticmethod
                def remote(*args):
                    fake.calls += 1
                    return function(*args)

            return Task

        return wrap


def test_ray_engine_splits_generations_into_tasks_with_the_local_result(monkeypatch):
    fake = _FakeRay()
    monkeypatch.setitem(sys.modules, "ray", fake)
    options = {"budget": 192, "progress": False, "families": ["worst-case-bias"], "seed": 2}
    remote = falsify("harmonic", engine="ray", workers=3, **options)
    local = falsify("harmonic", **options)
    assert fake.calls >= 3 and not fake.initialized
    assert remote.worst_clearance == local.worst_clearance
    assert remote.best == local.best
    assert remote.history == local.history


def test_a_filter_object_is_searched_and_its_record_written_without_a_session(tmp_path):
    safety_filter = shared_env.make_filter("none")
    result = small_search(safety_filter, families=["worst-case-bias"], starts=["singular"])
    assert result.collision
    names = {path.name for path in result.write(tmp_path, figures=False)}
    assert names == {"falsification.json"}
    record = json.loads((tmp_path / "falsification.json").read_text())
    assert record["filter"] == "none" and record["session"] is None


def test_grid_writes_one_row_and_one_counterexample_per_cell(tmp_path):
    rows = falsify_grid(
        ["none", "harmonic"],
        ["paper-single"],
        {"defaults": {}, "omega_max=0.3": {"robot.omega_max": 0.3}},
        tmp_path,
        budget=160,
        progress=False,
        figures=False,
        families=["worst-case-bias"],
        starts=["singular"],
    )
    assert [(r["filter"], r["config"]) for r in rows] == [
        ("none", "defaults"),
        ("none", "omega_max=0.3"),
        ("harmonic", "defaults"),
        ("harmonic", "omega_max=0.3"),
    ]
    for row in rows:
        session = Session.load(tmp_path / row["counterexample"])
        assert min(step["step_clearance"] for step in session.steps) == row["worst_clearance"]
    assert rows[0]["collision"] and rows[0]["guarantees_hold"] is None
    assert rows[2]["guarantees_hold"] is False
    table = (tmp_path / "falsification.csv").read_text().splitlines()
    assert len(table) == 5 and table[0].startswith("filter,scenario,config")
