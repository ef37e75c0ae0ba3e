"""What every result records: config hash, package versions, seed, machine."""
from __future__ import annotations

import hashlib
import json
import os
import platform
import socket
import sys
from datetime import datetime, timezone
from importlib import metadata
from typing import Any, Mapping

__all__ = ["package_versions", "config_hash", "run_metadata", "cpu_signature"]

_PACKAGES = ("torchrl_warmstart", "torch", "torchrl", "tensordict", "numpy", "scipy", "numba",
             "hydra-core", "omegaconf", "wandb", "nlopt")


def package_versions() -> dict[str, str]:
    """Installed versions of the packages that shape a result (``"absent"`` if missing)."""
    out = {"python": sys.version.split()[0]}
    for p in _PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = "absent"
    return out


def config_hash(cfg: Mapping[str, Any]) -> str:
    """A short stable hash of a (resolved, JSON-able) config.

    Examples:
        >>> config_hash({"a": 1}) == config_hash({"a": 1})
        True
    """
    blob = json.dumps(cfg, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:12]


def cpu_signature() -> dict[str, Any]:
    """The CPU model and the vector instruction sets that change floating-point results.

    Closed-loop counts (evaluations, laps) are bit-for-bit reproducible on one machine, but
    compiled kernels (numba, BLAS) round differently on CPUs with other instruction sets,
    and a closed loop of thousands of steps amplifies one ulp into a different count: a
    result compares exactly only with one from the same signature. ``numpy_simd`` is the
    dispatch numpy used (pinned at X86_V3 on x86-64 by :mod:`~torchrl_warmstart.infra.simd`,
    so AVX-512 and AVX2 machines give the same counts).

    Examples:
        >>> sorted(cpu_signature())
        ['cpu_features', 'cpu_model', 'numpy_simd']
    """
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as feats
    except ImportError:  # pragma: no cover - older numpy
        feats = {}
    from torchrl_warmstart.infra.simd import numpy_simd

    wanted = ("AVX2", "FMA3", "AVX512F", "AVX512_SKX")
    return {"cpu_model": model, "cpu_features": [f for f in wanted if feats.get(f)],
            "numpy_simd": numpy_simd()["dispatch"]}


def run_metadata(cfg: Mapping[str, Any], seed: int | None = None) -> dict[str, Any]:
    """Config hash, versions, seed, machine and time, for a results file."""
    return {
        "config_hash": config_hash(cfg),
        "seed": seed,
        "versions": package_versions(),
        "machine": {"hostname": socket.gethostname(), "platform": platform.platform(),
                    "processor": platform.processor() or platform.machine(),
                    "cpu_count": os.cpu_count(), **cpu_signature()},
        "time_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
