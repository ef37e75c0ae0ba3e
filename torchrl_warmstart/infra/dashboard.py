"""The CSV dashboard: one wide file per run, with a header, that survives a resume.

:class:`DashboardCSVLogger` is the ``logger=csv`` backend (a TorchRL
:class:`~torchrl.record.loggers.Logger`). It writes ``<log_dir>/<exp_name>/dashboard.csv``:
a ``step`` column, then one column per scalar (``train/reward``, ``eval/...``, ``time/...``)
in the order they first appeared, one row per step, empty cells where a scalar was not
logged at that step. Open it in any spreadsheet or ``pandas.read_csv``.

Resuming: the first time a scalar is logged in a process at step ``s``, the values an
earlier process logged for it at ``s`` or later are dropped (a resumed run re-logs the
steps after its last checkpoint; a restarted one starts again at 0), so each step is
there once. Every :meth:`~DashboardCSVLogger.log_metrics` call rewrites the file
atomically, so a crash never leaves a torn file.

:func:`read_dashboard` reads one scalar's ``(step, value)`` series from a run's
``logs`` folder, from this file or from the older layout (``scalars/<name>.csv``, one
header-less ``step,value`` file per scalar).

Examples:
    >>> import tempfile, pathlib
    >>> d = tempfile.mkdtemp()
    >>> lg = DashboardCSVLogger("demo", log_dir=d)
    >>> _ = lg.log_metrics({"train/loss": 1.5, "train/reward": -2.0}, step=0)
    >>> lg.log_scalar("train/loss", 1.25, step=100)
    >>> print((pathlib.Path(d) / "demo" / "dashboard.csv").read_text().strip())
    step,train/loss,train/reward
    0,1.5,-2.0
    100,1.25,
"""
from __future__ import annotations

import csv
import io
import math
import os
import shutil
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from torchrl.record.loggers import Logger

from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger

__all__ = ["DASHBOARD_FILE", "DashboardCSVLogger", "read_dashboard", "dashboard_names"]

log = get_logger(__name__)

#: the file name of a run's dashboard, in ``<log_dir>/<exp_name>/``
DASHBOARD_FILE = "dashboard.csv"


def _step_key(value: str) -> float:
    try:
        return float(value)
    except ValueError:
        return math.inf


class DashboardCSVLogger(Logger):
    """One wide ``dashboard.csv`` per run (header: ``step`` and every scalar's name).

    Args:
        exp_name: the run's name (a folder under ``log_dir``).
        log_dir: the run's ``logs`` folder.
        fresh: start from an empty dashboard (a run started over with ``overwrite=true``).
    """

    def __init__(self, exp_name: str, log_dir: str | os.PathLike | None = None,
                 fresh: bool = False) -> None:
        self._dir = Path(log_dir or ".") / exp_name
        if fresh:
            (self._dir / DASHBOARD_FILE).unlink(missing_ok=True)
            shutil.rmtree(self._dir / "scalars", ignore_errors=True)  # the older layout
        self._columns: list[str] = []
        self._rows: dict[float, dict[str, str]] = {}
        self._seen: set[str] = set()
        self._load()
        super().__init__(exp_name=exp_name, log_dir=str(log_dir or "."))

    @property
    def path(self) -> Path:
        """The dashboard file."""
        return self._dir / DASHBOARD_FILE

    def _load(self) -> None:
        if not self.path.is_file():
            return
        with self.path.open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if not header or header[0] != "step":
                log.warning("%s has no 'step' header; starting a new dashboard", self.path)
                return
            self._columns = list(header[1:])
            for line in reader:
                if not line or len(line) > len(header):
                    continue
                step = _step_key(line[0])
                if not math.isfinite(step):
                    continue
                self._rows[step] = {k: v for k, v in zip(self._columns, line[1:]) if v != ""}

    # ------------------------------------------------------------------ Logger API
    def _create_experiment(self) -> Path:
        self._dir.mkdir(parents=True, exist_ok=True)
        return self._dir

    def _set(self, name: str, value: float, step: float) -> None:
        if name not in self._seen:  # first value in this process: drop the later ones
            self._seen.add(name)
            for s, row in self._rows.items():
                if s >= step:
                    row.pop(name, None)
        if name not in self._columns:
            self._columns.append(name)
        self._rows.setdefault(step, {})[name] = repr(float(value))

    def log_metrics(self, metrics: Mapping[str, Any], step: int | None = None, *,
                    keys_sep: str = "/") -> dict[str, Any]:
        """Logs several scalars at one step and rewrites the file once (TorchRL's
        ``Logger.log_metrics``; nested TensorDict keys are joined with ``keys_sep``)."""
        if hasattr(metrics, "flatten_keys"):
            metrics = metrics.flatten_keys(keys_sep).to_dict()
        s = float(step or 0)
        out = {}
        for k, v in metrics.items():
            out[str(k)] = float(v.item() if hasattr(v, "item") else v)
            self._set(str(k), out[str(k)], s)
        self._write()
        return out

    def log_scalar(self, name: str, value: float, step: int | None = None) -> None:
        self.log_metrics({name: value}, step)

    def log_video(self, name: str, video: Any, step: int | None = None, **kwargs: Any) -> None:
        log.debug("csv dashboard: video %s not stored", name)

    def log_hparams(self, cfg: Any) -> None:
        pass

    def log_histogram(self, name: str, data: Sequence, **kwargs: Any) -> None:
        pass

    def __repr__(self) -> str:
        return f"DashboardCSVLogger(path={str(self.path)!r})"

    # ------------------------------------------------------------------ file
    def _write(self) -> None:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["step", *self._columns])
        for step in sorted(self._rows):
            row = self._rows[step]
            if not row:
                continue
            w.writerow([f"{step:g}", *(row.get(c, "") for c in self._columns)])
        text = buf.getvalue()
        atomic_write(self.path, lambda p: p.write_text(text, encoding="utf-8"))


