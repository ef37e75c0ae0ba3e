"""Where a command's files go, and what happens when its directory is not empty.

Every Hydra entry point (``train``, ``evaluate``, ``frontier``, ``reproduce``) runs with
``hydra.output_subdir: null`` and a console-only ``hydra/job_logging``, so Hydra itself
writes nothing into the output directory. Once the command has accepted its directory
(config valid, lock held, no run there that it would relabel), :func:`accept_output_dir`
writes Hydra's record (``.hydra/config.yaml``, ``hydra.yaml``, ``overrides.yaml``) and
starts the log file ``<job name>.log`` there. A refused command therefore leaves the
record of the run it was refused from exactly as it was.

- :func:`start_over` empties a run directory for ``overwrite=true`` (every file of the old
  run, its TensorBoard / wandb / CSV logs included; the lock and the marker stay), and
  only a directory a command of this package made (its marker,
  :mod:`~torchrl_warmstart.infra.ownership`): anything else is refused, nothing deleted;
- :func:`refuse_line` is the one line a refused re-run prints, naming ``resume=true``,
  ``fork=true`` and ``overwrite=true``;
- :func:`cli_errors` turns a :class:`~torchrl_warmstart.infra.errors.ConfigError` (or a lock /
  file-system error) of an entry point into ``error: ...`` on stderr and exit status 2,
  without a traceback;
- :class:`MultirunPreflight` (a Hydra callback of ``conf/train.yaml``) checks the run
  directory of every job of a ``-m`` sweep before the first one starts;
- :func:`report_output_dir` prints the last line of every command: where its files are.

Example:
    >>> import tempfile, pathlib
    >>> from torchrl_warmstart.infra.ownership import write_marker
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = write_marker(d, "evaluate")
    >>> (d / "old.txt").write_text("x") and None
    >>> start_over(d)
    >>> sorted(p.name for p in d.iterdir())
    ['.torchrl_warmstart.json']
"""
from __future__ import annotations

import functools
import logging
import os
import shutil
import sys
from pathlib import Path
from typing import Any, Callable

from hydra.experimental.callback import Callback

from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.infra.ownership import KEEP_ON_OVERWRITE, start_over

__all__ = ["accept_output_dir", "command_output_dir", "start_over", "refuse_line", "cli_errors",
           "report_output_dir", "MultirunPreflight", "shared_job_dirs", "RunExistsError",
           "KEEP_ON_OVERWRITE"]

log = get_logger(__name__)

#: the file that marks a run directory as holding a run (train.py writes it)
STATE_FILE = "run_state.json"

#: what ``overwrite=true`` keeps: the run lock (held by the process that deletes the rest)
#: and the marker saying which command made the directory
_LOG_FORMAT = "[%(asctime)s][%(name)s][%(levelname)s] - %(message)s"
_file_handler: logging.Handler | None = None


class RunExistsError(ConfigError):
    """The run directory already holds a run and neither resume, fork nor overwrite was given."""


def refuse_line(run_dir: str | Path, what: str = "a run") -> str:
    """The one line a re-run into an existing run directory prints.

    Examples:
        >>> "fork=true" in refuse_line("runs/x")
        True
    """
    return (f"{run_dir} already holds {what}: pass resume=true to continue it, fork=true "
            "(with resume=true) to start a new run beside it with a changed config, or "
            "overwrite=true to delete it and start over")


def _hydra_cfg():
    from hydra.core.hydra_config import HydraConfig

    return HydraConfig.get() if HydraConfig.initialized() else None


def command_output_dir(cfg: Any) -> str:
    """The output directory of an ``evaluate`` / ``frontier`` run: ``output_dir`` when it is
    given on the command line, else Hydra's run directory (``hydra.run.dir``, whose default
    is ``${output_dir}``; a multirun job's own directory)."""
    hc = _hydra_cfg()
    if hc is None:
        return str(cfg.output_dir)
    given = any(str(o).split("=", 1)[0].lstrip("+~") == "output_dir" for o in hc.overrides.task)
    return str(cfg.output_dir) if given else str(hc.runtime.output_dir)


