"""Exceptions shared by every layer (a leaf module: it imports nothing of the package)."""
from __future__ import annotations

import difflib
from typing import Iterable

__all__ = ["ConfigError", "did_you_mean"]


class ConfigError(ValueError):
    """A config value is invalid; the message names the key and the accepted values.

    Examples:
        >>> raise ConfigError("solver.max_evals=0 must be >= 1")
        Traceback (most recent call last):
        ...
        torchrl_warmstart.infra.errors.ConfigError: solver.max_evals=0 must be >= 1
    """


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """``": did you mean 'X'?"`` for the closest of ``known`` names (case-insensitive), or "".

    Examples:
        >>> did_you_mean("Nurburgring", ["Nuerburgring", "Sochi"])
        ": did you mean 'Nuerburgring'?"
        >>> did_you_mean("curved_13", ["curved_103", "curved_104", "straight_0"])
        ": did you mean 'curved_103' or 'curved_104'?"
        >>> did_you_mean("Monza", ["Nuerburgring", "Sochi"])
        ''
    """
    by_lower = {k.lower(): k for k in known}
    close = difflib.get_close_matches(name.lower(), list(by_lower), n=2, cutoff=0.75)
    if not close:
        return ""
    return ": did you mean " + " or ".join(repr(by_lower[c]) for c in close) + "?"
