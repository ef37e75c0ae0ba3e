"""Experiment loggers: CSV (default, needs nothing), TensorBoard, wandb (offline by default).

The CSV dashboard is a :class:`ResumableCSVLogger`: a resumed run re-logs the steps after
its last resume point, and those rows of the interrupted process are dropped instead of
duplicated (each scalar file holds every step once, in order).
"""
from __future__ import annotations

import importlib.util
import os
import shutil
from pathlib import Path
from typing import Any, Mapping

from torchrl.record.loggers import Logger
from torchrl.record.loggers.csv import CSVExperiment, CSVLogger

from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger

__all__ = ["LOGGER_BACKENDS", "ResumableCSVLogger", "make_logger", "log_metrics"]

LOGGER_BACKENDS = ("csv", "tensorboard", "wandb", "none")
log = get_logger(__name__)


class _ResumableCSVExperiment(CSVExperiment):
    """A :class:`~torchrl.record.loggers.csv.CSVExperiment` that, on the first value of a
    scalar in this process, drops the rows an earlier process wrote at that step or later."""

    def __init__(self, log_dir: str, **kwargs: Any) -> None:
        super().__init__(log_dir, **kwargs)
        self._truncated: set[str] = set()

    def add_scalar(self, name: str, value: float, global_step: int | None = None):
        if name not in self._truncated:
            self._truncated.add(name)
            if global_step is not None:
                _drop_rows_from(Path(self.log_dir, "scalars", f"{name}.csv"), global_step)
        return super().add_scalar(name, value, global_step)


def _drop_rows_from(path: Path, step: int) -> None:
    """Rewrites ``path`` (``step,value`` rows) without the rows at ``step`` or later."""
    if not path.is_file():
        return
    lines = path.read_text().splitlines()
    keep = []
    for line in lines:
        head = line.split(",", 1)[0]
        try:
            if float(head) >= step:
                continue
        except ValueError:  # not a data row: keep it
            pass
        keep.append(line)
    if len(keep) != len(lines):
        atomic_write(path, lambda p: p.write_text("".join(f"{k}\n" for k in keep)))
        log.debug("%s: dropped %d row(s) at step >= %s (resumed run)", path,
                  len(lines) - len(keep), step)


class ResumableCSVLogger(CSVLogger):
    """TorchRL's :class:`~torchrl.record.loggers.CSVLogger` for runs that resume.

    Each scalar is a file ``<log_dir>/<exp_name>/scalars/<name>.csv`` of ``step,value``
    rows. The first time a scalar is logged in a process at step ``s``, the rows an earlier
    process wrote at ``s`` or later are removed: a resumed run (which re-logs the steps
    after its last resume point) or a restarted one (``overwrite=true``, from step 0)
    leaves every step once. Pass ``fresh=True`` to start from empty files.

    Examples:
        >>> import tempfile, pathlib
        >>> d = tempfile.mkdtemp()
        >>> for steps in ([0, 1, 2, 3], [2, 3, 4]):  # the second process resumed at step 2
        ...     lg = ResumableCSVLogger("demo", log_dir=d)
        ...     for s in steps:
        ...         lg.log_scalar("train/x", float(s), step=s)
        >>> rows = (pathlib.Path(d) / "demo/scalars/train/x.csv").read_text().split()
        >>> [r.split(",")[0] for r in rows]
        ['0', '1', '2', '3', '4']
    """

    def __init__(self, exp_name: str, log_dir: str | None = None, fresh: bool = False,
                 **kwargs: Any) -> None:
        if fresh and log_dir is not None:
            shutil.rmtree(Path(log_dir, exp_name, "scalars"), ignore_errors=True)
        super().__init__(exp_name, log_dir=log_dir, **kwargs)

    def _create_experiment(self) -> CSVExperiment:
        return _ResumableCSVExperiment(str(os.path.join(self.log_dir, self.exp_name)),
                                       video_format=self.video_format,
                                       video_fps=self.video_fps)


def make_logger(logger_cfg: Mapping[str, Any], log_dir: str | os.PathLike, exp_name: str,
                config: Mapping[str, Any] | None = None, fresh: bool = False) -> Logger | None:
    """A TorchRL logger from the ``logger`` config group.

    ``logger.backend``: ``csv`` | ``tensorboard`` | ``wandb`` | ``none``; ``logger.mode`` for
    wandb: ``offline`` (default; sync later with ``wandb sync``) or ``online``. The CSV
    backend is a :class:`ResumableCSVLogger` (no duplicated rows after a resume);
    ``fresh=True`` (a run started over with ``overwrite=true``) empties its files first.

    Examples:
        >>> import tempfile
        >>> lg = make_logger({"backend": "csv"}, tempfile.mkdtemp(), "demo")
        >>> lg.log_scalar("train/x", 1.0, step=0)
    """
    backend = str(logger_cfg.get("backend", "csv")).lower()
    if backend not in LOGGER_BACKENDS:
        raise ValueError(f"logger.backend={backend!r}; choose one of {LOGGER_BACKENDS}")
    if backend == "none":
        return None
    from torchrl.record.loggers import get_logger as trl_get_logger

    log_dir = str(log_dir)
    if backend == "tensorboard" and importlib.util.find_spec("tensorboard") is None:
        raise ImportError("logger.backend=tensorboard needs `pip install tensorboard` "
                          "(or use logger=csv)")
    if backend == "wandb":
        if importlib.util.find_spec("wandb") is None:
            raise ImportError("logger.backend=wandb needs `pip install wandb` (or use logger=csv)")
        mode = str(logger_cfg.get("mode", "offline"))
        os.environ.setdefault("WANDB_MODE", mode)
        return trl_get_logger("wandb", logger_name=log_dir, experiment_name=exp_name,
                              wandb_kwargs={"mode": mode, "project": logger_cfg.get("project", "torchrl_warmstart"),
                                            "config": dict(config or {}), "dir": log_dir})
    if backend == "csv":
        return ResumableCSVLogger(exp_name, log_dir=log_dir, fresh=fresh)
    return trl_get_logger(backend, logger_name=log_dir, experiment_name=exp_name)


def log_metrics(logger: Logger | None, metrics: Mapping[str, float], step: int) -> None:
    """Logs scalar metrics (``train/...``, ``eval/...``, ``time/...``) if a logger is set."""
    if logger is None:
        return
    for k, v in metrics.items():
        logger.log_scalar(k, float(v), step=step)
