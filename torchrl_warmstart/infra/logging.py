"""The package logger: every module logs through ``get_logger(__name__)``."""
from __future__ import annotations

import logging

__all__ = ["get_logger"]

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
