"""Infrastructure every layer may use: executors, locking, loggers, atomic io, run info, errors.

- :mod:`~torchrl_warmstart.infra.errors`: :class:`ConfigError`;
- :mod:`~torchrl_warmstart.infra.logging`: the package logger;
- :mod:`~torchrl_warmstart.infra.io`: atomic writes, the free-space check;
- :mod:`~torchrl_warmstart.infra.locking`: directory and run-directory locks;
- :mod:`~torchrl_warmstart.infra.executors`: local, Ray and submitit task executors;
- :mod:`~torchrl_warmstart.infra.loggers`: metric loggers (CSV, TensorBoard, W&B);
- :mod:`~torchrl_warmstart.infra.run_info`: run metadata and config hashes;
- :mod:`~torchrl_warmstart.infra.config_files`: where ``conf/`` is, loading one config group;
- :mod:`~torchrl_warmstart.infra.config_schema`: the structured configs (generic groups);
- :mod:`~torchrl_warmstart.infra.config_checks`: the value checks run before any work.
"""
from __future__ import annotations

from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.infra.io import atomic_write, atomic_write_bytes
from torchrl_warmstart.infra.logging import get_logger

__all__ = ["ConfigError", "atomic_write", "atomic_write_bytes", "get_logger"]
