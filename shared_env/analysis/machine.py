"""The machine a measurement ran on, recorded beside its figures.

A speed figure depends on the host as much as on the code: the same kernel's serial step at
N = 1024 took 146 ns per env-step on one host of a machine kind and 189 ns on another, and the
widest vector instructions the compiled kernel may use (AVX2 or AVX-512) differ between such
hosts. So every speed benchmark prints :func:`machine_line` in its header (and ``step_speed.py``
and ``instruction_count.py`` store :func:`describe_machine` in their JSON), and two tables
compare only when they come from the same CPU model.
"""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path
from typing import Any

#: Vector instruction sets, widest first, by the LLVM feature that names each.
VECTOR_ISAS = (("avx512f", "AVX-512"), ("avx2", "AVX2"), ("avx", "AVX"), ("sse4.2", "SSE4.2"))


def cpu_model(cpuinfo: str | None = None) -> str:
    """The CPU's model name: the first ``model name`` line of ``/proc/cpuinfo`` (or of the text
    given), else ``platform.processor()``, else ``"unknown"``."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text(errors="replace")
        except OSError:
            cpuinfo = ""
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "model name" and value.strip():
            return " ".join(value.split())
    return platform.processor() or "unknown"


def widest_vector_isa(features: dict[str, bool]) -> str:
    """The widest vector instruction set among LLVM's host ``features`` (name -> enabled)."""
    for feature, name in VECTOR_ISAS:
        if features.get(feature, False):
            return name
    return "none"


def compiled_features(host: dict[str, bool], overrides: str) -> dict[str, bool]:
    """The CPU features numba compiles for: the host's, with ``NUMBA_CPU_FEATURES``-style
    ``overrides`` (``"+avx2,-avx512f"``) applied."""
    features = dict(host)
    for flag in filter(None, (part.strip() for part in overrides.split(","))):
        features[flag[1:]] = flag[0] == "+"
    return features


def describe_machine() -> dict[str, Any]:
    """The host as a JSON-ready dict: CPU model, the CPU and widest vector instruction set numba
    compiles the kernel for (``NUMBA_CPU_NAME`` and ``NUMBA_CPU_FEATURES`` override the host's),
    usable cores, and the versions of Python, NumPy, numba and gymnasium."""
    import gymnasium  # noqa: PLC0415 - imported when asked, as the others
    import llvmlite.binding as llvm  # noqa: PLC0415
    import numba  # noqa: PLC0415
    import numpy  # noqa: PLC0415

    from shared_env.sim.threads import usable_cores  # noqa: PLC0415 - imports numba

    host = dict(llvm.get_host_cpu_features())
    features = compiled_features(host, os.environ.get("NUMBA_CPU_FEATURES", ""))
    return {
        "cpu_model": cpu_model(),
        "compiled_for": os.environ.get("NUMBA_CPU_NAME") or llvm.get_host_cpu_name(),
        "vector_isa": widest_vector_isa(features),
        "usable_cores": usable_cores(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "numba": numba.__version__,
        "gymnasium": gymnasium.__version__,
        "platform": sys.platform,
    }


def machine_line(machine: dict[str, Any] | None = None) -> str:
    """One header line of :func:`describe_machine`, e.g. ``AMD EPYC (znver3, AVX2), 2 usable
    cores, numpy 2.4.6, numba 0.68.1``."""
    m = describe_machine() if machine is None else machine
    return (
        f"{m['cpu_model']} ({m['compiled_for']}, {m['vector_isa']}), "
        f"{m['usable_cores']} usable cores, numpy {m['numpy']}, numba {m['numba']}"
    )
