"""The documentation stays self-contained: relative links resolve, nothing points outside.

Every relative link in the repository's Markdown files (README, CHANGELOG, docs/, ...) must name
a file or folder that exists inside the repository. No file may refer to a notes file that is
not part of the repository, or to a ``shared`` folder beside the repository. The packaging
files (LICENSE, CITATION.cff, CHANGELOG, py.typed) must agree with pyproject.toml.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path
from urllib.parse import unquote

import pytest

import shared_env

ROOT = Path(__file__).resolve().parents[1]

#: Folders never scanned when git cannot list the repository's files (see .gitignore).
SKIPPED_DIRS = {".git", "runs", "build", "dist", "__pycache__", "node_modules"}

#: References to material outside the repository. The notes file's name is assembled from parts
#: so that this file does not contain it; ``../shared_env`` is this package, not a reference.
FORBIDDEN = {
    "notes file": re.compile(("PAPER" + "_" + "NOTES").encode()),
    "sibling shared folder": re.compile(rb"\.\./shared(?!_env)"),
}

_FENCE = re.compile(r"^(```|~~~).*?^\1[^\n]*$", re.MULTILINE | re.DOTALL)
_INLINE_CODE = re.compile(r"`[^`\n]*`")
_INLINE_LINK = re.compile(r"!?\[[^\]\n]*\]\(\s*<?([^)\s>]+)>?(?:\s+(?:\"[^\"]*\"|'[^']*'))?\s*\)")
_REFERENCE_LINK = re.compile(r"^\s{0,3}\[[^\]\n]+\]:\s*<?(\S+?)>?(?:\s|$)", re.MULTILINE)
_HTML_LINK = re.compile(r"(?:src|href)\s*=\s*[\"']([^\"']+)[\"']")
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


def repository_files(root: Path = ROOT) -> list[Path]:
    """The repository's files: tracked and untracked-but-not-ignored, or a walk without git;
    never the files of a virtual environment made inside the checkout (a folder holding a
    ``pyvenv.cfg``, whatever its name), which are not the project's."""
    try:
        listed = subprocess.run(
            ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
            cwd=root,
            capture_output=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        files = [
            path
            for path in root.rglob("*")
            if path.is_file()
            and not any(
                part in SKIPPED_DIRS or part.endswith(".egg-info")
                for part in path.relative_to(root).parts
            )
        ]
    else:
        names = [name for name in listed.decode().split("\0") if name]
        files = [root / name for name in names if (root / name).is_file()]
    environments = {path.parent for path in root.glob("*/pyvenv.cfg")}
    return [path for path in files if not environments & set(path.parents)]


def markdown_files(root: Path = ROOT) -> list[Path]:
    """Every Markdown file of the repository."""
    return sorted(path for path in repository_files(root) if path.suffix.lower() == ".md")


def link_targets(text: str) -> list[str]:
    """Targets of the inline, reference-style and HTML links of a Markdown text, outside code."""
    prose = _INLINE_CODE.sub("", _FENCE.sub("", text))
    targets = _INLINE_LINK.findall(prose) + _REFERENCE_LINK.findall(prose)
    return targets + _HTML_LINK.findall(prose)


def relative_target(target: str) -> str | None:
    """The path part of a relative link, or None for URLs, mail addresses and in-page anchors."""
    if _SCHEME.match(target) or target.startswith(("#", "//")):
        return None
    path = unquote(target.split("#", 1)[0].split("?", 1)[0])
    return path or None


def broken_links(path: Path, root: Path = ROOT) -> list[str]:
    """Relative links of one Markdown file that name no file inside the repository."""
    broken = []
    for target in link_targets(path.read_text(encoding="utf-8")):
        relative = relative_target(target)
        if relative is None:
            continue
        base = root if relative.startswith("/") else path.parent
        resolved = (base / relative.lstrip("/")).resolve()
        if not resolved.is_relative_to(root.resolve()) or not resolved.exists():
            broken.append(target)
    return broken


def forbidden_references(path: Path) -> list[str]:
    """Which of the FORBIDDEN references a file contains."""
    data = path.read_bytes()
    return [name for name, pattern in FORBIDDEN.items() if pattern.search(data)]


# --- the repository ------------------------------------------------------------------------------


def test_the_documentation_files_exist_and_the_readme_links_them() -> None:
    readme_targets = set(link_targets((ROOT / "README.md").read_text(encoding="utf-8")))
    for name in ("index", "equations", "guarantees", "deviations", "versioning", "speed"):
        assert (ROOT / "docs" / f"{name}.md").is_file()
    assert {
        "docs/index.md",
        "docs/guarantees.md",
        "docs/versioning.md",
        "docs/speed.md",
    } <= readme_targets


@pytest.mark.parametrize(
    "path", markdown_files(), ids=lambda path: path.relative_to(ROOT).as_posix()
)
def test_every_relative_link_resolves(path: Path) -> None:
    assert broken_links(path) == []


def test_no_file_refers_outside_the_repository() -> None:
    offenders = {
        path.relative_to(ROOT).as_posix(): found
        for path in repository_files()
        if (found := forbidden_references(path))
    }
    assert offenders == {}


def test_license_citation_and_changelog_agree_with_the_package() -> None:
    tomllib = pytest.importorskip("tomllib")
    yaml = pytest.importorskip("yaml")
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    version = project["project"]["version"]
    assert version == shared_env.__version__
    license_text = (ROOT / "LICENSE").read_text()
    assert license_text.startswith("MIT License") and "2026 The shared_env authors" in license_text
    assert project["project"]["license"] == "MIT"  # an SPDX expression, as PEP 639 asks
    assert project["project"]["license-files"] == ["LICENSE"]
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert citation["cff-version"] == "1.2.0"
    assert str(citation["version"]) == version
    assert citation["authors"] == [{"name": "The shared_env authors"}]
    (paper,) = citation["references"]
    assert paper["journal"] == "Robotica" and paper["year"] == 2017
    assert [a["family-names"] for a in paper["authors"]] == ["Ton", "Kan", "Mehta"]
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert "## [Unreleased]" in changelog and f"## [{version}]" in changelog


def test_type_markers_ship_as_package_data() -> None:
    tomllib = pytest.importorskip("tomllib")
    package_data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"
    ]
    for package in ("shared_env", "agents"):
        assert (ROOT / package / "py.typed").is_file()
        assert "py.typed" in package_data[package]


