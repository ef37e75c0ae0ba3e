"""Experiment loggers: CSV (default, needs nothing), TensorBoard, wandb (offline by default).

One set of calls for every backend (``logger=csv|tensorboard|wandb|none``; a ``None``
logger is a no-op): :func:`make_logger`, :func:`log_hparams` (the run's config),
:func:`log_metrics` (scalars at a step of a step axis: ``bc_epoch`` for behaviour cloning,
``frames`` for fine-tuning, the final evaluation and the ``time/*`` totals),
:func:`log_summary` (the verdict's ``summary.md`` and ``overview.png``) and
:func:`close_logger` (wandb: the run is finished, so ``wandb-summary.json`` is written and
``wandb sync`` can upload it). In wandb each axis is a step metric of its own
(``define_metric``), in TensorBoard each scalar's step is its axis' step; wandb runs of one
experiment share a group (``logger.group``, default the ``exp_name``: a multirun's jobs)
and have their ablation as ``job_type``.

The CSV dashboard is a :class:`~torchrl_warmstart.infra.dashboard.DashboardCSVLogger`: one wide
``dashboard.csv`` per run with a header; a resumed run re-logs the steps after its last
resume point, and those values of the interrupted process are dropped instead of
duplicated. :class:`ResumableCSVLogger` (one header-less file per scalar) is the older
layout, kept for code that asks for it.
"""
from __future__ import annotations

import importlib.util
import os
import shutil
from pathlib import Path
from typing import Any, Mapping

from torchrl.record.loggers import Logger
from torchrl.record.loggers.csv import CSVExperiment, CSVLogger

from torchrl_warmstart.infra.config_schema import LOGGER_BACKENDS, LoggerConfig
from torchrl_warmstart.infra.dashboard import flat_hparams
from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger

__all__ = ["LOGGER_BACKENDS", "ResumableCSVLogger", "make_logger", "log_metrics", "log_hparams",
           "log_summary", "close_logger", "flat_hparams"]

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
    backend is a :class:`~torchrl_warmstart.infra.dashboard.DashboardCSVLogger` (one wide file,
    no duplicated rows after a resume);
    ``fresh=True`` (a run started over with ``overwrite=true``) empties its files first.

    Examples:
        >>> import tempfile
        >>> lg = make_logger({"backend": "csv"}, tempfile.mkdtemp(), "demo")
        >>> lg.log_scalar("train/x", 1.0, step=0)
    """
    backend = str(logger_cfg.get("backend", LoggerConfig.backend)).lower()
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
        mode = str(logger_cfg.get("mode", LoggerConfig.mode))
        os.environ.setdefault("WANDB_MODE", mode)
        cfg = dict(config or {})
        group = logger_cfg.get("group") or cfg.get("exp_name")
        job_type = (cfg.get("ablation") or {}).get("name") if isinstance(cfg.get("ablation"),
                                                                        Mapping) else None
        kwargs = {"mode": mode, "project": logger_cfg.get("project", LoggerConfig.project),
                  "config": cfg, "dir": log_dir, "group": str(group) if group else None,
                  "job_type": job_type}
        return trl_get_logger("wandb", logger_name=log_dir, experiment_name=exp_name,
                              wandb_kwargs={k: v for k, v in kwargs.items() if v is not None})
    if backend == "csv":
        from torchrl_warmstart.infra.dashboard import DashboardCSVLogger

        return DashboardCSVLogger(exp_name, log_dir=log_dir, fresh=fresh)
    return trl_get_logger(backend, logger_name=log_dir, experiment_name=exp_name)


def _is_wandb(logger: Logger) -> bool:
    return type(logger).__name__ == "WandbLogger"


def _is_tensorboard(logger: Logger) -> bool:
    return type(logger).__name__ == "TensorboardLogger"


def log_metrics(logger: Logger | None, metrics: Mapping[str, float], step: int,
                axis: str = "step") -> None:
    """Logs scalar metrics (``train/...``, ``eval/...``, ``time/...``) at ``step`` of ``axis``
    (``"bc_epoch"``, ``"frames"`` or ``"step"``) if a logger is set.

    Examples:
        >>> import tempfile, pathlib
        >>> d = tempfile.mkdtemp()
        >>> lg = make_logger({"backend": "csv"}, d, "demo")
        >>> log_metrics(lg, {"train/bc_loss": 0.5}, 3, axis="bc_epoch")
        >>> (pathlib.Path(d) / "demo" / "dashboard.csv").read_text().splitlines()
        ['bc_epoch,train/bc_loss', '3,0.5']
    """
    if logger is None:
        return
    from torchrl_warmstart.infra.dashboard import DashboardCSVLogger

    values = {k: float(v) for k, v in metrics.items()}
    if isinstance(logger, DashboardCSVLogger):  # one row, one write
        logger.log_metrics(values, step, axis=axis)
        return
    if _is_wandb(logger):  # each axis its own step metric; wandb's global step untouched
        run = logger.experiment
        defined = logger.__dict__.setdefault("_warmstart_defined", set())
        if axis not in defined:
            run.define_metric(axis)
            defined.add(axis)
        for k in values:
            if k not in defined:
                run.define_metric(k, step_metric=axis)
                defined.add(k)
        run.log({**values, axis: int(step)})
        return
    for k, v in values.items():
        logger.log_scalar(k, v, step=step)


def log_hparams(logger: Logger | None, config: Mapping[str, Any],
                metrics: Mapping[str, float] | None = None) -> None:
    """Logs the run's config: TensorBoard HParams (in the run's own event file), wandb's
    run config, the CSV dashboard's ``hparams.json``."""
    if logger is None:
        return
    if _is_tensorboard(logger):
        from torch.utils.tensorboard.summary import hparams

        writer = logger.experiment
        exp, ssi, sei = hparams(flat_hparams(config), dict(metrics or {}))
        fw = writer._get_file_writer()
        for summary in (exp, ssi, sei):
            fw.add_summary(summary)
        writer.flush()
        return
    if _is_wandb(logger):
        logger.experiment.config.update(dict(config), allow_val_change=True)
        return
    logger.log_hparams(dict(config))


