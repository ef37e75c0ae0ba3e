"""Builders that turn config groups into library objects (TorchRL sota-implementations style).

Every domain-specific decision is the problem's (:mod:`torchrl_warmstart.problems`): these
functions pick the problem from ``env.name`` through the registry and delegate, so that
the entry points (``train``, ``evaluate``, ``frontier``, ...) read like TorchRL's scripts.

Examples:
    >>> from torchrl_warmstart.config import load_group
    >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
    >>> env = make_env(load_group("env", "f1tenth"), load_group("solver", "cobyla"),
    ...                [generate_track(0)], seed=0)
    >>> env.action_spec.shape
    torch.Size([25, 2])
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

from torchrl.envs import EnvBase, TransformedEnv

from torchrl_warmstart.config.warmstarts import WARMSTARTS, make_warmstart
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.mpc.solver import Solver
from torchrl_warmstart.problems import Problem, make_problem

__all__ = [
    "ConfigError",
    "WARMSTARTS",
    "make_problem",
    "scene_names",
    "make_scenes",
    "make_solver",
    "make_expert_solver",
    "make_plant",
    "make_env",
    "make_warmstart",
    "with_problem_groups",
]


def _problem(env_cfg: Mapping, solver_cfg: Mapping | None = None,
             expert_cfg: Mapping | None = None) -> Problem:
    if solver_cfg is None:  # scene-only uses: the problem's default solver group
        from torchrl_warmstart.config import load_group
        from torchrl_warmstart.problems.registry import problem_of_config

        solver_cfg = load_group("solver", problem_of_config(env_cfg).default_solver_group)
    return make_problem(env_cfg, solver_cfg, expert_cfg)


def with_problem_groups(c: Mapping, groups: Sequence[str] = ("solver",)) -> dict:
    """``c`` with the problem's own ``solver`` (and ``expert``) group where it has none.

    On the command line the env group brings its problem's solver group (``conf/env/<X>.yaml``:
    ``override /solver@_global_.solver: <option>``, the solver listed before the env in the
    commands' defaults lists) and ``train`` the expert of the same name (``expert:
    ${solver}``); an explicit ``solver=`` / ``expert=`` wins. A config built in Python
    (``evaluate(cfg)``, ``run_frontier(cfg)``) may leave the groups out (or ``None``): this
    is the same choice, the problem's
    :attr:`~torchrl_warmstart.problems.definition.ProblemDefinition.default_solver_group` for
    both. A group given is kept as it is (the problem refuses one that does not fit,
    naming its own).

    Examples:
        >>> from torchrl_warmstart.config import load_group
        >>> c = with_problem_groups({"env": load_group("env", "pendulum")}, ("solver", "expert"))
        >>> c["solver"]["num_samples"], c["expert"]["iterations"]
        (128, 5)
    """
    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.problems.registry import problem_of_config

    out = dict(c)
    missing = [g for g in groups if out.get(g) is None]
    if not missing:
        return out
    option = problem_of_config(out["env"]).default_solver_group
    if not option:
        raise ConfigError(f"no {' / '.join(missing)} group given and env.name="
                          f"{out['env'].get('name')!r} declares no default_solver_group; pass "
                          f"{', '.join(g + '=...' for g in missing)}")
    from omegaconf import OmegaConf

    for g in missing:
        out[g] = OmegaConf.to_container(load_group(g, option), resolve=True)
    return out


def scene_names(env_cfg: Mapping, split: str) -> list[str]:
    """The ``env`` group's ``train`` or ``test`` scenes (tracks, maps, ...)."""
    return _problem(env_cfg).scene_names(split)


def make_scenes(names: Sequence[str] | str, env_cfg: Mapping) -> list:
    """Scenes by name (tracks for path tracking, maps for navigation, ...)."""
    return _problem(env_cfg).load_scenes(names)


def make_solver(solver_cfg: Mapping, env_cfg: Mapping, seed: int | None = None,
                **overrides: Any) -> Solver:
    """The fast MPC solver of the ``solver`` / ``env`` groups (``overrides``: solver keys)."""
    return _problem(env_cfg, solver_cfg).make_solver(seed=seed, **overrides)


def make_expert_solver(solver_cfg: Mapping, env_cfg: Mapping, expert_cfg: Mapping,
                       seed: int | None = None) -> Solver:
    """The expert (data and DAgger labels) of the ``expert`` group."""
    return _problem(env_cfg, solver_cfg, expert_cfg).make_expert(seed=seed)


def make_plant(env_cfg: Mapping, scenes: Sequence[Any], seed: int | None = None,
               solver_cfg: Mapping | None = None, **overrides: Any) -> EnvBase:
    """The plant (action = control); ``overrides`` are env keys."""
    return _problem(env_cfg, solver_cfg).make_plant(scenes, seed=seed, **overrides)


def make_env(env_cfg: Mapping, solver_cfg: Mapping, scenes: Sequence[Any],
             seed: int | None = None, solver: Solver | None = None,
             **env_overrides: Any) -> TransformedEnv:
    """The plant wrapped in the MPC transform: action = the solver's initial guess."""
    return _problem(env_cfg, solver_cfg).make_env(scenes, seed=seed, solver=solver, **env_overrides)
