"""numpy's vector dispatch is pinned at X86_V3 when the package is imported first, so an
AVX-512 machine gives the counts of an AVX2 machine (infra.simd)."""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
X86 = platform.machine().lower() in ("x86_64", "amd64")
PROBE = ("import json, os, sys\n{first}\n"
         "from torchrl_warmstart.infra.simd import numpy_simd\n"
         "from numpy._core._multiarray_umath import __cpu_features__ as f\n"
         "print(json.dumps({{**numpy_simd(), 'env': os.environ.get('NPY_DISABLE_CPU_FEATURES'),"
         " 'avx512': bool(f.get('AVX512F'))}}))\n")


def _probe(first: str, **env: str) -> dict:
    e = {k: v for k, v in os.environ.items()
         if k not in ("NPY_DISABLE_CPU_FEATURES", "TORCHRL_WARMSTART_NATIVE_SIMD")}
    e.update(PYTHONPATH=str(REPO), **env)
    out = subprocess.run([sys.executable, "-c", PROBE.format(first=first)], env=e,
                         capture_output=True, text=True, timeout=120, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not X86, reason="the pin is for x86-64 (other CPUs: numpy's own dispatch)")
def test_importing_the_package_first_pins_numpy_below_avx512():
    got = _probe("import torchrl_warmstart")
    assert got["pinned"] and got["reason"] == "X86_V3", got
    assert "X86_V4" in got["env"] and "AVX512_ICL" in got["env"]  # inherited by workers
    assert not {"X86_V4", "AVX512_ICL", "AVX512_SPR"} & set(got["dispatch"])


@pytest.mark.skipif(not X86, reason="the pin is for x86-64 (other CPUs: numpy's own dispatch)")
def test_native_dispatch_on_request_and_when_numpy_came_first():
    native = _probe("import torchrl_warmstart", TORCHRL_WARMSTART_NATIVE_SIMD="1")
    late = _probe("import numpy, torchrl_warmstart")
    for got in (native, late):
        assert got["env"] is None, got  # not set for the workers either
        # native: numpy uses AVX-512 where the machine has it
        assert got["pinned"] == (not got["avx512"]), got
        assert ("X86_V4" in got["dispatch"]) == got["avx512"], got
    assert "NATIVE_SIMD" in native["reason"] and "before torchrl_warmstart" in late["reason"]


def test_results_record_the_dispatch_they_ran_with():
    from torchrl_warmstart.infra.run_info import run_metadata

    sig = run_metadata({}, seed=0)["machine"]
    assert isinstance(sig["numpy_simd"], list)
    if X86:  # this test process imported the package first (tests/conftest.py)
        assert "X86_V4" not in sig["numpy_simd"]
