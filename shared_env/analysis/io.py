"""Result files a person can open, written atomically (never half-written after an interrupt).

A command that writes several files into one folder also keeps them from two runs apart:
:func:`remove_outputs` deletes what an earlier run of it left there before the run writes its
configuration, and :func:`deferred_interrupts` holds Ctrl-C and SIGTERM while a set of files
that belong together (a table and its settings, a search's worst case and its record) is
written.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import signal
import tempfile
import threading
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.chmod(tmp, 0o666 & ~umask)
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Text version of :func:`atomic_write_bytes` (UTF-8)."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def write_json(path: str | Path, data: Any) -> Path:
    """Pretty JSON, atomically."""
    return atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True, default=str) + "\n")


def write_csv(path: str | Path, rows: Iterable[Mapping[str, Any]]) -> Path:
    """Rows of dicts as CSV (columns from the first row), atomically."""
    rows = list(rows)
    buffer = io.StringIO()
    if rows:
        writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    return atomic_write_text(path, buffer.getvalue())


def remove_outputs(folder: str | Path, patterns: Iterable[str]) -> list[Path]:
    """Delete the files of ``folder`` that match ``patterns`` (glob patterns of what a command
    writes there, such as ``"episode0_*"``), and the hidden temporary files their atomic writes
    leave when a process is killed (``.name.*``); folders and other files are left alone.
    Returns what was deleted."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    removed: list[Path] = []
    for pattern in patterns:
        for path in [*folder.glob(pattern), *folder.glob(f".{pattern}.*")]:
            if path.is_file() or path.is_symlink():
                path.unlink(missing_ok=True)
                removed.append(path)
    return removed


@contextlib.contextmanager
def deferred_interrupts() -> Iterator[None]:
    """Hold SIGINT (Ctrl-C) and SIGTERM until the block has run, then act on them as usual, so
    that files written together in the block are all written or none (SIGKILL cannot be held).
    Outside the main thread, where Python cannot set signal handlers, the block runs as is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []

    def hold(signum: int, frame: Any) -> None:
        received.append(signum)

    previous = {sig: signal.signal(sig, hold) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for sig in dict.fromkeys(received):
            signal.raise_signal(sig)