# --- the checks themselves can fail ---------------------------------------------------------------


def test_links_inside_code_are_ignored_and_others_found() -> None:
    text = (
        "See [the bound](docs/guarantees.md#step-4) and ![a figure](fig.png 'title').\n"
        "`[not a link](inline.md)`\n"
        "```\n[not a link](fenced.md)\n```\n"
        "[ref]: other.md\n"
        '<img src="pic.png"> and [web](https://example.org) and [here](#anchor)\n'
    )
    assert link_targets(text) == [
        "docs/guarantees.md#step-4",
        "fig.png",
        "https://example.org",
        "#anchor",
        "other.md",
        "pic.png",
    ]
    assert [relative_target(t) for t in ("https://example.org", "#anchor", "a%20b.md#x")] == [
        None,
        None,
        "a b.md",
    ]


def test_a_broken_or_escaping_link_is_reported(tmp_path: Path) -> None:
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "real.md").write_text("text")
    (tmp_path / "outside.md").write_text("text")
    page = tmp_path / "docs" / "page.md"
    page.write_text("[ok](real.md) [missing](gone.md) [up](../outside.md) [out](../../x.md)\n")
    assert broken_links(page, root=tmp_path) == ["gone.md", "../../x.md"]


def test_a_forbidden_reference_is_reported(tmp_path: Path) -> None:
    clean = tmp_path / "clean.py"
    clean.write_text("from shared_env import model  # see ../shared_env/model\n")
    notes = tmp_path / "notes.md"
    notes.write_text("as in " + "PAPER" + "_NOTES" + ", and .." + "/shared/paper.txt\n")
    assert forbidden_references(clean) == []
    assert forbidden_references(notes) == ["notes file", "sibling shared folder"]


def test_a_virtual_environment_inside_the_checkout_is_not_the_projects(tmp_path):
    (tmp_path / "README.md").write_text("# project\n")
    (tmp_path / "myenv" / "lib").mkdir(parents=True)
    (tmp_path / "myenv" / "pyvenv.cfg").write_text("home = /usr/bin\n")
    (tmp_path / "myenv" / "lib" / "LICENSE.md").write_text("[broken](nowhere.md)\n")
    assert [p.name for p in markdown_files(tmp_path)] == ["README.md"]
