"""docs/tutorial.md runs as written: its Python code blocks, in order, in one namespace."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

TUTORIAL = Path(__file__).resolve().parents[1] / "docs" / "tutorial.md"

_PYTHON_BLOCK = re.compile(r"^```python\n(.*?)^```", re.MULTILINE | re.DOTALL)


def code_blocks(path: Path = TUTORIAL) -> list[str]:
    """The ```python blocks of a Markdown file, in order."""
    return _PYTHON_BLOCK.findall(path.read_text(encoding="utf-8"))


def test_tutorial_code_blocks_compile():
    blocks = code_blocks()
    assert len(blocks) == 4  # train, evaluate, benchmark, figure
    for k, block in enumerate(blocks):
        compile(block, f"{TUTORIAL.name} block {k + 1}", "exec")


@pytest.mark.slow
def test_tutorial_runs_and_writes_its_files(tmp_path, monkeypatch):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("pandas")
    pytest.importorskip("matplotlib")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "tutorial"}
    for k, block in enumerate(code_blocks()):
        exec(compile(block, f"{TUTORIAL.name} block {k + 1}", "exec"), namespace)
    out = tmp_path / "runs" / "tutorial"
    for name in ("my-operator.zip", "my-operator.json", "my-operator_trajectory.png"):
        assert (out / name).stat().st_size > 0
    for name in ("summary.png", "tradeoff.png", "summary.md", "episodes.csv"):
        assert (out / "benchmark" / name).stat().st_size > 0
    assert set(namespace["result"].frame()["filter"]) == {"harmonic", "cbf"}
