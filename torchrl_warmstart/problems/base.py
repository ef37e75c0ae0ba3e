"""The :class:`Problem` interface: everything that differs between MPC domains.

A problem owns its scenes (tracks, maps, ...), its plant env, its solver and expert
factories, the plan-quality measure its stop rule and DAgger gate compare with a
threshold (through :meth:`Solver.evaluate_plan
<torchrl_warmstart.mpc.solver.Solver.evaluate_plan>`), the per-step records and the
summary of an episode, the extra entries of its expert data and its report tables. The
rest of the library (the MPC transform, the episode runner, expert data, fine-tuning,
evaluation, the report) only calls these methods, so a new domain is a module of your
own, found from its config (``env.name=my_module:MyProblem``, see
:mod:`torchrl_warmstart.problems.registry`), with no edit to the library
(``docs/bring_your_own_problem.md``; ``examples/point_mass/`` is a complete one).

A problem is built from plain config dicts (the ``env``, ``solver`` and ``expert``
groups) and pickles cheaply, so its bound methods serve as env factories in worker
processes.
"""
from __future__ import annotations

import functools
import importlib
import math
from abc import ABC, abstractmethod
from collections import defaultdict
from dataclasses import dataclass, field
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
from torchrl_warmstart.infra.scene_keys import SCENE_COLUMN
from torchrl_warmstart.mpc.portfolio import PortfolioSolver, with_portfolio
from torchrl_warmstart.mpc.solver import Solver

__all__ = ["Problem", "Episode", "ReportSpec", "to_dict", "check_keys", "holds_portfolio",
           "SCENE_COLUMN"]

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


@dataclass
class Episode:
    """One finished episode: its per-step records and how it ended.

    Attributes:
        records: ``{field: array}`` for every field of the problem's ``record_fields``.
        success: the episode reached its goal (a lap completed, the goal disc reached).
        failure: it ended early for a failure (off the track, terminated on a hit).
        truncated: it was cut by the runner's ``max_steps`` (a segment evaluation) before
            the env ended it (an env time-out is neither a success nor a failure).
        meta: what it was (scene, method, cap, seed, start).
    """

    records: dict[str, np.ndarray]
    success: bool
    failure: bool
    truncated: bool
    meta: dict = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return int(len(next(iter(self.records.values())))) if self.records else 0

    @property
    def completed(self) -> bool:
        """Reached the goal, or drove its (cut) segment without failing."""
        return self.success or (self.truncated and not self.failure)


@dataclass(frozen=True)
class ReportSpec:
    """How the report shows a problem's episodes (plain data: the report builds the tables).

    Attributes:
        title: section title ("COBYLA path tracking").
        table_prefix: file prefix of its tables (``<prefix>_cap<K>.csv``).
        metrics: the table's metric columns (keys of the summary rows).
        compare_metrics: metrics of the paired comparisons.
        done_column: the column counting successes ("laps", "goals").
        done_key: the summary rows' success entry counted in ``done_column``.
        digits: decimals per metric in the table (default 2).
        cap_word: what a cap is ("evaluation cap", "samples K").
        pair_word: what a Wilcoxon pair is ("track x seed").
        split_names: names of the two splits.
        figures: ``"module:function"`` of ``f(runs, out_dir, suffix, opts) -> [Path]``, the
            figures of one experiment's runs (``None``: none).
        overview: ``"module:function"`` of ``f(runs, out_dir, opts) -> [Path]``, figures of
            all the problem's runs at once (``None``: none).
        done_key: the row entry of a success (``"lap_completed"``); a row's ``completed``
            (a cut segment driven without failing) counts instead where present.
        effort: the row entry the verdict compares first (``"n_evals_mean"``: evaluations
            per solve; MPPI's are its fixed samples, so it compares ``"steps"``).
        quality: the row entry of the episode's quality (lower is better; ``""``: none).
        quality_label: how the summary names it ("mean |xte| (m)").
        hits: the row entry of an episode's collisions (``"hit_steps"``; ``""``: none): the
            verdict weighs it right after the successes (hit-free episodes, then hit steps),
            and a start with more hits is never called better.
    """

    title: str
    table_prefix: str
    metrics: tuple[str, ...] = ("solve_time_ms_mean", "n_evals_mean")
    compare_metrics: tuple[str, ...] = ("solve_time_ms_mean", "n_evals_mean")
    done_column: str = "successes"
    done_key: str = "success"
    digits: Mapping[str, int] = field(default_factory=dict)
    cap_word: str = "cap"
    pair_word: str = "scene x seed"
    split_names: tuple[str, str] = ("train", "test")
    figures: str | None = None
    overview: str | None = None
    effort: str = "n_evals_mean"
    quality: str = ""
    quality_label: str = ""
    hits: str = ""


