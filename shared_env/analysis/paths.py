"""Checks of the paths a caller names: output folders, file stems and input files.

Each check raises ValueError naming the option and the value, before anything is computed or
written, so that a bad path ends a script with one line instead of a traceback after the work
(or a file written somewhere else than asked).
"""

from __future__ import annotations

import argparse
import os
import re
from collections.abc import Callable, Sequence
from pathlib import Path

#: A file stem: letters, digits, '.', '_' and '-', starting with a letter or digit.
STEM_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
#: Longest accepted file stem (most file systems allow 255 bytes per name).
MAX_STEM_LENGTH = 128
#: Longest name of one folder of an output path (the limit of most file systems).
MAX_NAME_BYTES = 255


def file_stem(value: str, option: str = "name") -> str:
    """``value`` as a bare file name stem; ValueError if it has a separator, '..' or odd characters.

    A stem names a file inside a folder given elsewhere, so it must not lead out of that
    folder: no '/', no '\\', no '..', not hidden (a leading '.').
    """
    if (
        not isinstance(value, str)
        or len(value) > MAX_STEM_LENGTH
        or not STEM_PATTERN.fullmatch(value)
        or ".." in value
    ):
        raise ValueError(
            f"{option}={value!r} is invalid: use letters, digits, '.', '_' and '-' only "
            f"(at most {MAX_STEM_LENGTH}, starting with a letter or digit, no '..' and no path "
            "separators)"
        )
    return value


def output_folder(value: str | Path, option: str = "out") -> Path:
    """``value`` as a folder results can be written to; ValueError if it cannot be one.

    Refused: an empty path, a NUL byte, a name longer than MAX_NAME_BYTES, an existing path that
    is not a folder, a path below an existing file, and a path whose nearest existing folder
    (itself or a parent) this process cannot write into (as ``os.access`` tells: root passes
    it everywhere, a pseudo-filesystem such as /proc still fails when the folder is made).
    """
    text = str(value)
    if not text.strip() or "\0" in text:
        raise ValueError(f"{option}={text!r} is invalid: give a folder path")
    path = Path(text)
    for part in path.parts:
        if len(os.fsencode(part)) > MAX_NAME_BYTES:
            raise ValueError(
                f"{option}={text!r} is invalid: a name in it is longer than {MAX_NAME_BYTES} bytes"
            )
    if path.exists() and not path.is_dir():
        raise ValueError(f"{option}={text!r} is invalid: it exists and is not a folder")
    for folder in (path, *path.parents):
        if folder.exists():
            if not folder.is_dir():
                raise ValueError(f"{option}={text!r} is invalid: {str(folder)!r} is not a folder")
            if not os.access(folder, os.W_OK | os.X_OK):
                raise ValueError(f"{option}={text!r} is invalid: {str(folder)!r} is not writable")
            break
    return path


def input_file(value: str | Path, option: str, suffixes: Sequence[str] = ()) -> Path:
    """``value`` as an existing file (with one of ``suffixes`` if given); ValueError otherwise."""
    text = str(value)
    path = Path(text)
    if "\0" in text or not path.is_file():
        raise ValueError(f"{option}={text!r} is invalid: no such file")
    if suffixes and path.suffix.lower() not in suffixes:
        raise ValueError(f"{option}={text!r} is invalid: expected a {'/'.join(suffixes)} file")
    return path


def argument_type(check: Callable[..., object], option: str, *args: object) -> Callable[[str], str]:
    """An argparse ``type=`` that runs ``check(value, option, *args)`` and keeps the text.

    argparse prints the check's message as one ``error:`` line after the usage.
    """

    def convert(value: str) -> str:
        try:
            check(value, option, *args)
        except ValueError as error:
            raise argparse.ArgumentTypeError(str(error)) from error
        return value

    convert.__name__ = option.lstrip("-").replace("-", "_")
    return convert


def config_text(value: str, option: str = "config") -> str:
    """``value`` as command-line overrides (JSON or a config file) that build a valid config."""
    from shared_env.config import EnvConfig, overrides_from_text

    EnvConfig.from_mapping(overrides_from_text(value))
    return value
