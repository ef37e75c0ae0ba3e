"""How an entry point ends when it does not finish: one line, never a traceback.

:func:`~torchrl_warmstart.infra.run_dirs.cli_errors` (the decorator of every Hydra task
function) uses these:

- :func:`interrupt_of` tells whether an exception is, or was raised while handling, a
  Ctrl-C (``KeyboardInterrupt``: a library's clean-up may turn it into another error);
  :func:`interrupted_line` is the one line printed then, saying how to continue;
- in a ``-m`` multirun a refused job does not end the sweep: :func:`record_job_error`
  prints its ``error:`` line (naming the job) and remembers it, the next job runs, and
  :class:`MultirunErrors` (a Hydra callback of ``conf/train.yaml``, ``evaluate.yaml`` and
  ``frontier.yaml``) ends the sweep with exit status 2 and a last line counting them;
- :class:`OutputPreflight` (a Hydra callback of the same configs) refuses an output
  directory that cannot be made (under a file, read-only) before Hydra creates it, which
  it does before the command runs (its ``mkdir`` failed with a traceback).

Example:
    >>> try:
    ...     try:
    ...         raise KeyboardInterrupt
    ...     except KeyboardInterrupt:
    ...         raise RuntimeError("clean-up failed")
    ... except RuntimeError as err:
    ...     interrupt_of(err) is not None
    True
"""
from __future__ import annotations

import sys
from typing import Any

from hydra.experimental.callback import Callback

from torchrl_warmstart.infra.logging import get_logger

__all__ = ["INTERRUPT_EXIT", "interrupt_of", "interrupted_line", "record_job_error",
           "job_errors", "MultirunErrors", "OutputPreflight"]

log = get_logger(__name__)

#: exit status after Ctrl-C (128 + SIGINT, the shell's convention)
INTERRUPT_EXIT = 130
_JOB_ERRORS: list[str] = []


def interrupt_of(err: BaseException | None) -> KeyboardInterrupt | None:
    """The ``KeyboardInterrupt`` that ``err`` is, or was raised while handling (or None).

    Examples:
        >>> interrupt_of(ValueError("x")) is None
        True
    """
    seen = set()
    while err is not None and id(err) not in seen:
        if isinstance(err, KeyboardInterrupt):
            return err
        seen.add(id(err))
        err = err.__context__ or err.__cause__
    return None


def interrupted_line(how_to_resume: str, where: str | None = None) -> str:
    """The one line a command prints when it is interrupted.

    Examples:
        >>> interrupted_line("rerun it with resume=true", "runs/x")
        'interrupted (Ctrl-C): runs/x keeps what was finished; rerun it with resume=true'
    """
    kept = f"{where} keeps what was finished; " if where else ""
    return f"interrupted (Ctrl-C): {kept}{how_to_resume}"


def _job_label() -> str | None:
    """``job #<n> (<overrides>)`` inside a Hydra multirun job, else None."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    if not HydraConfig.initialized():
        return None
    hc = HydraConfig.get()
    if hc.mode != RunMode.MULTIRUN:
        return None
    return f"job #{hc.job.num} ({' '.join(hc.overrides.task)})"


def record_job_error(message: str) -> bool:
    """In a multirun job: prints ``error: job #n (...): message``, remembers it, returns True.

    Outside a multirun it does nothing and returns False (the caller exits with status 2).
    """
    label = _job_label()
    if label is None:
        return False
    line = f"error: {label}: {message}"
    _JOB_ERRORS.append(line)
    sys.stderr.write(line + "\n")
    sys.stderr.flush()
    return True


def job_errors() -> list[str]:
    """The ``error:`` lines of the jobs of this process's multirun that failed so far."""
    return list(_JOB_ERRORS)


class MultirunErrors(Callback):
    """Ends a ``-m`` sweep whose jobs were refused with exit status 2 and one last line.

    Every refused job already printed its own ``error:`` line (and the sweep went on to
    the next job); this counts them, so that no error is hidden behind the first one and
    a script sees the failure.
    """

    def on_multirun_start(self, config: Any, **kwargs: Any) -> None:
        _JOB_ERRORS.clear()

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        if not _JOB_ERRORS:
            return
        n = len(_JOB_ERRORS)
        sys.stderr.write(f"error: {n} job(s) of the multirun failed (each error is above); "
                         "fix them and rerun those jobs\n")
        sys.stderr.flush()
        sys.exit(2)


class OutputPreflight(Callback):
    """Refuses an unusable output directory in one line, before Hydra makes it.

    Hydra creates ``hydra.run.dir`` (``hydra.sweep.dir`` in a multirun) before the task
    function runs, so a directory under a file or on a read-only path failed there with
    Hydra's traceback instead of the command's own check
    (:func:`~torchrl_warmstart.infra.io.check_output_location`).
    """

    def on_run_start(self, config: Any, **kwargs: Any) -> None:
        self._check(config, "run")

    def on_multirun_start(self, config: Any, **kwargs: Any) -> None:
        self._check(config, "sweep")

    @staticmethod
    def _check(config: Any, mode: str) -> None:
        from torchrl_warmstart.infra.errors import ConfigError
        from torchrl_warmstart.infra.io import check_output_location

        try:
            path = str(config.hydra[mode].dir)
        except Exception as err:  # noqa: BLE001 - an unresolvable dir: Hydra says why
            log.debug("output preflight skipped: %s", err)
            return
        key = f"hydra.{mode}.dir"
        if mode == "run" and "output_dir" in config and str(config.get("output_dir")) == path:
            key = "output_dir"
        try:
            check_output_location(path, key)
        except ConfigError as err:
            sys.stderr.write(f"error: {err}\n")
            sys.stderr.flush()
            sys.exit(2)
