"""Warm starts by name: the classical ones and a trained policy (entry-point layer).

``zeros`` and ``previous`` are :mod:`torchrl_warmstart.mpc.warmstart`'s; ``learned`` is a
trained policy loaded from a checkpoint path.
"""
from __future__ import annotations

from tensordict.nn import TensorDictModuleBase

from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.mpc.warmstart import PreviousSolutionWarmStart, ZerosWarmStart

__all__ = ["WARMSTARTS", "make_warmstart", "load_learned"]

WARMSTARTS = ("zeros", "previous", "learned")


def make_warmstart(name: str, horizon: int = 25, policy: TensorDictModuleBase | None = None,
                   control_dim: int = 2) -> TensorDictModuleBase:
    """A warm-start policy by name: ``zeros``, ``previous`` or ``learned`` (needs ``policy``).

    Examples:
        >>> make_warmstart("zeros", 25).horizon
        25
    """
    if name == "zeros":
        return ZerosWarmStart(horizon, control_dim)
    if name == "previous":
        return PreviousSolutionWarmStart()
    if name == "learned":
        if policy is None:
            raise ConfigError("warm start 'learned' needs a trained policy (a checkpoint)")
        return policy
    raise ConfigError(f"unknown warm start {name!r}; choose one of {WARMSTARTS}")


def load_learned(checkpoint: str) -> TensorDictModuleBase:
    """The trained policy of ``checkpoint`` (a ``policy.pt`` path)."""
    from torchrl_warmstart.learning.checkpoint import load_policy

    return load_policy(checkpoint)
