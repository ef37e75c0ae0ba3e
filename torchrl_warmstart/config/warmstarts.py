"""Warm starts by name: the classical ones and a trained policy (entry-point layer).

The names are the registry's (:mod:`torchrl_warmstart.mpc.warmstart`): ``zeros`` and
``previous`` are its TorchRL modules, ``learned`` is a trained policy loaded from a
checkpoint (run through its numpy twin with ``fast_inference``). Every command that
drives a start by name builds it here (:func:`make_warmstart`), and takes the solver
settings the config keys by start from here (:func:`start_overrides`: the start names
passed in to the stop rules, which know none).
"""
from __future__ import annotations

from typing import Any, Mapping

from tensordict.nn import TensorDictModuleBase

from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.mpc.stop import start_solver_overrides
from torchrl_warmstart.mpc.warmstart import (PREVIOUS, WARMSTARTS, ZEROS,
                                             PreviousSolutionWarmStart, ZerosWarmStart,
                                             check_warm_start)

__all__ = ["WARMSTARTS", "make_warmstart", "load_learned", "start_overrides"]


def make_warmstart(name: str, horizon: int = 25, policy: TensorDictModuleBase | None = None,
                   control_dim: int = 2, fast_inference: bool = False) -> TensorDictModuleBase:
    """A warm-start policy by name: ``zeros``, ``previous`` or ``learned`` (needs ``policy``).

    Args:
        name: one of :data:`WARMSTARTS`.
        horizon, control_dim: the guess's ``(H, m)`` (``zeros``).
        policy: the trained policy (``learned``).
        fast_inference: ``learned`` through its numpy twin
            (:class:`~torchrl_warmstart.learning.fast_policy.NumpyWarmStart`: the same
            guesses, a fraction of the inference time); a twin passed as ``policy`` is
            used as it is.

    Examples:
        >>> make_warmstart("zeros", 25).horizon
        25
    """
    check_warm_start(name, WARMSTARTS, "methods")
    if name == ZEROS:
        return ZerosWarmStart(horizon, control_dim)
    if name == PREVIOUS:
        return PreviousSolutionWarmStart()
    # LEARNED, the one method left
    if policy is None:
        raise ConfigError("warm start 'learned' needs a trained policy (a checkpoint)")
    if fast_inference:
        from torchrl_warmstart.learning.fast_policy import NumpyWarmStart

        if not isinstance(policy, NumpyWarmStart):
            return NumpyWarmStart(policy)
    return policy


def start_overrides(stop_cfg: Mapping[str, Any] | None, start: str) -> dict:
    """The solver overrides of one start (the ``converge`` rule's ``rhobeg_by_start``),
    the map's keys checked against the registry's start names.

    Raises:
        ConfigError: a ``rhobeg_by_start`` key that is no warm-start name.

    Examples:
        >>> start_overrides({"rule": "converge", "rhobeg": 0.1, "rhoend": 0.01,
        ...                  "rhobeg_by_start": {"previus": 0.02}}, "previous")
        Traceback (most recent call last):
        ...
        torchrl_warmstart.infra.errors.ConfigError: solver.stop.rhobeg_by_start.previus: 'previus' is not a start name; the map is keyed by ('zeros', 'previous', 'learned')
    """
    try:
        return start_solver_overrides(stop_cfg, start, WARMSTARTS)
    except ValueError as err:
        raise ConfigError(str(err)) from err


def load_learned(checkpoint: str) -> TensorDictModuleBase:
    """The trained policy of ``checkpoint`` (a ``policy.pt`` path)."""
    from torchrl_warmstart.learning.checkpoint import load_policy

    return load_policy(checkpoint)
