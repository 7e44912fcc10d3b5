"""The machine description that the speed benchmarks print and store beside their figures."""

from __future__ import annotations

import json

from shared_env.analysis.machine import (
    compiled_features,
    cpu_model,
    describe_machine,
    machine_line,
    widest_vector_isa,
)

CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
model name\t: AMD EPYC 7B13  64-Core Processor
flags\t\t: fpu avx2

processor\t: 1
model name\t: something else
"""


def test_cpu_model_reads_the_first_model_name_line():
    assert cpu_model(CPUINFO) == "AMD EPYC 7B13 64-Core Processor"


def test_cpu_model_without_a_model_name_line_falls_back():
    assert cpu_model("processor\t: 0\nmodel name\t:   \n") != ""


def test_widest_vector_isa_prefers_the_widest_enabled_set():
    assert widest_vector_isa({"avx512f": True, "avx2": True}) == "AVX-512"
    assert widest_vector_isa({"avx512f": False, "avx2": True, "avx": True}) == "AVX2"
    assert widest_vector_isa({"sse4.2": True}) == "SSE4.2"
    assert widest_vector_isa({}) == "none"


def test_compiled_features_apply_numba_cpu_features_overrides():
    host = {"avx512f": True, "avx2": True}
    assert compiled_features(host, "") == host
    assert compiled_features(host, "-avx512f, +fma") == {
        "avx512f": False,
        "avx2": True,
        "fma": True,
    }
    assert widest_vector_isa(compiled_features(host, "-avx512f")) == "AVX2"


def test_describe_machine_is_json_ready_and_names_the_compile_target(monkeypatch):
    machine = describe_machine()
    assert json.loads(json.dumps(machine)) == machine
    assert machine["usable_cores"] >= 1 and machine["vector_isa"] in {
        "AVX-512",
        "AVX2",
        "AVX",
        "SSE4.2",
        "none",
    }
    monkeypatch.setenv("NUMBA_CPU_NAME", "generic")
    assert describe_machine()["compiled_for"] == "generic"


def test_machine_line_holds_model_target_isa_and_cores():
    machine = {
        "cpu_model": "AMD EPYC",
        "compiled_for": "znver3",
        "vector_isa": "AVX2",
        "usable_cores": 2,
        "numpy": "2.4.6",
        "numba": "0.68.1",
    }
    assert (
        machine_line(machine)
        == "AMD EPYC (znver3, AVX2), 2 usable cores, numpy 2.4.6, numba 0.68.1"
    )