def accept_output_dir(output_dir: str | Path, task_cfg: Any = None) -> None:
    """Writes Hydra's record and starts the log file in ``output_dir`` (inside a Hydra run).

    Call it once the command has accepted the directory; outside a Hydra run (tests,
    library use) it does nothing.

    Args:
        output_dir: the command's output directory.
        task_cfg: the composed task config (``.hydra/config.yaml``); None: not written.
    """
    global _file_handler
    from omegaconf import OmegaConf

    hc = _hydra_cfg()
    if hc is None:
        return
    out = Path(output_dir)
    rec = out / ".hydra"
    rec.mkdir(parents=True, exist_ok=True)
    if task_cfg is not None:
        atomic_write(rec / "config.yaml", lambda p: OmegaConf.save(task_cfg, p))
    atomic_write(rec / "hydra.yaml", lambda p: OmegaConf.save(OmegaConf.create({"hydra": hc}), p))
    atomic_write(rec / "overrides.yaml", lambda p: OmegaConf.save(hc.overrides.task, p))
    root = logging.getLogger()
    if _file_handler is not None:  # a sequential multirun: one log per job
        root.removeHandler(_file_handler)
        _file_handler.close()
    _file_handler = logging.FileHandler(out / f"{hc.job.name}.log")
    _file_handler.setFormatter(logging.Formatter(_LOG_FORMAT))
    root.addHandler(_file_handler)


def report_output_dir(path: str | Path, what: str = "output directory") -> None:
    """The last line of every command: where its files are (absolute)."""
    sys.stdout.write(f"{what}: {Path(path).resolve()}\n")
    sys.stdout.flush()


def cli_errors(main: Callable[..., Any] | None = None, *,
               resume: str = "rerun the same command to continue",
               where: Callable[[Any], str | Path] | None = None) -> Any:
    """Decorates a task function: a refusal becomes ``error: <message>`` and exit status 2.

    :class:`ConfigError` (bad config, existing run, a damaged checkpoint / track / expert
    data file), a held run or data lock, and file-system errors (``OSError``: read-only,
    full, a file in the way) are printed as one line on stderr, without a traceback;
    anything else propagates (a bug: the traceback helps). In a ``-m`` multirun a refused
    job prints its line and the sweep goes on (:class:`~torchrl_warmstart.infra.cli.MultirunErrors`
    exits 2 at its end). Ctrl-C (also when a library's clean-up turned it into another
    error) prints one line saying how to continue, and exits 130.

    Args:
        main: the task function (``@cli_errors``), or None (``@cli_errors(resume=...)``).
        resume: how to continue after Ctrl-C (the end of the interrupted line).
        where: the directory that keeps the finished work, from the task's config.
    """
    if main is None:
        return functools.partial(cli_errors, resume=resume, where=where)
    from torchrl_warmstart.infra.cli import (INTERRUPT_EXIT, interrupt_of, interrupted_line,
                                             record_job_error)
    from torchrl_warmstart.infra.locking import DirectoryLockedError, RunLockedError

    # ConfigError covers the damaged-file errors too (checkpoint, expert data, fine-tuning
    # state, track files): each is a ConfigError subclass
    refusals = (ConfigError, RunLockedError, DirectoryLockedError, OSError)

    @functools.wraps(main)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        from torchrl_warmstart.infra.logging import route_to_log_file

        route_to_log_file()  # TorchRL's and matplotlib's INFO lines: the log file, not stdout
        try:
            return main(*args, **kwargs)
        except BaseException as err:  # noqa: BLE001 - sorted below; the rest re-raised
            if interrupt_of(err) is not None:
                try:
                    place = str(Path(where(args[0] if args else None))) if where else None
                except Exception:  # noqa: BLE001 - the line matters more than the place
                    place = None
                sys.stderr.write(f"{interrupted_line(resume, place)}\n")
                sys.stderr.flush()
                sys.exit(INTERRUPT_EXIT)
            if not isinstance(err, refusals):
                raise
            msg = str(err) if not isinstance(err, OSError) or isinstance(err, FileNotFoundError) \
                else _os_error_line(err)
            if record_job_error(msg):  # a multirun job: the next job runs
                return None
            sys.stderr.write(f"error: {msg}\n")
            sys.stderr.flush()
            sys.exit(2)

    return wrapped


def _os_error_line(err: OSError) -> str:
    """``<reason>: <file>``, and the fix for the common ones."""
    import errno

    line = f"{err.strerror or err}: {err.filename or ''}".rstrip(": ")
    fix = {errno.EACCES: "make it writable or choose another output location",
           errno.EROFS: "choose an output location on a writable file system",
           errno.ENOTDIR: "a file is in the way of that directory: move it or choose another "
                          "output location",
           errno.ENOSPC: "free some space or choose another output location",
           errno.EEXIST: "move it away or choose another output location"}.get(err.errno)
    return f"{line} ({fix})" if fix else line


