"""The problem registry: ``env.name`` -> the :class:`~torchrl_warmstart.problems.base.Problem`.

The only place that maps a domain name to code. Entries are ``"module:Class"`` strings
(imported on first use) or classes registered at run time with :func:`register_problem`.

Examples:
    >>> sorted(available_problems())[:2]
    ['navigation', 'path_tracking']
"""
from __future__ import annotations

import importlib
from typing import Mapping

from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.problems.base import Problem, to_dict

__all__ = ["register_problem", "get_problem_class", "make_problem", "available_problems",
           "problem_of_config", "DEFAULT_PROBLEM"]

#: the problem of an ``env`` group without a ``name`` (configs older than the registry)
DEFAULT_PROBLEM = "path_tracking"

_REGISTRY: dict[str, str | type[Problem]] = {
    "path_tracking": "torchrl_warmstart.problems.path_tracking.problem:PathTrackingProblem",
    "navigation": "torchrl_warmstart.problems.navigation.problem:NavigationProblem",
    "pendulum": "torchrl_warmstart.problems.pendulum.problem:PendulumProblem",
}


def register_problem(name: str, problem: str | type[Problem]) -> None:
    """Adds (or replaces) a problem: a :class:`Problem` subclass or a ``"module:Class"`` path."""
    _REGISTRY[str(name)] = problem


def available_problems() -> list[str]:
    """The registered problem names."""
    return sorted(_REGISTRY)


def get_problem_class(name: str) -> type[Problem]:
    """The problem class registered as ``name``.

    Raises:
        ConfigError: naming the registered problems when ``name`` is not one of them.
    """
    entry = _REGISTRY.get(str(name))
    if entry is None:
        raise ConfigError(f"env.name={name!r} is not a registered problem; choose one of "
                          f"{available_problems()} (or register_problem() your own)")
    if isinstance(entry, str):
        module, _, cls = entry.partition(":")
        entry = getattr(importlib.import_module(module), cls)
        _REGISTRY[str(name)] = entry
    return entry


def problem_of_config(env_cfg: Mapping) -> type[Problem]:
    """The problem class of an ``env`` group (its ``name``; ``path_tracking`` when unset)."""
    return get_problem_class(to_dict(env_cfg).get("name") or DEFAULT_PROBLEM)


def make_problem(env: Mapping, solver: Mapping, expert: Mapping | None = None) -> Problem:
    """The problem named by ``env.name``, built from the three config groups."""
    return problem_of_config(env)(env, solver, expert)
