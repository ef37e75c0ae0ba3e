"""The defining half of a :class:`~torchrl_warmstart.problems.base.Problem`: the MPC
problem itself.

:class:`ProblemDefinition` owns the config groups (``env``, ``solver``, ``expert``) and
their validation, the scenes, the plant, the solver and expert factories, the MPC
transform's reward, the DAgger gate's threshold, the episodes' seeding and starts, the
query codec and plan cost of its expert data, and how an episode ended
(:meth:`~ProblemDefinition.outcome`). What runs MPC (the episode runner, the episode
drivers, expert data, fine-tuning envs) calls these methods. The half that reports
(records, summary rows, report spec) is
:class:`~torchrl_warmstart.problems.reporting.ProblemReporting`.

Examples:
    >>> check_keys({"horizon": 25}, ["horizon", "max_evals"], "solver")  # None: all known
    >>> sorted(ProblemDefinition.__abstractmethods__)
    ['load_scene', 'make_expert', 'make_plant', 'make_solver', 'scene_names']
"""
from __future__ import annotations

import functools
import importlib
import math
from abc import ABC, abstractmethod
from typing import Any, Callable, ClassVar, Mapping, Sequence

import numpy as np
import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.data import Composite
from torchrl.envs import EnvBase, TransformedEnv

from torchrl_warmstart.envs.mpc_transform import MPCTransform
from torchrl_warmstart.infra.errors import ConfigError, UnknownKeysError
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.mpc.portfolio import PortfolioSolver, with_portfolio
from torchrl_warmstart.mpc.solver import Solver
from torchrl_warmstart.problems.reporting import Episode

__all__ = ["ProblemDefinition", "to_dict", "check_keys", "holds_portfolio"]

log = get_logger(__name__)


def to_dict(cfg: Any) -> dict:
    """A plain (resolved) dict of a config group: DictConfig, dataclass or mapping.

    Examples:
        >>> to_dict({"a": 1})
        {'a': 1}
    """
    if cfg is None:
        return {}
    try:
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):
            return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    except ImportError:  # pragma: no cover - omegaconf is a dependency
        pass
    if hasattr(cfg, "__dataclass_fields__"):
        from dataclasses import asdict

        return asdict(cfg)
    return dict(cfg)


def check_keys(cfg: Mapping, allowed: Sequence[str], where: str) -> None:
    """Raises :class:`~torchrl_warmstart.infra.errors.UnknownKeysError` (a
    :class:`ConfigError`) naming the unknown keys of ``cfg`` and the allowed ones.

    Examples:
        >>> check_keys({"horizon": 25, "max_evls": 3}, ["horizon", "max_evals"], "solver")
        Traceback (most recent call last):
        ...
        torchrl_warmstart.infra.errors.UnknownKeysError: unknown key(s) ['max_evls'] in config group 'solver'; allowed keys: ['horizon', 'max_evals']
    """
    unknown = sorted(set(cfg) - set(allowed))
    if unknown:
        raise UnknownKeysError(f"unknown key(s) {unknown} in config group '{where}'; "
                               f"allowed keys: {sorted(allowed)}", where, unknown, allowed)



def holds_portfolio(solver: Any, depth: int = 16) -> bool:
    """Whether ``solver`` is a :class:`~torchrl_warmstart.mpc.portfolio.PortfolioSolver` or
    wraps one (through the ``solver`` attribute of its wrappers).

    Examples:
        >>> from types import SimpleNamespace
        >>> holds_portfolio(SimpleNamespace(solver=SimpleNamespace()))
        False
    """
    for _ in range(depth):
        if isinstance(solver, PortfolioSolver):
            return True
        solver = solver.__dict__.get("solver") if hasattr(solver, "__dict__") else None
        if solver is None:
            return False
    return False


