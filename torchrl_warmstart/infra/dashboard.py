"""The CSV dashboard: one wide file per run, with a header, that survives a resume.

:class:`DashboardCSVLogger` is the ``logger=csv`` backend (a TorchRL
:class:`~torchrl.record.loggers.Logger`). It writes ``<log_dir>/<exp_name>/dashboard.csv``:
first one column per step axis, then one column per scalar (``train/reward``, ``eval/...``,
``time/...``) in the order they first appeared, one row per (axis, step), empty cells where
a scalar was not logged at that step. Each phase of a run counts its own steps: ``train``
logs behaviour cloning against ``bc_epoch`` and fine-tuning, the final evaluation and the
``time/*`` totals against ``frames`` (:data:`STEP_AXES`), so an epoch is never mistaken for a
frame. A row fills the cell of its own axis only. Open it in any spreadsheet or
``pandas.read_csv`` (``df[df.frames.notna()]``: the fine-tuning rows).

Resuming: the first time a scalar is logged in a process at step ``s`` of an axis, the
values an earlier process logged for it at ``s`` or later on that axis are dropped (a
resumed run re-logs the steps after its last checkpoint; a restarted one starts again at
0), so each step is there once. Every :meth:`~DashboardCSVLogger.log_metrics` call
rewrites the file atomically, so a crash never leaves a torn file.

:func:`read_dashboard` reads one scalar's ``(step, value)`` series (the step on the
scalar's own axis) from a run's ``logs`` folder, from this file or from the older layouts
(one ``step`` column; ``scalars/<name>.csv``, one header-less ``step,value`` file per scalar).

Examples:
    >>> import tempfile, pathlib
    >>> d = tempfile.mkdtemp()
    >>> lg = DashboardCSVLogger("demo", log_dir=d)
    >>> _ = lg.log_metrics({"train/bc_loss": 1.5}, step=0, axis="bc_epoch")
    >>> _ = lg.log_metrics({"train/bc_loss": 1.25}, step=1, axis="bc_epoch")
    >>> lg.log_scalar("train/reward", -2.0, step=100, axis="frames")
    >>> print((pathlib.Path(d) / "demo" / "dashboard.csv").read_text().strip())
    bc_epoch,frames,train/bc_loss,train/reward
    0,,1.5,
    1,,1.25,
    ,100,,-2.0
    >>> read_dashboard(d, "train/reward").tolist(), dashboard_axis(d, "train/bc_loss")
    ([[100.0, -2.0]], 'bc_epoch')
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

__all__ = ["DASHBOARD_FILE", "STEP_AXES", "DashboardCSVLogger", "read_dashboard",
           "dashboard_names", "dashboard_axis", "flat_hparams"]

log = get_logger(__name__)

#: the file name of a run's dashboard, in ``<log_dir>/<exp_name>/``
DASHBOARD_FILE = "dashboard.csv"
#: the step axes a dashboard knows, in column order: a plain ``step``, behaviour-cloning
#: epochs, fine-tuning frames (collected env steps)
STEP_AXES = ("step", "bc_epoch", "frames")


def _step_key(value: str) -> float:
    try:
        return float(value)
    except ValueError:
        return math.inf


def _axes_of(header: Sequence[str]) -> list[str]:
    """The leading step-axis columns of a dashboard header."""
    axes = []
    for h in header:
        if h not in STEP_AXES:
            break
        axes.append(h)
    return axes


class DashboardCSVLogger(Logger):
    """One wide ``dashboard.csv`` per run (header: its step axes and every scalar's name).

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
        self._axes: list[str] = []
        self._columns: list[str] = []
        self._rows: dict[tuple[str, float], dict[str, str]] = {}
        self._seen: set[tuple[str, str]] = set()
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
            header = next(reader, None) or []
            axes = _axes_of(header)
            if not axes:
                log.warning("%s has no step-axis header (%s); starting a new dashboard",
                            self.path, "/".join(STEP_AXES))
                return
            self._axes, self._columns = axes, list(header[len(axes):])
            for line in reader:
                if not line or len(line) > len(header):
                    continue
                axis = next((a for a, v in zip(axes, line) if v != ""), None)
                step = _step_key(line[axes.index(axis)]) if axis else math.inf
                if not math.isfinite(step):
                    continue
                self._rows[(axis, step)] = {k: v for k, v in zip(self._columns, line[len(axes):])
                                            if v != ""}

    # ------------------------------------------------------------------ Logger API
    def _create_experiment(self) -> Path:
        self._dir.mkdir(parents=True, exist_ok=True)
        return self._dir

    def _set(self, name: str, value: float, step: float, axis: str) -> None:
        if (axis, name) not in self._seen:  # first value in this process: drop the later ones
            self._seen.add((axis, name))
            for (a, s), row in self._rows.items():
                if a == axis and s >= step:
                    row.pop(name, None)
        if name not in self._columns:
            self._columns.append(name)
        if axis not in self._axes:
            self._axes = [a for a in STEP_AXES if a in (*self._axes, axis)]
        self._rows.setdefault((axis, step), {})[name] = repr(float(value))

    def log_metrics(self, metrics: Mapping[str, Any], step: int | None = None, *,
                    keys_sep: str = "/", axis: str = "step") -> dict[str, Any]:
        """Logs several scalars at one step of ``axis`` and rewrites the file once (TorchRL's
        ``Logger.log_metrics``; nested TensorDict keys are joined with ``keys_sep``).

        Raises:
            ValueError: ``axis`` is not one of :data:`STEP_AXES`.
        """
        if axis not in STEP_AXES:
            raise ValueError(f"step axis {axis!r}; choose one of {STEP_AXES}")
        if hasattr(metrics, "flatten_keys"):
            metrics = metrics.flatten_keys(keys_sep).to_dict()
        s = float(step or 0)
        out = {}
        for k, v in metrics.items():
            out[str(k)] = float(v.item() if hasattr(v, "item") else v)
            self._set(str(k), out[str(k)], s, axis)
        self._write()
        return out

    def log_scalar(self, name: str, value: float, step: int | None = None,
                   axis: str = "step") -> None:
        self.log_metrics({name: value}, step, axis=axis)

    def log_video(self, name: str, video: Any, step: int | None = None, **kwargs: Any) -> None:
        log.debug("csv dashboard: video %s not stored", name)

    def log_hparams(self, cfg: Any) -> None:
        """Writes the flattened config as ``hparams.json`` beside the dashboard."""
        import json


        text = json.dumps(flat_hparams(cfg), indent=1, sort_keys=True) + "\n"
        self._dir.mkdir(parents=True, exist_ok=True)
        atomic_write(self._dir / "hparams.json", lambda p: p.write_text(text, encoding="utf-8"))

    def log_histogram(self, name: str, data: Sequence, **kwargs: Any) -> None:
        pass

    def __repr__(self) -> str:
        return f"DashboardCSVLogger(path={str(self.path)!r})"

    # ------------------------------------------------------------------ file
    def _write(self) -> None:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow([*self._axes, *self._columns])
        for axis, step in sorted(self._rows, key=lambda k: (self._axes.index(k[0]), k[1])):
            row = self._rows[(axis, step)]
            if not row:
                continue
            w.writerow([f"{step:g}" if a == axis else "" for a in self._axes]
                       + [row.get(c, "") for c in self._columns])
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
            axes = _axes_of(header)
            if name not in header[len(axes):]:
                continue
            i = header.index(name)
            for line in reader:
                if len(line) > i and line[i] != "":
                    step = next((v for v in line[:len(axes)] if v != ""), None)
                    try:
                        pairs.append((float(step), float(line[i])))
                    except (TypeError, ValueError):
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
            header = next(csv.reader(fh), None) or []
            names.extend(header[len(_axes_of(header)):])
    for f in sorted(logs.glob("*/scalars/**/*.csv")):
        parts = f.relative_to(logs).with_suffix("").parts  # (exp, "scalars", *name)
        names.append("/".join(parts[2:]))
    return [n for n in dict.fromkeys(names) if n.startswith(prefix)]


def dashboard_axis(logs_dir: str | os.PathLike, name: str) -> str | None:
    """The step axis scalar ``name`` was logged against (``"bc_epoch"``, ``"frames"``,
    ``"step"``; ``None``: not logged), from its first row in a run's ``logs`` folder."""
    for f in sorted(Path(logs_dir).glob(f"*/{DASHBOARD_FILE}")):
        with f.open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None) or []
            axes = _axes_of(header)
            if name not in header[len(axes):]:
                continue
            i = header.index(name)
            for line in reader:
                if len(line) > i and line[i] != "":
                    return next((a for a, v in zip(axes, line) if v != ""), None)
    return "step" if list(Path(logs_dir).glob(f"*/scalars/{name}.csv")) else None


def flat_hparams(cfg: Any, prefix: str = "") -> dict[str, Any]:
    """A nested config as ``{"a/b": value}`` with plain values (lists and ``None`` as text),
    what TensorBoard's HParams accept.

    Examples:
        >>> flat_hparams({"loss": {"gamma": 0.9, "dagger": True}, "eval": {"caps": [100]},
        ...               "data": {"dir": None}})
        {'loss/gamma': 0.9, 'loss/dagger': True, 'eval/caps': '[100]', 'data/dir': 'None'}
    """
    if hasattr(cfg, "items") and not isinstance(cfg, Mapping):  # a DictConfig
        from omegaconf import OmegaConf

        cfg = OmegaConf.to_container(cfg, resolve=True)
    out: dict[str, Any] = {}
    for k, v in (cfg or {}).items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flat_hparams(v, f"{key}/"))
        elif isinstance(v, (bool, int, float, str)):
            out[key] = v
        else:
            out[key] = str(v)
    return out
