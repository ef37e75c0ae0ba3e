"""The problem registry: ``env.name`` -> the :class:`~torchrl_warmstart.problems.base.Problem`.

The only place that maps a domain name to code. ``env.name`` is one of

- a registered name: the built-in problems, classes registered at run time with
  :func:`register_problem`, and those other packages declare in the
  :data:`ENTRY_POINT_GROUP` entry-point group (in their ``pyproject.toml``:
  ``[project.entry-points."torchrl_warmstart.problems"]``, then
  ``my_problem = "my_pkg.my_module:MyProblem"``);
- a ``"module:Class"`` path (``env.name=my_pkg.my_module:MyProblem``): a problem that
  lives outside the library, found without editing it.

Examples:
    >>> sorted(available_problems())[:2]
    ['navigation', 'path_tracking']
    >>> get_problem_class("torchrl_warmstart.problems.pendulum.problem:PendulumProblem").name
    'pendulum'
"""
from __future__ import annotations

import importlib
import importlib.metadata
from typing import Mapping

from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.problems.base import Problem, to_dict

__all__ = ["register_problem", "get_problem_class", "make_problem", "available_problems",
           "problem_of_config", "DEFAULT_PROBLEM", "ENTRY_POINT_GROUP"]

#: the problem of an ``env`` group without a ``name``
DEFAULT_PROBLEM = "path_tracking"
#: the entry-point group other packages declare their problems in
ENTRY_POINT_GROUP = "torchrl_warmstart.problems"

_REGISTRY: dict[str, str | type[Problem]] = {
    "path_tracking": "torchrl_warmstart.problems.path_tracking.problem:PathTrackingProblem",
    "navigation": "torchrl_warmstart.problems.navigation.problem:NavigationProblem",
    "pendulum": "torchrl_warmstart.problems.pendulum.problem:PendulumProblem",
}


def register_problem(name: str, problem: str | type[Problem]) -> None:
    """Adds (or replaces) a problem: a :class:`Problem` subclass or a ``"module:Class"`` path."""
    _REGISTRY[str(name)] = problem


def _entry_points() -> dict[str, str]:
    return {ep.name: ep.value for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}


def available_problems() -> list[str]:
    """The registered problem names (built-in, registered and entry-point problems)."""
    return sorted(set(_REGISTRY) | set(_entry_points()))


def _load(path: str, name: str) -> type[Problem]:
    module, _, attr = path.partition(":")
    if not module or not attr:
        raise ConfigError(f"env.name={name!r}: a problem path is 'module:Class', e.g. "
                          "env.name=my_pkg.my_module:MyProblem")
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as err:
        if err.name and not (module == err.name or module.startswith(err.name + ".")):
            raise ConfigError(f"env.name={name!r}: importing {module!r} failed: it imports "
                              f"{err.name!r}, which is not installed ({err}); install it") from err
        raise ConfigError(f"env.name={name!r}: cannot import {module!r} ({err}); put its "
                          "directory on PYTHONPATH or install its package") from err
    except SyntaxError as err:
        raise ConfigError(f"env.name={name!r}: {module!r} has a SyntaxError ({err.msg}) at "
                          f"{err.filename}:{err.lineno}; fix the plug-in's source") from err
    except SystemExit as err:  # a module that exits at import would end the command, rc 0
        raise ConfigError(f"env.name={name!r}: importing {module!r} called sys.exit({err.code!r}) "
                          "(a script's top level run at import?); a plug-in module must only "
                          "define its problem: move that code under "
                          "`if __name__ == \"__main__\":`") from None
    except Exception as err:  # noqa: BLE001 - the plug-in's own bug, named in one line
        raise ConfigError(f"env.name={name!r}: importing {module!r} raised "
                          f"{_where(err)}; fix the plug-in (run `python -c \"import {module}\"` "
                          "for its traceback)") from err
    try:
        cls = getattr(mod, attr)
    except AttributeError as err:
        raise ConfigError(f"env.name={name!r}: {module!r} has no {attr!r}") from err
    if not (isinstance(cls, type) and issubclass(cls, Problem)):
        raise ConfigError(f"env.name={name!r} is {cls!r}, not a subclass of "
                          "torchrl_warmstart.problems.Problem")
    abstract = sorted(getattr(cls, "__abstractmethods__", ()) or ())
    if abstract:
        raise ConfigError(f"env.name={name!r}: {cls.__name__} is abstract: it does not implement "
                          f"{abstract} of torchrl_warmstart.problems.Problem "
                          "(docs/bring_your_own_problem.md)")
    return cls


def _where(err: BaseException) -> str:
    """``Type: message (file:line)`` of an exception, at its innermost frame."""
    import traceback

    frames = traceback.extract_tb(err.__traceback__)
    at = f" ({frames[-1].filename}:{frames[-1].lineno})" if frames else ""
    text = str(err).strip().split("\n")[0][:300]
    return f"{type(err).__name__}: {text}{at}" if text else f"{type(err).__name__}{at}"


def get_problem_class(name: str) -> type[Problem]:
    """The problem class of ``name``: a registered name or a ``"module:Class"`` path.

    Raises:
        ConfigError: naming the registered problems when ``name`` is none of them.
    """
    name = str(name)
    entry = _REGISTRY.get(name)
    if entry is None and ":" in name:
        entry = _REGISTRY[name] = _load(name, name)
        _REGISTRY.setdefault(entry.name, entry)  # its rows name it by its short name
    if entry is None:
        entry = _entry_points().get(name)
    if entry is None:
        raise ConfigError(f"env.name={name!r} is not a registered problem; choose one of "
                          f"{available_problems()}, give a 'module:Class' path "
                          "(env.name=my_pkg.my_module:MyProblem) or register_problem() your own")
    if isinstance(entry, str):
        entry = _load(entry, name)
        _REGISTRY[name] = entry
    return entry


def problem_of_config(env_cfg: Mapping) -> type[Problem]:
    """The problem class of an ``env`` group (its ``name``; ``path_tracking`` when unset)."""
    return get_problem_class(to_dict(env_cfg).get("name") or DEFAULT_PROBLEM)


def make_problem(env: Mapping, solver: Mapping, expert: Mapping | None = None) -> Problem:
    """The problem named by ``env.name``, built from the three config groups.

    Raises:
        ConfigError: a bad config (the problem's own check), or a plug-in problem whose
            module or constructor fails, naming ``env.name`` and where it failed.
    """
    cls = problem_of_config(env)
    try:
        return cls(env, solver, expert)
    except ConfigError:
        raise
    except Exception as err:  # noqa: BLE001 - a built-in problem's bug keeps its traceback
        if cls.__module__.startswith("torchrl_warmstart."):
            raise
        name = to_dict(env).get("name")
        raise ConfigError(f"env.name={name!r}: {cls.__name__}(env, solver, expert) raised "
                          f"{_where(err)}; fix the plug-in's constructor or validate()") from err
