"""Where the shipped policies are, and what a ``pretrained:<name>`` spec names.

Plain paths and names, no torch: ``python -m torchrl_warmstart.learning.pretrained list``
and every command's ``--help`` need only these. Loading a checkpoint is
:mod:`torchrl_warmstart.learning.checkpoint`'s (which re-exports these names).
"""
from __future__ import annotations

import os
from pathlib import Path

from torchrl_warmstart.infra.errors import ConfigError

__all__ = ["PRETRAINED_PREFIX", "POLICY_FILE", "CARD_FILE", "pretrained_dir", "list_pretrained",
           "is_pretrained", "pretrained_name", "resolve_checkpoint"]

#: a checkpoint spec starting with this names a shipped policy
PRETRAINED_PREFIX = "pretrained:"
#: the file names inside ``assets/policies/<name>/``
POLICY_FILE, CARD_FILE = "policy.pt", "card.json"


def pretrained_dir() -> Path:
    """``<repo>/assets/policies``, where the shipped policies live."""
    return Path(__file__).resolve().parents[2] / "assets" / "policies"


def list_pretrained(root: str | os.PathLike | None = None) -> list[str]:
    """The names of the shipped policies (directories with a ``policy.pt``).

    Examples:
        >>> "f1_cobyla" in list_pretrained()
        True
    """
    root = Path(root) if root is not None else pretrained_dir()
    if not root.is_dir():
        return []
    return sorted(p.name for p in root.iterdir() if (p / POLICY_FILE).is_file())


def is_pretrained(spec: str | os.PathLike | None) -> bool:
    """Whether ``spec`` is a ``pretrained:<name>`` spec (not a path)."""
    return isinstance(spec, str) and spec.startswith(PRETRAINED_PREFIX)


def pretrained_name(spec: str, root: Path) -> str:
    """The shipped policy a ``pretrained:<name>`` spec names (``ConfigError`` listing them if none)."""
    name = spec[len(PRETRAINED_PREFIX):].strip()
    have = list_pretrained(root)
    if name not in have:
        raise ConfigError(f"unknown pretrained policy {spec!r}: choose one of "
                          f"{[PRETRAINED_PREFIX + h for h in have]} (directories of {root}), "
                          "or pass the path of a policy.pt")
    return name


def resolve_checkpoint(spec: str | os.PathLike, root: str | os.PathLike | None = None) -> Path:
    """The ``policy.pt`` path of a checkpoint spec: ``pretrained:<name>`` or a path.

    Raises:
        ConfigError: ``pretrained:<name>`` names no shipped policy (the message lists them).

    Examples:
        >>> resolve_checkpoint("pretrained:f1_cobyla").name
        'policy.pt'
        >>> str(resolve_checkpoint("runs/x/policy.pt"))
        'runs/x/policy.pt'
    """
    if is_pretrained(spec):
        root = Path(root) if root is not None else pretrained_dir()
        return root / pretrained_name(str(spec), root) / POLICY_FILE
    return Path(spec)
