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

__all__ = ["package_versions", "config_hash", "run_metadata"]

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


def run_metadata(cfg: Mapping[str, Any], seed: int | None = None) -> dict[str, Any]:
    """Config hash, versions, seed, machine and time, for a results file."""
    return {
        "config_hash": config_hash(cfg),
        "seed": seed,
        "versions": package_versions(),
        "machine": {"hostname": socket.gethostname(), "platform": platform.platform(),
                    "processor": platform.processor() or platform.machine(),
                    "cpu_count": os.cpu_count()},
        "time_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
