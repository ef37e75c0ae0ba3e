"""The package logger: every module logs through ``get_logger(__name__)``."""
from __future__ import annotations

import logging
import sys
from typing import Sequence

__all__ = ["get_logger", "QUIET_LOGGERS", "route_to_log_file"]

#: other libraries' loggers whose INFO lines belong in the run's log file, not on stdout
#: (TorchRL's own coloured console handler, matplotlib's font and backend notes)
QUIET_LOGGERS = ("torchrl", "matplotlib", "PIL")

_LOGGER_NAME = "torchrl_warmstart"


def get_logger(name: str | None = None) -> logging.Logger:
    """Returns the package logger (or a child of it).

    Examples:
        >>> log = get_logger(__name__)
        >>> log.name.startswith("torchrl_warmstart")
        True
    """
    if name is None or name == _LOGGER_NAME:
        return logging.getLogger(_LOGGER_NAME)
    if not name.startswith(_LOGGER_NAME):
        name = f"{_LOGGER_NAME}.{name}"
    return logging.getLogger(name)


class _LogFileOnly(logging.Handler):
    """Passes a record to the root logger's file handlers (the run's log) only; WARNING and
    above also go to stderr, never to stdout."""

    def emit(self, record: logging.LogRecord) -> None:
        for h in logging.getLogger().handlers:
            if isinstance(h, logging.FileHandler) and record.levelno >= h.level:
                h.handle(record)
        if record.levelno >= logging.WARNING:
            sys.stderr.write(f"{record.levelname.lower()}: [{record.name}] {record.getMessage()}\n")


def route_to_log_file(names: Sequence[str] = QUIET_LOGGERS) -> None:
    """Sends the ``names`` loggers to the run's log file instead of stdout.

    TorchRL installs a coloured stdout handler when it is imported; it is replaced (TorchRL
    is imported first if torch already is, so that a later import adds nothing).

    Examples:
        >>> route_to_log_file(["some.library"])
        >>> [type(h).__name__ for h in logging.getLogger("some.library").handlers]
        ['_LogFileOnly']
        >>> logging.getLogger("some.library").propagate
        False
    """
    if "torchrl" in names and "torch" in sys.modules and "torchrl._utils" not in sys.modules:
        try:
            import torchrl._utils  # noqa: F401 - installs its handler, replaced below
        except Exception:  # noqa: BLE001 - no TorchRL: nothing of it to quiet
            pass
    for name in names:
        lg = logging.getLogger(name)
        for h in list(lg.handlers):
            lg.removeHandler(h)
        lg.addHandler(_LogFileOnly())
        lg.propagate = False
