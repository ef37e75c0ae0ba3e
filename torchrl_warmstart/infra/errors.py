"""Exceptions shared by every layer (a leaf module: it imports nothing of the package)."""
from __future__ import annotations

import difflib
from typing import Iterable

__all__ = ["ConfigError", "UnknownKeysError", "did_you_mean"]


class ConfigError(ValueError):
    """A config value is invalid; the message names the key and the accepted values.

    Examples:
        >>> raise ConfigError("solver.max_evals=0 must be >= 1")
        Traceback (most recent call last):
        ...
        torchrl_warmstart.infra.errors.ConfigError: solver.max_evals=0 must be >= 1
    """


class UnknownKeysError(ConfigError):
    """Keys a config group does not take: ``group`` names the group (``"solver"``,
    ``"solver.weights"``), ``unknown`` the keys, ``allowed`` what the group takes.

    Whoever knows more (a problem that knows its solver groups) can add the fix to the
    message: :meth:`typos_only` tells a mistyped key from a group that belongs elsewhere.

    Examples:
        >>> err = UnknownKeysError("unknown key(s) ['max_evls'] in config group 'solver'",
        ...                        "solver", ["max_evls"], ["max_evals", "horizon"])
        >>> err.group, err.typos_only()
        ('solver', True)
        >>> UnknownKeysError("...", "solver", ["v_ref"], ["num_samples"]).typos_only()
        False
    """

    def __init__(self, message: str, group: str, unknown: Iterable[str] = (),
                 allowed: Iterable[str] = ()) -> None:
        super().__init__(message)
        self.group = str(group)
        self.unknown = tuple(str(k) for k in unknown)
        self.allowed = tuple(str(k) for k in allowed)

    def typos_only(self) -> bool:
        """Whether every unknown key is close to an allowed one (a typo, not another group's)."""
        return all(did_you_mean(k, self.allowed) for k in self.unknown)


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