def log_summary(logger: Logger | None, summary_md: str | os.PathLike | None,
                figure: str | os.PathLike | None, step: int, axis: str = "frames") -> None:
    """Logs the verdict (``summary.md``'s text) and the overview figure at ``step`` of
    ``axis``: TensorBoard text and image, wandb HTML and image. The CSV dashboard keeps
    neither (both files sit in the run directory)."""
    if logger is None:
        return
    text = ""
    if summary_md is not None and Path(summary_md).is_file():
        text = Path(summary_md).read_text(encoding="utf-8")
    fig = Path(figure) if figure is not None and Path(figure).is_file() else None
    try:
        if _is_tensorboard(logger):
            writer = logger.experiment
            if text:
                writer.add_text("summary", text, global_step=int(step))
            if fig is not None:
                import matplotlib.image as mpimg

                img = mpimg.imread(str(fig))[..., :3]
                writer.add_image("overview", img, global_step=int(step), dataformats="HWC")
            writer.flush()
        elif _is_wandb(logger):
            import html

            import wandb

            payload: dict[str, Any] = {axis: int(step)}
            if text:
                payload["summary"] = wandb.Html(f"<pre>{html.escape(text)}</pre>")
                logger.experiment.summary["verdict"] = text
            if fig is not None:
                payload["overview"] = wandb.Image(str(fig))
            logger.experiment.log(payload)
    except Exception as err:  # a dashboard must never cost the run its results
        log.warning("could not log the summary to %s: %s", type(logger).__name__, err)


def _finish_wandb(run: Any) -> None:
    """Finishes a wandb run and leaves ``files/wandb-summary.json`` (the last value of every
    scalar, the verdict): an offline run keeps its summary only inside its ``.wandb`` log
    until ``wandb sync``, so it is written here too."""
    import json

    summary = {k: v for k, v in dict(run.summary).items()}
    files = Path(run.dir)
    run.finish()
    target = files / "wandb-summary.json"
    if files.is_dir() and not target.is_file():
        text = json.dumps(summary, default=str, indent=1) + "\n"
        atomic_write(target, lambda p: p.write_text(text, encoding="utf-8"))


def close_logger(logger: Logger | None) -> None:
    """Flushes and closes a logger: wandb's run is finished (``wandb-summary.json``
    written), TensorBoard's event file closed."""
    if logger is None:
        return
    try:
        if _is_wandb(logger):
            _finish_wandb(logger.experiment)
        elif _is_tensorboard(logger):
            logger.experiment.flush()
            logger.experiment.close()
    except Exception as err:  # closing must not hide the run's own error
        log.warning("closing %s failed: %s", type(logger).__name__, err)