class Problem(ABC):
    """An MPC domain: scenes, plant, solver, expert, quality, records, report.

    Subclasses set the class attributes and implement the abstract methods; everything
    else has a generic default.

    Class attributes:
        name: the registry key, equal to the ``env`` group's ``name``.
        default_env_group: its ``conf/env`` option (the report's default splits).
        scene_word: what a scene is called in messages ("track", "map").
        quality_unit: the unit of :attr:`SolveResult.quality
            <torchrl_warmstart.mpc.solver.SolveResult.quality>` (docs and logs).
        success_key / failure_key: the plant's outcome entries (``next`` of the last
            step); ``failure_key=None``: a terminated episode that did not succeed failed.
        record_fields: the per-step records of an episode (CSV columns).
        records_dir: the evaluation's folder of per-episode records.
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

    Args:
        env: the ``env`` group (its ``name`` selects the problem).
        solver: the ``solver`` group.
        expert: the ``expert`` group (the expert of Algorithm 1 and the DAgger labeller).

    Examples:
        >>> from torchrl_warmstart.problems import make_problem
        >>> from torchrl_warmstart.config import load_group
        >>> p = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"),
        ...                  load_group("expert", "cobyla"))
        >>> p.name, p.make_solver(budget=50).max_evals
        ('path_tracking', 50)
    """

    name: ClassVar[str] = ""
    default_env_group: ClassVar[str] = ""
    scene_word: ClassVar[str] = "scene"
    quality_unit: ClassVar[str] = ""
    success_key: ClassVar[str] = "success"
    failure_key: ClassVar[str | None] = None
    record_fields: ClassVar[tuple[str, ...]] = ()
    records_dir: ClassVar[str] = "episodes"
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

    def episode_meta(self, start: int) -> dict:
        """What names a start in rows and file names (``{}`` for a single start)."""
        return {} if start == 0 else {"start": int(start)}

    def episode_figures(self, episodes: Mapping[tuple, Episode], scenes: Mapping[str, Any],
                        methods: Sequence[str], caps: Sequence[int], seeds: Sequence[int],
                        out) -> list:
        """Figures of an evaluation (``episodes`` keyed by (scene, method, cap, seed, start))."""
        return []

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

    @abstractmethod
    def records(self, rollout: TensorDictBase) -> dict[str, np.ndarray]:
        """Per-step records (float64 arrays, one per ``record_fields`` entry) of a rollout.

        :meth:`solver_records` gives the generic columns (step, evaluations, times, quality).
        """

    @staticmethod
    def column(td: TensorDictBase, key, n: int) -> np.ndarray:
        """``td[key]`` of a ``[n]`` rollout as a flat float64 array."""
        return td.get(key).reshape(n).double().numpy()

    @classmethod
    def solver_records(cls, rollout: TensorDictBase, quality_field: str = "quality"
                       ) -> dict[str, np.ndarray]:
        """The columns every problem records: ``step``, ``n_evals``, ``solve_time``,
        ``policy_time``, ``step_time`` (the step's reported time) and the plan quality
        (under ``quality_field``)."""
        nxt = rollout.get("next")
        n = rollout.batch_size[0]
        solve = cls.column(nxt, ("mpc", "solve_time"), n)
        policy = cls.column(rollout, "policy_time", n)
        return {"step": np.arange(n, dtype=np.float64),
                "n_evals": cls.column(nxt, ("mpc", "n_evals"), n),
                "solve_time": solve, "policy_time": policy,
                # the env's loop cannot time the controller's observation and query apart
                # from the plant's: its step is solve + inference
                "step_time": solve + policy,
                quality_field: cls.column(nxt, ("mpc", "quality"), n)}

    @staticmethod
    def timing_summary(records: Mapping[str, np.ndarray]) -> dict[str, float]:
        """Mean ms per step of the controller's whole step (what is reported: observation,
        warm start, query and solve, as a deployment pays it; where the episode ran through
        the TorchRL env, solve + inference), of each part, and the mean evaluations per
        solve."""
        if "step_time" in records:
            total = records["step_time"]
        else:  # records written before the controller's step was recorded
            total = records["solve_time"] + records["policy_time"]
        return {"solve_time_ms_mean": float(total.mean() * 1e3),
                "solver_time_ms_mean": float(records["solve_time"].mean() * 1e3),
                "policy_time_ms_mean": float(records["policy_time"].mean() * 1e3),
                "n_evals_mean": float(records["n_evals"].mean())}

    @abstractmethod
    def summarize(self, episode: Episode) -> dict:
        """One row of the evaluation summary (``episode.meta`` included); start from
        :meth:`generic_summary` to fit the generic report table."""

    def generic_summary(self, episode: Episode) -> dict:
        """The row entries every problem can give: ``episode.meta``, ``steps``, ``success``,
        ``failure``, ``completed`` and the :meth:`timing_summary` of its records."""
        return {**episode.meta, "steps": episode.steps, "success": episode.success,
                "failure": episode.failure, "completed": episode.completed,
                **self.timing_summary(episode.records)}

    def aggregate(self, rows: Sequence[dict]) -> list[dict]:
        """Mean over seeds (and starts) per (scene, method, cap): counts are summed."""
        groups: dict[tuple, list[dict]] = defaultdict(list)
        for r in rows:
            groups[(r[SCENE_COLUMN], r["method"], r["cap"])].append(r)
        out = []
        for (scene, method, cap), rs in sorted(groups.items()):
            row: dict[str, Any] = {SCENE_COLUMN: scene, "method": method, "cap": cap,
                                   "episodes": len(rs)}
            for k, v in rs[0].items():
                if k in row or k in ("seed", "spawn", "start", "problem"):
                    continue
                vals = [r.get(k) for r in rs]
                if all(isinstance(x, bool) for x in vals):
                    row[k] = int(sum(vals))
                elif all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in vals):
                    row[k] = float(np.mean(vals))
            out.append(row)
        return out

    def eval_metrics(self, aggregate_row: Mapping) -> dict[str, float]:
        """What the training run logs of one aggregate row (``eval/...`` dashboard)."""
        return {k: float(v) for k, v in aggregate_row.items()
                if isinstance(v, (int, float)) and not isinstance(v, bool)
                and k not in ("cap", "episodes") and math.isfinite(float(v))}

    def log_line(self, aggregate_row: Mapping) -> str:
        """One human-readable line of an aggregate row."""
        a = aggregate_row
        return (f"{a[SCENE_COLUMN]:<13} {a['method']:<9} cap {a['cap']:>4}: "
                f"{a.get('solve_time_ms_mean', float('nan')):6.2f} ms/step, "
                f"{a.get('success', 0)}/{a['episodes']} successes")

    def step_metrics(self, next_td: TensorDictBase) -> dict[str, float]:
        """Training-dashboard metrics of a batch of steps (``next`` entries), e.g. mean |xte|."""
        return {}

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

    # ------------------------------------------------------------------ report
    @classmethod
    def report_spec(cls) -> ReportSpec:
        """How the report tabulates this problem; the default is the generic table: successes
        (the rows' ``success``), solve time and evaluations, per scene and method (rows as
        :meth:`generic_summary` writes them)."""
        return ReportSpec(title=cls.name.replace("_", " "), table_prefix=cls.name)