def _applying_portfolio(make_solver: Callable) -> Callable:
    """``make_solver`` that also applies ``solver.portfolio`` when the problem's own did not.

    The portfolio (``solver.portfolio`` / ``solver.portfolio_guard``, or the same keys
    passed as overrides, ``portfolio=None`` turning it off) is a library option: a problem
    whose ``make_solver`` does not wrap its solver with
    :func:`~torchrl_warmstart.mpc.portfolio.with_portfolio` gets it wrapped here (said once
    per class), one that does is left as it is.
    """

    @functools.wraps(make_solver)
    def wrapped(self, budget: int | None = None, seed: int | None = None, **overrides: Any):
        solver = make_solver(self, budget=budget, seed=seed, **overrides)
        cfg = self.solver_cfg
        candidates = overrides["portfolio"] if "portfolio" in overrides else cfg.get("portfolio")
        guard = overrides["portfolio_guard"] if "portfolio_guard" in overrides \
            else cfg.get("portfolio_guard")
        if (not candidates and guard is None) or holds_portfolio(solver):
            return solver
        try:
            out = with_portfolio(solver, candidates, guard)
        except (TypeError, ValueError) as err:
            raise ConfigError(f"{err} ({type(self).__name__}.make_solver does not apply "
                              "solver.portfolio itself, so the library wraps its solver)") from err
        cls = type(self)
        if out is not solver and not cls.__dict__.get("_portfolio_said", False):
            cls._portfolio_said = True
            log.info("%s.make_solver does not apply solver.portfolio=%s: its solver is wrapped "
                     "in the library's PortfolioSolver", cls.__name__, list(candidates))
        return out

    wrapped._applies_portfolio = True  # type: ignore[attr-defined]
    return wrapped


