"""Loading SB3 model files: nothing is unpickled that acting does not need."""

from __future__ import annotations

import base64
import hashlib
import json
import os
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import agents  # noqa: E402
from agents import MODELS_DIR, PPO_MODELS, make_operator  # noqa: E402

SHIPPED = MODELS_DIR / "ppo-cooperative.zip"


class _CreatesFile:
    """Unpickling this runs ``os.system("touch <target>")``."""

    def __init__(self, target: Path) -> None:
        self.target = target

    def __reduce__(self):
        return (os.system, (f"touch '{self.target}'",))


def _pickled(target: Path) -> str:
    return base64.b64encode(pickle.dumps(_CreatesFile(target))).decode()


def _rewrite_data(source: Path, dest: Path, edit) -> None:
    """Copy the SB3 zip ``source`` to ``dest`` with its ``data`` record edited by ``edit``."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(dest, "w") as zout:
        for item in zin.infolist():
            content = zin.read(item.filename)
            if item.filename == "data":
                data = json.loads(content)
                edit(data)
                content = json.dumps(data).encode()
            zout.writestr(item, content)


@pytest.mark.parametrize(
    "key",
    ["lr_schedule", "clip_range", "observation_space", "action_space", "policy_class", "_last_obs"],
)
def test_pickled_entries_of_a_model_file_are_never_unpickled(tmp_path, key):
    marker = tmp_path / "PWNED"
    evil = tmp_path / "evil.zip"

    def poison(data):
        data[key][":serialized:"] = _pickled(marker)

    _rewrite_data(SHIPPED, evil, poison)
    operator = make_operator("ppo-cooperative", path=evil)
    assert not marker.exists()
    reference = make_operator("ppo-cooperative")
    obs = np.zeros((3, 18), dtype=np.float32)
    np.testing.assert_array_equal(operator.act(obs, None), reference.act(obs, None))
    make_operator("ppo-cooperative", path=evil, trust=True)
    assert not marker.exists()


def test_model_needing_other_unpickling_is_refused_unless_trusted(tmp_path):
    marker = tmp_path / "PWNED"
    evil = tmp_path / "evil.zip"

    def add_entry(data):
        data["extra_state"] = {":type:": "<class 'object'>", ":serialized:": _pickled(marker)}

    _rewrite_data(SHIPPED, evil, add_entry)
    with pytest.raises(ValueError, match=r"refused.*unpickle \['extra_state'\].*trust=True"):
        make_operator("ppo-cooperative", path=evil)
    assert not marker.exists()
    make_operator("ppo-cooperative", path=evil, trust=True)
    assert marker.exists()


@pytest.mark.parametrize("name", sorted(PPO_MODELS))
def test_shipped_models_match_their_recorded_sha256(name):
    record = json.loads((MODELS_DIR / f"{PPO_MODELS[name]}.json").read_text())
    digest = hashlib.sha256((MODELS_DIR / record["model"]).read_bytes()).hexdigest()
    assert digest == record["sha256"]


def test_tampered_shipped_model_is_refused(tmp_path, monkeypatch):
    shutil.copy(MODELS_DIR / "ppo-cooperative.json", tmp_path / "ppo-cooperative.json")
    _rewrite_data(SHIPPED, tmp_path / "ppo-cooperative.zip", lambda data: data.update(seed=1))
    monkeypatch.setattr(agents, "MODELS_DIR", tmp_path)
    with pytest.raises(ValueError, match="SHA-256 .* differs from the recorded"):
        make_operator("ppo-cooperative")


def test_not_a_model_file_is_a_clear_error(tmp_path):
    bogus = tmp_path / "bogus.zip"
    bogus.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a stable-baselines3 zip"):
        make_operator("ppo-cooperative", path=bogus)