def _legacy_series(path: Path) -> list[tuple[float, float]]:
    out = []
    for line in path.read_text(encoding="utf-8").splitlines():
        parts = line.strip().split(",")
        if len(parts) != 2:
            continue
        try:
            out.append((float(parts[0]), float(parts[1])))
        except ValueError:
            continue
    return out


def read_dashboard(logs_dir: str | os.PathLike, name: str) -> np.ndarray:
    """``(n, 2)`` float64 ``step, value`` of scalar ``name`` under a run's ``logs`` folder.

    Reads every ``*/dashboard.csv`` (and, for runs made before it, ``*/scalars/<name>.csv``);
    a step logged twice keeps its last value. Missing: an empty ``(0, 2)`` array.

    Examples:
        >>> import tempfile
        >>> d = tempfile.mkdtemp()
        >>> _ = DashboardCSVLogger("r", log_dir=d).log_metrics({"time/total_s": 12.0}, step=0)
        >>> read_dashboard(d, "time/total_s").tolist()
        [[0.0, 12.0]]
    """
    logs = Path(logs_dir)
    pairs: list[tuple[float, float]] = []
    for f in sorted(logs.glob(f"*/{DASHBOARD_FILE}")):
        with f.open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None) or []
            if name not in header:
                continue
            i = header.index(name)
            for line in reader:
                if len(line) > i and line[i] != "":
                    try:
                        pairs.append((float(line[0]), float(line[i])))
                    except ValueError:
                        continue
    for f in sorted(logs.glob(f"*/scalars/{name}.csv")):
        pairs.extend(_legacy_series(f))
    if not pairs:
        return np.zeros((0, 2))
    data = np.asarray(pairs, dtype=np.float64)
    _, last = np.unique(data[::-1, 0], return_index=True)  # the last value of each step
    return data[::-1][last]


def dashboard_names(logs_dir: str | os.PathLike, prefix: str = "") -> list[str]:
    """The scalar names under a run's ``logs`` folder (both layouts) starting with ``prefix``."""
    logs = Path(logs_dir)
    names: list[str] = []
    for f in sorted(logs.glob(f"*/{DASHBOARD_FILE}")):
        with f.open(newline="", encoding="utf-8") as fh:
            names.extend((next(csv.reader(fh), None) or [])[1:])
    for f in sorted(logs.glob("*/scalars/**/*.csv")):
        parts = f.relative_to(logs).with_suffix("").parts  # (exp, "scalars", *name)
        names.append("/".join(parts[2:]))
    return [n for n in dict.fromkeys(names) if n.startswith(prefix)]