class ProblemDefinition(ABC):
    """An MPC problem: its config groups, scenes, plant, solver, expert and episodes.

    Subclasses set the class attributes and implement the abstract methods (the scenes and
    the three factories); everything else has a generic default.
    :class:`~torchrl_warmstart.problems.base.Problem` is this and
    :class:`~torchrl_warmstart.problems.reporting.ProblemReporting` at once.

    Class attributes:
        name: the registry key, equal to the ``env`` group's ``name``.
        default_env_group: its ``conf/env`` option (the report's default splits).
        scene_word: what a scene is called in messages ("track", "map").
        quality_unit: the unit of :attr:`SolveResult.quality
            <torchrl_warmstart.mpc.solver.SolveResult.quality>` (docs and logs).
        success_key / failure_key: the plant's outcome entries (``next`` of the last
            step); ``failure_key=None``: a terminated episode that did not succeed failed.
        default_solver_group: its ``conf/solver`` option: what ``env=<its env group>``
            brings when no ``solver=`` is given (the env group declares it in its defaults
            list, ``override /solver@_global_.solver: <option>``; tests/config check that the
            two agree), and what scene-only uses and the Python API take when no solver
            group is passed.
        solver_groups: further ``conf/solver`` options it is solved with (named, with the
            default, when a solver group that does not fit is refused); the first is the
            ``default_solver_group`` when the class names none.
        default_reward_mode: the MPC transform's reward when ``solver.reward_mode`` is unset.
        tracking_key: the plant entry whose magnitude the effort reward adds as its
            tracking term (``None``: effort only).
        control_names: the names of the ``m`` controls (exports, records, docs).
        plan_cost_kind / query_codec: how :meth:`plan_cost` is computed and where the
            query codec lives (below).

    Args:
        env: the ``env`` group (its ``name`` selects the problem).
        solver: the ``solver`` group.
        expert: the ``expert`` group (the expert of Algorithm 1 and the DAgger labeller).

    Examples:
        >>> from torchrl_warmstart.problems.registry import get_problem_class
        >>> issubclass(get_problem_class("pendulum"), ProblemDefinition)
        True
    """

    name: ClassVar[str] = ""
    default_env_group: ClassVar[str] = ""
    scene_word: ClassVar[str] = "scene"
    quality_unit: ClassVar[str] = ""
    success_key: ClassVar[str] = "success"
    failure_key: ClassVar[str | None] = None
    default_solver_group: ClassVar[str] = ""
    solver_groups: ClassVar[tuple[str, ...]] = ()
    default_reward_mode: ClassVar[str] = "time"
    tracking_key: ClassVar[str | None] = None
    control_names: ClassVar[tuple[str, ...]] = ()

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if not cls.default_solver_group and cls.solver_groups:
            cls.default_solver_group = cls.solver_groups[0]
        own = cls.__dict__.get("make_solver")
        if callable(own) and not getattr(own, "_applies_portfolio", False) \
                and not getattr(own, "__isabstractmethod__", False):
            cls.make_solver = _applying_portfolio(own)  # solver.portfolio works for every problem

    def __init__(self, env: Mapping, solver: Mapping, expert: Mapping | None = None) -> None:
        self.env_cfg = to_dict(env)
        # an env file read as is (OmegaConf.load) keeps its Hydra defaults list, the
        # declaration of its solver group: not an env key
        self.env_cfg.pop("defaults", None)
        self.solver_cfg = to_dict(solver)
        self.expert_cfg = to_dict(expert)
        self._scene_cache: dict[str, Any] = {}
        try:
            self.validate()
        except UnknownKeysError as err:
            group = err.group.split(".")[0]
            if group not in ("solver", "expert") or err.typos_only():
                raise
            raise UnknownKeysError(f"{err}. These keys are not the {self.name} problem's (nor "
                                   f"typos of them): {group}= names another problem's {group} "
                                   f"group; {self.solver_fix(group)}", err.group, err.unknown,
                                   err.allowed) from err

    @classmethod
    def solver_options(cls) -> tuple[str, ...]:
        """The ``conf/solver`` options this problem is solved with, its default first.

        Examples:
            >>> from torchrl_warmstart.problems.registry import get_problem_class
            >>> get_problem_class("pendulum").solver_options()
            ('pendulum_mppi',)
        """
        return tuple(o for o in dict.fromkeys((cls.default_solver_group, *cls.solver_groups)) if o)

    @classmethod
    def solver_fix(cls, group: str = "solver") -> str:
        """The fix a refusal of a solver (or expert) group that does not fit names.

        Examples:
            >>> from torchrl_warmstart.problems.registry import get_problem_class
            >>> get_problem_class("navigation").solver_fix()
            'use solver=mppi (env=nav brings solver=mppi when no solver= is given)'
        """
        options = cls.solver_options()
        env = cls.default_env_group or cls.name
        if not options:
            return (f"pass a {group} group of the {cls.name} problem ({group}=...; "
                    f"{cls.__name__}.default_solver_group names none)")
        listed = " or ".join(f"{group}={o}" for o in options)
        if group == "expert":  # train.yaml: expert=${solver}, the expert of the same name
            return (f"use {listed} (train takes the expert group named like the solver group "
                    "when no expert= is given)")
        return f"use {listed} (env={env} brings {group}={options[0]} when no {group}= is given)"

    # ------------------------------------------------------------------ validation
    def validate(self) -> None:
        """Checks the config groups; raises :class:`ConfigError` naming the key and the fix.

        The default builds one solver and the expert (their constructors validate).
        """
        self.make_solver()
        if self.expert_cfg:
            self.make_expert()

    def gate_threshold(self) -> float:
        """The DAgger gate's threshold on a guess's plan quality (``expert.gate_threshold``,
        in the problem's unit; ``inf``: never query)."""
        value = self.expert_cfg.get("gate_threshold")
        if value is None:
            return math.inf
        value = float(value)
        if not value >= 0:
            raise ConfigError(f"expert.gate_threshold={value} must be >= 0 ({self.quality_unit})")
        return value

    # ------------------------------------------------------------------ scenes
    @abstractmethod
    def scene_names(self, split: str) -> list[str]:
        """The ``"train"`` or ``"test"`` scene names of the ``env`` group."""

    @abstractmethod
    def load_scene(self, name: str) -> Any:
        """Loads one scene by name (raises :class:`ConfigError` naming it and the fix)."""

    def load_scenes(self, names: Sequence[str] | str) -> list:
        """Scenes by name (cached on this problem)."""
        if isinstance(names, str):
            names = [names]
        out = []
        for n in names:
            n = str(n)
            if n not in self._scene_cache:
                self._scene_cache[n] = self.load_scene(n)
            out.append(self._scene_cache[n])
        return out

    # ------------------------------------------------------------------ solvers and envs
    @abstractmethod
    def make_solver(self, budget: int | None = None, seed: int | None = None,
                    **overrides: Any) -> Solver:
        """The fast MPC solver; ``budget`` replaces its evaluation budget (the report's cap).

        ``solver.portfolio`` (and the ``portfolio`` / ``portfolio_guard`` overrides) is
        applied by the library when the returned solver holds no
        :class:`~torchrl_warmstart.mpc.portfolio.PortfolioSolver` (a subclass need not call
        :func:`~torchrl_warmstart.mpc.portfolio.with_portfolio`; the built-in ones do).
        """

    @abstractmethod
    def make_expert(self, seed: int | None = None) -> Solver:
        """The expert: data labels and DAgger labels alike (one rule for both)."""

    @abstractmethod
    def make_plant(self, scenes: Sequence[Any], seed: int | None = None,
                   solver: Solver | None = None, **overrides: Any) -> EnvBase:
        """The plant env (action = the control applied); ``overrides`` are env keys."""

    def reward_mode(self) -> str:
        """The MPC transform's reward mode (``solver.reward_mode`` or the problem's default)."""
        return str(self.solver_cfg.get("reward_mode") or self.default_reward_mode)

    def mpc_transform(self, solver: Solver) -> MPCTransform:
        """The MPC transform of ``solver`` with this problem's reward (mode and tracking term)."""
        return MPCTransform(solver, reward_mode=self.reward_mode(), tracking_key=self.tracking_key)

    def make_env(self, scenes: Sequence[Any], seed: int | None = None,
                 solver: Solver | None = None, **plant_overrides: Any) -> TransformedEnv:
        """The plant wrapped in the MPC transform: action = the solver's initial guess."""
        solver = solver if solver is not None else self.make_solver(seed=seed)
        plant = self.make_plant(scenes, seed=seed, solver=solver, **plant_overrides)
        return TransformedEnv(plant, self.mpc_transform(solver))

    def make_batched_env(self, scenes: Sequence[Any], num_envs: int, seed: int | None = None,
                         solver: Solver | None = None, **plant_overrides: Any) -> TransformedEnv:
        """``num_envs`` plants on ``scenes`` as one env of batch size ``[num_envs]`` under the
        MPC transform (:class:`~torchrl_warmstart.envs.batched_plant.BatchedPlantEnv`): the
        TorchRL loop's per-step cost is paid once for all of them. Element ``i`` is
        :meth:`make_env`'s env seeded with ``env.base_env.seeds[i]``, bit for bit.

        Examples:
            >>> from torchrl_warmstart.infra.config_files import load_group
            >>> from torchrl_warmstart.problems import make_problem
            >>> problem = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"))
            >>> env = problem.make_batched_env(problem.load_scenes(["generated_0"]), 4, seed=0,
            ...                                solver=problem.make_solver(budget=5))
            >>> env.rollout(3, break_when_any_done=False)["next", "mpc", "n_evals"].shape
            torch.Size([4, 3, 1])
        """
        from torchrl_warmstart.envs.batched_plant import BatchedPlantEnv

        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        solver = solver if solver is not None else self.make_solver(seed=seed)
        plants = [self.make_plant(scenes, seed=None, solver=solver, **plant_overrides)
                  for _ in range(int(num_envs))]
        env = TransformedEnv(BatchedPlantEnv(plants), self.mpc_transform(solver))
        if seed is not None:
            env.set_seed(seed)
        return env

    def expert_env(self, scene_index: int, seed: int, solver: Solver,
                   scene_names: Sequence[str]) -> TransformedEnv:
        """The env the expert drives for its data (random starts) on one training scene."""
        scenes = self.load_scenes(list(scene_names))
        return self.make_env([scenes[scene_index]], seed=seed, solver=solver, random_start=True)

    # ------------------------------------------------------------------ episodes
    def num_starts(self, scene: Any) -> int:
        """Distinct evaluation starts of a scene (one lap from the start line; each spawn)."""
        return 1

    def begin_episode(self, env: TransformedEnv, seed: int, start: int = 0) -> None:
        """Seeds everything an evaluation episode depends on and pins its start."""
        env.set_seed(seed)

    def controller_episode(self, env: TransformedEnv, warm_start: Any, max_steps: int | None,
                           progress: Callable[[float], None] | None, meta: dict | None
                           ) -> Episode | None:
        """The episode driven by the deployed
        :class:`~torchrl_warmstart.mpc.controller.WarmStartedMPC` instead of the TorchRL loop
        (the same records, bit for bit, and the controller's whole step as ``step_time``), or
        ``None`` where the problem has no such loop (then the runner uses the env).

        ``env`` is seeded already (:meth:`begin_episode`); ``warm_start`` is the policy's
        ``controller_warm_start()``.
        """
        return None

    def outcome(self, last_next: TensorDictBase) -> tuple[bool, bool, bool]:
        """``(success, failure, truncated_by_env)`` from the ``next`` entries of the last step."""
        success = bool(last_next.get(self.success_key))
        terminated = bool(last_next.get("terminated"))
        if self.failure_key is not None:
            failure = bool(last_next.get(self.failure_key))
        else:
            failure = terminated and not success
        return success, failure, bool(last_next.get("truncated"))

    # ------------------------------------------------------------------ expert data
    def expert_entries(self, rollout: TensorDictBase) -> dict[str, Any]:
        """Extra per-pair entries of the expert data (``(N, 1)`` tensors), e.g. the step's xte."""
        return {}

    # ------------------------------------------------------------------ plan cost
    #: how :meth:`plan_cost` is computed: ``"twin"`` (a torch twin of the compiled kernel),
    #: ``"model"`` (the solver's own torch model) or ``"finite_differences"`` (the kernel,
    #: differentiated numerically in the solver's variables)
    plan_cost_kind: ClassVar[str] = "finite_differences"

    #: the module (dotted path) holding this problem's ``query_spec()``,
    #: ``encode_query(query, scenes)`` and ``decode_query(row, scenes)``; ``None``: the
    #: problem does not describe its queries (override the three methods, or no plan cost)
    query_codec: ClassVar[str | None] = None

    def _codec(self, what: str) -> Any:
        if self.query_codec is None:
            raise NotImplementedError(f"{type(self).__name__} does not describe its MPC queries "
                                      f"({what}: set query_codec or override query_spec / "
                                      "encode_query / decode_query), so it has no plan cost; "
                                      "use loss.actor_objective=critic")
        return importlib.import_module(self.query_codec)

    def query_spec(self) -> Composite:
        """The spec of the ``"query"`` entries (:meth:`encode_query`) a plan cost reads."""
        return self._codec("query_spec").query_spec()

    def encode_query(self, query: Any, scenes: Sequence[Any]) -> dict[str, torch.Tensor]:
        """The solver query ``query`` (``plant.mpc_query()``) as unbatched tensors; its scene
        as an index into ``scenes``."""
        return self._codec("encode_query").encode_query(query, scenes)

    def decode_query(self, row: Mapping[str, np.ndarray], scenes: Sequence[Any]) -> Any:
        """The solver query of one row of encoded entries (the inverse of :meth:`encode_query`)."""
        return self._codec("decode_query").decode_query(row, scenes)

    def plan_cost(self, scene_names: Sequence[str] | None = None,
                  dtype: torch.dtype = torch.float32) -> nn.Module:
        """The solver's plan cost as a differentiable module: ``cost(query, plan) ->
        (cost, quality)`` for a batch of encoded queries (scenes indexed into
        ``scene_names``, default the training scenes) and guesses ``(B, H, m)``.

        The value is exactly what the solver evaluates first from that guess. The default
        is the finite-difference fallback
        (:class:`~torchrl_warmstart.mpc.plan_cost.FiniteDifferencePlanCost`); problems with
        a torch twin or a torch model override it (see :attr:`plan_cost_kind`).
        """
        import functools

        from torchrl_warmstart.mpc.plan_cost import FiniteDifferencePlanCost

        scenes = self.load_scenes(list(scene_names or self.scene_names("train")))
        return FiniteDifferencePlanCost(self.make_solver(portfolio=None),
                                        functools.partial(self.decode_query, scenes=scenes))

    def plan_queries(self, data: TensorDictBase, scene_names: Sequence[str] | None = None
                     ) -> TensorDictBase:
        """The ``"query"`` entries of expert data that lack them (data collected before the
        plant recorded queries): rebuilt from its stored entries where the problem can.

        Raises:
            KeyError: the problem cannot rebuild them (collect the data again).
        """
        if "query" in data.keys():
            return data
        raise KeyError(f"the expert data has no 'query' entries and {type(self).__name__} "
                       "cannot rebuild them; collect the data again")
