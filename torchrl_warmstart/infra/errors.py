"""Exceptions shared by every layer (a leaf module: it imports nothing of the package)."""
from __future__ import annotations

__all__ = ["ConfigError"]


class ConfigError(ValueError):
    """A config value is invalid; the message names the key and the accepted values.

    Examples:
        >>> raise ConfigError("solver.max_evals=0 must be >= 1")
        Traceback (most recent call last):
        ...
        torchrl_warmstart.infra.errors.ConfigError: solver.max_evals=0 must be >= 1
    """