def _job_dir(cfg: Any) -> Path:
    """Where one composed multirun job writes: ``output_dir`` when the job's overrides give
    it (``evaluate`` / ``frontier``), else its sweep directory."""
    task = [str(o) for o in cfg.hydra.overrides.task]
    if "output_dir" in cfg and any(o.split("=", 1)[0].lstrip("+~") == "output_dir" for o in task):
        return Path(str(cfg.output_dir))
    sweep = cfg.hydra.sweep
    return Path(str(sweep.dir)) / str(sweep.subdir)


def _job_dirs(config: Any) -> list[tuple[Path, Any]]:
    """The (output directory, composed config) of every job of the sweep in ``config``."""
    from hydra import compose
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf

    h = config.hydra
    params = [f"{k}={v}" for k, v in (h.sweeper.get("params") or {}).items()]
    parsed = OverridesParser.create().parse_overrides(params + list(h.overrides.task))
    jobs = [j for batch in BasicSweeper.split_arguments(parsed, None) for j in batch]
    out = []
    hydra_overrides = list(h.overrides.hydra)  # hydra.sweep.dir=..., hydra/launcher=...
    for i, job in enumerate(jobs):
        cfg = compose(h.job.config_name, overrides=hydra_overrides + list(job),
                      return_hydra_config=True)
        OmegaConf.update(cfg, "hydra.job.num", i, force_add=True)
        OmegaConf.update(cfg, "hydra.job.id", str(i), force_add=True)
        OmegaConf.update(cfg, "hydra.overrides.task", list(job), force_add=True)
        out.append((_job_dir(cfg), cfg))
    return out


def shared_job_dirs(jobs: list[tuple[Path, Any]]) -> dict[Path, list[int]]:
    """The directories that several jobs of a sweep would write into, with the job numbers.

    Examples:
        >>> shared_job_dirs([(Path("runs/a"), None), (Path("runs/b"), None),
        ...                  (Path("runs/a"), None)])
        {PosixPath('runs/a'): [0, 2]}
    """
    by_dir: dict[Path, list[int]] = {}
    for i, (d, _) in enumerate(jobs):
        by_dir.setdefault(Path(os.path.normpath(d)), []).append(i)
    return {d: js for d, js in by_dir.items() if len(js) > 1}


class MultirunPreflight(Callback):
    """Before a ``-m`` sweep starts any job: every job's output directory.

    Two jobs whose directory is the same (a swept key that is not in the directory's
    name, e.g. ``loss.gamma=0.9,0.8`` under ``hydra.sweep.subdir: ${ablation.name}/seed${seed}``)
    would overwrite each other: the sweep is refused. A job whose directory holds a run
    (``run_state.json``) without ``resume=true`` or ``overwrite=true`` would be refused
    only when its turn comes (after the others ran); this refuses the whole sweep up
    front, with one line listing those directories. A sweep it cannot expand (a glob over
    a config group, a custom sweeper) is left to the per-job check.
    """

    def on_multirun_start(self, config: Any, **kwargs: Any) -> None:
        try:
            jobs = _job_dirs(config)
        except Exception as err:  # noqa: BLE001 - the per-job check still refuses
            log.debug("multirun preflight skipped: %s", err)
            return
        shared = shared_job_dirs(jobs)
        if shared:
            d, js = next(iter(shared.items()))
            sys.stderr.write(f"error: jobs {', '.join(map(str, js))} of the {len(jobs)} would all "
                             f"write into {d} (the swept values are not in its name); no job "
                             "was started. Put them in the directory name, e.g. "
                             "'hydra.sweep.subdir=${hydra.job.override_dirname}' (or "
                             "output_dir=.../${hydra.job.num}), or run the jobs one by one\n")
            sys.exit(2)
        taken = [str(d) for d, cfg in jobs if (d / STATE_FILE).is_file()
                 and not cfg.get("resume") and not cfg.get("overwrite")]
        both = [str(d) for d, cfg in jobs if cfg.get("resume") and cfg.get("overwrite")]
        if both:
            sys.stderr.write("error: resume=true and overwrite=true contradict each other; "
                             "pass only one of them\n")
            sys.exit(2)
        if taken:
            sys.stderr.write(f"error: {len(taken)} of the {len(jobs)} jobs' run directories "
                             f"already hold a run ({', '.join(taken)}); no job was started. "
                             "Pass resume=true to continue them, fork=true (with resume=true) "
                             "to start new runs beside them with a changed config, or "
                             "overwrite=true to delete them and start over\n")
            sys.exit(2)
