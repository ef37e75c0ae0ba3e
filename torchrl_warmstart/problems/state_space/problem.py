"""A problem in a few callables: the :class:`StateSpaceProblem` base, for MPPI and COBYLA.

A user writes, as in ``pytorch_mppi``, a batched per-step ``step(x, u, p) -> x_next`` and
``running_cost(x, u, p)`` (plain functions of arrays: ``x[..., i]`` indexing, arithmetic
and :mod:`~torchrl_warmstart.problems.state_space.ops`), names the states, the controls
and the scene parameters (their values: the env group's), gives an initial-state sampler
and when an episode succeeds (and fails). Everything else is built here from the ``env``,
``solver`` and ``expert`` groups: the plant env (:class:`~torchrl_warmstart.problems.state_space.env.StateSpaceEnv`),
the solver (``solver.name: mppi`` or ``cobyla``, on the same callables), the expert, the
query codec, the differentiable plan cost, the portfolio (``solver.portfolio``), the
records, the summary rows and the report table (``docs/bring_your_own_problem.md``).

Config keys:

- ``env``: ``name``, ``scenes`` (``{name: {param: value}}``), ``train_scenes``,
  ``test_scenes``, ``u_max`` (one bound per control), and any parameter name (its value
  for every scene); optional, with the values of :data:`ENV_DEFAULTS`: ``noise_std``,
  ``hold_steps``, ``max_steps``, ``random_start``;
- ``solver``: ``name`` (``mppi`` | ``cobyla``), ``horizon``, ``weights`` (one per
  ``cost_terms``), ``reward_mode``, ``portfolio``, ``portfolio_guard``, and the solver's
  own arguments (:data:`SOLVER_KEYS`, read from the solver's signature; MPPI:
  ``num_samples``, ``iterations``, ``temperature``, ``noise_sigma``, ``perturbation_cost``,
  ``device``, ``seed``, ``fallback``, ``fallback_guard``; COBYLA: ``max_evals``, ``stop``,
  ``blocking``, ``backend``, ``rhobeg``, ``rhoend``);
- ``expert``: ``gate_threshold`` and the solver arguments it changes (its budget).
"""
from __future__ import annotations

import dataclasses
import functools
import inspect
import math
from typing import Any, ClassVar, Mapping, Sequence

import numpy as np
import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.data import Composite, Unbounded

from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.infra.scene_keys import SCENE_COLUMN
from torchrl_warmstart.mpc.cobyla import CobylaSolver
from torchrl_warmstart.mpc.mppi import MPPISolver
from torchrl_warmstart.mpc.portfolio import with_portfolio
from torchrl_warmstart.problems.base import Episode, Problem, ReportSpec, check_keys
from torchrl_warmstart.problems.state_space.env import StateSpaceEnv
from torchrl_warmstart.problems.state_space.model import (Callables, Scene, StateSpaceMPPIModel,
                                                          StateSpaceObjective, StateSpaceQuery,
                                                          params_type)

__all__ = ["StateSpaceProblem", "ENV_KEYS", "ENV_DEFAULTS", "SOLVER_KEYS"]

#: the generic ``env`` keys a problem's env group must give (plus its parameters, unless
#: :attr:`StateSpaceProblem.params` gives their defaults)
_ENV_REQUIRED = ("name", "scenes", "train_scenes", "test_scenes", "u_max")
#: the generic ``env`` keys it may leave out, and their values then (written once, here)
ENV_DEFAULTS = {"noise_std": 0.0, "hold_steps": 1, "max_steps": 200, "random_start": False}
#: the generic ``env`` keys (plus the problem's parameter names)
ENV_KEYS = _ENV_REQUIRED + tuple(ENV_DEFAULTS)
_COMMON = ("name", "horizon", "weights", "reward_mode", "portfolio", "portfolio_guard")
#: what the problem supplies to a solver (its callables, bounds, dtype): no config keys
_SUPPLIED = ("model", "dynamics", "rollout", "running_cost", "terminal_cost", "prepare",
             "quality", "u_max", "dtype", "objective")


def _arguments(solver: type) -> tuple[str, ...]:
    """The config keys of a solver: its constructor's arguments, less what the problem supplies."""
    return tuple(k for k in inspect.signature(solver).parameters if k not in _SUPPLIED)


#: the ``solver`` keys of each solver (``solver.name``): the common ones and the solver's
#: own arguments (its signature, where each default is written)
SOLVER_KEYS = {
    "mppi": tuple(dict.fromkeys(_COMMON + _arguments(MPPISolver))),
    "cobyla": _COMMON + _arguments(CobylaSolver),
}
_BUDGET = {"mppi": "num_samples", "cobyla": "max_evals"}


class _PlanCost(nn.Module):
    """The solver's cost of a guess, in torch from the same callables (clipped to the bounds)."""

    def __init__(self, model: StateSpaceMPPIModel, u_max: np.ndarray, decode, dtype) -> None:
        super().__init__()
        self.model, self.decode, self.dtype = model, decode, dtype
        self.register_buffer("u_max", torch.as_tensor(u_max, dtype=dtype))

    def forward(self, query: TensorDictBase, plan: torch.Tensor):
        from torchrl_warmstart.mpc.plan_cost import query_rows

        u = plan.to(self.dtype)
        u = torch.maximum(torch.minimum(u, self.u_max), -self.u_max)
        c, q = self.model.assess_batch([self.decode(r) for r in query_rows(query)], u)
        return c.to(plan.dtype), q.to(plan.dtype)


class StateSpaceProblem(Problem):
    """A problem given as callables; subclass it, set the names and write the callables.

    Class attributes (besides :class:`~torchrl_warmstart.problems.base.Problem`'s ``name``,
    ``default_env_group``, ``default_solver_group``, ``control_names``):
        state_names: one name per state (records, noise, the ``"state"`` entry).
        params: the scene parameters (``p.<name>`` in the callables): their names, each
            value then given by the env group (at its top level, or in each scene), or
            ``{name: default}``.
        cost_terms: names of the terms a tuple-valued ``running_cost`` returns (weighted
            by ``solver.weights``); ``()``: it returns the total.
        noise_on: the states that get ``env.noise_std`` Gaussian noise per plant step.
        signal_names: extra per-step quantities of :meth:`signals` (entries, records,
            summary means, the report's quality: the first).
        goal_name / success_name / failure_name: the plant's flags (this step's
            :meth:`succeeded`; the episode's success; its failure).
        success_at_timeout: an episode succeeds by lasting ``max_steps`` without failing
            (tracking), instead of by holding :meth:`succeeded`; the effort reward's
            ``tracking_key`` is then the first signal unless the class sets one.
        report: :class:`~torchrl_warmstart.problems.base.ReportSpec` fields to change.

    Callables (``staticmethod``\\ s, compiled by numba for COBYLA): :meth:`step`,
    :meth:`running_cost`, optionally ``terminal_cost(x, p)`` and ``quality(x, u, p)``.
    Methods: :meth:`initial_state`, :meth:`succeeded`, optionally :meth:`failed`,
    :meth:`observe`, :meth:`signals`.
    """

    state_names: ClassVar[tuple[str, ...]] = ()
    params: ClassVar[Sequence[str] | Mapping[str, float]] = ()
    cost_terms: ClassVar[tuple[str, ...]] = ()
    noise_on: ClassVar[tuple[str, ...]] = ()
    signal_names: ClassVar[tuple[str, ...]] = ()
    goal_name: ClassVar[str] = "at_goal"
    success_name: ClassVar[str] = "success"
    failure_name: ClassVar[str] = "failure"
    success_at_timeout: ClassVar[bool] = False
    default_reward_mode = "plant"
    report: ClassVar[Mapping[str, Any]] = {}
    terminal_cost: ClassVar[Any] = None
    quality: ClassVar[Any] = None
    plan_cost_kind = "model"

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if not cls.state_names:
            return
        cls.Params = params_type(cls, tuple(cls.params))
        cls.param_defaults = dict(cls.params) if isinstance(cls.params, Mapping) else {}
        cls.success_key = cls.success_name
        cls.has_failure = cls.failed is not StateSpaceProblem.failed
        cls.failure_key = cls.failure_name if cls.has_failure else None
        cls.record_fields = ("step", *cls.state_names, *cls.control_names, *cls.signal_names,
                             "reward", "n_evals", "solve_time", "policy_time", "plan_quality")
        cls.default_env_group = cls.default_env_group or cls.name
        if cls.success_at_timeout and cls.signal_names and cls.tracking_key is None \
                and "tracking_key" not in cls.__dict__:
            cls.tracking_key = cls.signal_names[0]

    # ------------------------------------------------------------------ the callables
    @staticmethod
    def step(x, u, p):
        """``x_next[..., n]`` from ``x[..., n]``, ``u[..., m]`` and the scene's params ``p``."""
        raise NotImplementedError("a StateSpaceProblem defines step(x, u, p)")

    @staticmethod
    def running_cost(x, u, p):
        """The cost ``[...]`` of control ``u`` and the state ``x`` it led to (or a tuple of
        :attr:`cost_terms`)."""
        raise NotImplementedError("a StateSpaceProblem defines running_cost(x, u, p)")

    def initial_state(self, rng: np.random.Generator, p: Any, random: bool) -> Sequence[float]:
        """An episode's start: ``random`` (expert data, fine-tuning) or the evaluation start."""
        raise NotImplementedError(f"{type(self).__name__} defines initial_state(rng, p, random)")

    def succeeded(self, x: np.ndarray, p: Any) -> bool:
        """The goal predicate of one state (success once held ``env.hold_steps`` steps)."""
        return False

    def failed(self, x: np.ndarray, p: Any) -> bool:
        """Ends the episode as a failure (optional)."""
        return False

    def observe(self, x: np.ndarray, u_last: np.ndarray, p: Any) -> Sequence[float]:
        """The policy's observation (default: the state)."""
        return x

    def signals(self, x: np.ndarray, p: Any) -> Sequence[float]:
        """One value per :attr:`signal_names` for the state ``x``."""
        return ()

    def callables(self) -> Callables:
        """The callables and the solver's cost weights, as the rollouts take them."""
        cls = type(self)
        return Callables(cls.step, cls.running_cost, cls.terminal_cost, cls.quality,
                         self.cost_weights())

    def cost_weights(self, solver_cfg: Mapping | None = None) -> tuple[float, ...]:
        w = dict((solver_cfg if solver_cfg is not None else self.solver_cfg).get("weights") or {})
        check_keys(w, self.cost_terms, "solver.weights")
        return tuple(float(w.get(k, 1.0)) for k in self.cost_terms)

    # ------------------------------------------------------------------ config
    def solver_kind(self, cfg: Mapping | None = None) -> str:
        kind = str((cfg if cfg is not None else self.solver_cfg).get("name") or "mppi")
        if kind not in SOLVER_KEYS:
            raise ConfigError(f"solver.name={kind!r}: a state-space problem is solved by one of "
                              f"{sorted(SOLVER_KEYS)}; {self.solver_fix()}")
        return kind

    def validate(self) -> None:
        check_keys(self.env_cfg, ENV_KEYS + tuple(self.params), "env")
        for name, preset in (self.env_cfg.get("scenes") or {}).items():
            check_keys(preset or {}, tuple(self.params), f"env.scenes.{name}")
        kind = self.solver_kind()
        check_keys(self.solver_cfg, SOLVER_KEYS[kind], "solver")
        check_keys(self.expert_cfg, SOLVER_KEYS[kind] + ("gate_threshold",), "expert")
        u_max = self.u_max()
        if len(u_max) != len(self.control_names) or min(u_max) <= 0:
            raise ConfigError(f"env.u_max={u_max} must be {len(self.control_names)} positive "
                              f"bound(s), one per control {list(self.control_names)}")
        super().validate()

    def u_max(self) -> list[float]:
        u = self.env_cfg.get("u_max")
        if u is None:
            raise ConfigError(f"env.u_max is missing: one bound per control {list(self.control_names)}")
        return [float(v) for v in ([u] if isinstance(u, (int, float)) else u)]

    # ------------------------------------------------------------------ scenes
    def scene_names(self, split: str) -> list[str]:
        if split not in ("train", "test"):
            raise ConfigError(f"split={split!r}; use 'train' or 'test'")
        names = self.env_cfg.get(f"{split}_scenes")
        if isinstance(names, str) or not names:
            raise ConfigError(f"env.{split}_scenes={names!r} must be a non-empty list of scene "
                              f"names; env.scenes defines {sorted(self.env_cfg.get('scenes') or {})}")
        return [str(n) for n in names]

    def load_scene(self, name: str) -> Scene:
        presets = self.env_cfg.get("scenes") or {}
        if name not in presets:
            raise ConfigError(f"unknown {self.scene_word} {name!r}; env.scenes defines "
                              f"{sorted(presets)} (add a preset there)")
        values = {**self.param_defaults,
                  **{k: v for k, v in self.env_cfg.items() if k in self.params},
                  **(presets[name] or {})}
        missing = [k for k in self.params if k not in values]
        if missing:
            raise ConfigError(f"{self.scene_word} {name!r} has no value of the parameter(s) "
                              f"{missing}: set them in env.scenes.{name}, or for every scene at "
                              f"the env group's top level ({missing[0]}: ...)")
        return Scene(str(name), self.Params(**{k: float(v) for k, v in values.items()}))

    # ------------------------------------------------------------------ solvers and envs
    def make_solver(self, budget: int | None = None, seed: int | None = None,
                    **overrides: Any):
        """The MPC on the callables (``solver.name``); ``budget``: MPPI's ``num_samples``,
        COBYLA's ``max_evals``; ``seed``: MPPI's generator unless ``solver.seed`` is set."""
        s = {**self.solver_cfg, **overrides}
        kind = self.solver_kind(s)
        check_keys(s, SOLVER_KEYS[kind], "solver")
        if budget is not None:
            s[_BUDGET[kind]] = int(budget)
        portfolio, guard = s.pop("portfolio", None), s.pop("portfolio_guard", None)
        fns = self.callables()._replace(weights=self.cost_weights(s))
        for k in ("name", "weights", "reward_mode"):
            s.pop(k, None)
        try:
            if kind == "mppi":
                if s.get("seed") is None:
                    s["seed"] = seed
                if s.get("noise_sigma") is not None:
                    sigma = s["noise_sigma"]
                    s["noise_sigma"] = [float(v) for v in ([sigma] if isinstance(sigma, (int, float))
                                                           else sigma)]
                solver = MPPISolver(StateSpaceMPPIModel(fns, self.cost_terms), u_max=self.u_max(), **s)
            else:
                objective = StateSpaceObjective(fns, int(s.pop("horizon", 15)), self.u_max())
                solver = CobylaSolver(objective, **s)
            return with_portfolio(solver, portfolio, guard)
        except (ValueError, TypeError) as err:
            raise ConfigError(f"solver config ({kind}): {err}") from err

    def make_expert(self, seed: int | None = None):
        """The ``solver`` group with the ``expert`` group on top (no portfolio; COBYLA: no
        stop rule)."""
        x = {k: v for k, v in self.expert_cfg.items() if k not in ("name", "gate_threshold")}
        if self.solver_kind() == "cobyla":
            x.setdefault("stop", None)
        return self.make_solver(seed=seed, portfolio=None, portfolio_guard=None, **x)

    def make_plant(self, scenes: Sequence[Scene], seed: int | None = None, solver=None,
                   **overrides: Any) -> StateSpaceEnv:
        e = {**self.env_cfg, **overrides}
        check_keys(e, ENV_KEYS + tuple(self.params), "env")
        e = {**ENV_DEFAULTS, **{k: v for k, v in e.items() if v is not None}}  # null: the default
        try:
            return StateSpaceEnv(self, list(scenes), self.u_max(), noise_std=float(e["noise_std"]),
                                 hold_steps=int(e["hold_steps"]), max_steps=int(e["max_steps"]),
                                 random_start=bool(e["random_start"]), seed=seed)
        except ValueError as err:
            raise ConfigError(f"env config: {err}") from err

    # ------------------------------------------------------------------ episodes
    def begin_episode(self, env, seed: int, start: int = 0) -> None:
        env.set_seed(seed)
        solver = env.transform.solver
        if callable(getattr(solver, "reseed", None)):
            solver.reseed(seed)

    def records(self, rollout: TensorDictBase) -> dict[str, np.ndarray]:
        nxt, n = rollout.get("next"), rollout.batch_size[0]
        s = nxt.get("state").double().numpy()
        u = nxt.get(("mpc", "solution"))[:, 0].double().numpy()
        return {**self.solver_records(rollout, "plan_quality"),
                **{k: s[:, i] for i, k in enumerate(self.state_names)},
                **{k: u[:, i] for i, k in enumerate(self.control_names)},
                **{k: self.column(nxt, k, n) for k in (*self.signal_names, "reward")}}

    def summarize(self, episode: Episode) -> dict:
        r = episode.records
        dt = self.load_scenes([episode.meta[SCENE_COLUMN]])[0].params._asdict().get("dt") \
            if SCENE_COLUMN in episode.meta and "dt" in self.params else None
        row = {**self.generic_summary(episode), self.success_name: episode.success,
               "time_to_success_s": (episode.steps * dt if episode.success and dt else None),
               "return": float(r["reward"].sum()),
               "plan_quality_mean": float(r["plan_quality"].mean())}
        for k in self.signal_names:
            row[f"{k}_mean"] = float(np.abs(r[k]).mean())
            row[f"final_{k}"] = float(abs(r[k][-1]))
        row.update({f"{k}_std": float(r[k].std()) for k in self.control_names})
        return row

    def aggregate(self, rows: Sequence[dict]) -> list[dict]:
        """The generic aggregate, with the success rate and the mean time to success over the
        episodes that got there."""
        out = super().aggregate(rows)  # one row per job, in rows_by_job's order
        for a, (_, rs) in zip(out, self.rows_by_job(rows), strict=True):
            times = [r["time_to_success_s"] for r in rs
                     if r["success"] and r.get("time_to_success_s") is not None]
            a.pop("time_to_success_s", None)
            a["success_rate"] = a["success"] / a["episodes"]
            a["time_to_success_s_mean"] = float(np.mean(times)) if times else None
        return out

    def eval_metrics(self, a: Mapping) -> dict[str, float]:
        out = {"success_rate": a["success_rate"], "solve_time_ms": a["solve_time_ms_mean"],
               "return": a["return"], "n_evals": a["n_evals_mean"],
               "time_to_success_s": a["time_to_success_s_mean"] or math.nan}
        out.update({k: a[f"{k}_mean"] for k in self.signal_names})
        return out

    def log_line(self, a: Mapping) -> str:
        signals = ", ".join(f"mean |{k}| {a[f'{k}_mean']:.3f}" for k in self.signal_names)
        return (f"{a[SCENE_COLUMN]:<10} {a['method']:<9} cap {a['cap']:>4}: {self.success_name} "
                f"{a['success']}/{a['episodes']}, {a['steps']:.0f} steps, "
                f"{a['n_evals_mean']:.1f} evals, {a['solve_time_ms_mean']:.2f} ms/step"
                + (f", {signals}" if signals else ""))

    def step_metrics(self, next_td: TensorDictBase) -> dict[str, float]:
        out = {k: float(next_td.get(k).abs().mean()) for k in self.signal_names}
        out[f"{self.goal_name}_rate"] = float(next_td.get(self.goal_name).float().mean())
        out[self.success_name] = float(next_td.get(self.success_name).float().sum())
        return out

    def expert_entries(self, rollout: TensorDictBase) -> dict[str, Any]:
        n = rollout.batch_size[0]
        return {k: rollout.get(k).float().reshape(n, 1) for k in self.signal_names}

    # ------------------------------------------------------------------ queries, plan cost
    def query_spec(self) -> Composite:
        """``state`` (n, float64) and ``scene`` (1, int64: an index into the scenes)."""
        return Composite(state=Unbounded(shape=(len(self.state_names),), dtype=torch.float64),
                         scene=Unbounded(shape=(1,), dtype=torch.int64), shape=())

    def encode_query(self, query: StateSpaceQuery, scenes: Sequence[Scene]) -> dict[str, torch.Tensor]:
        try:
            idx = list(scenes).index(query.scene)
        except ValueError:
            raise ValueError(f"{self.scene_word} {query.scene.name!r} is not among the plan "
                             f"cost's scenes {[s.name for s in scenes]}") from None
        return {"state": torch.as_tensor(np.asarray(query.state, dtype=np.float64)),
                "scene": torch.tensor([idx], dtype=torch.int64)}

    def decode_query(self, row: Mapping[str, np.ndarray], scenes: Sequence[Scene]) -> StateSpaceQuery:
        return StateSpaceQuery(np.asarray(row["state"], dtype=np.float64),
                               scenes[int(np.asarray(row["scene"]).reshape(-1)[0])])

    def plan_cost(self, scene_names: Sequence[str] | None = None,
                  dtype: torch.dtype | None = None) -> nn.Module:
        """The solver's cost of a guess as a torch module from the same callables (MPPI: its
        own model and dtype; COBYLA: float64, its first evaluation; COBYLA with move
        blocking: the finite-difference fallback, which projects the guess on the knots)."""
        scenes = self.load_scenes(list(scene_names or self.scene_names("train")))
        decode = functools.partial(self.decode_query, scenes=scenes)
        solver = self.make_solver(portfolio=None, portfolio_guard=None)
        if self.solver_kind() == "mppi":
            from torchrl_warmstart.mpc.plan_cost import MPPIPlanCost

            return MPPIPlanCost(solver, decode)
        if getattr(solver, "blocking", None) is not None:
            return super().plan_cost(scene_names, dtype)
        return _PlanCost(StateSpaceMPPIModel(solver.objective.fns, self.cost_terms),
                         solver.u_scale, decode, torch.float64)

    # ------------------------------------------------------------------ report
    @classmethod
    def report_spec(cls) -> ReportSpec:
        """Successes (``success_name``), steps, the signals' means, the controls' spread, time
        and evaluations; the first signal is the episode's quality. ``report`` changes fields."""
        sig = tuple(f"{k}_mean" for k in cls.signal_names)
        spec = ReportSpec(
            title=cls.name.replace("_", " "), table_prefix=cls.name,
            metrics=("steps", *sig, *(f"{c}_std" for c in cls.control_names),
                     "solve_time_ms_mean", "n_evals_mean"),
            compare_metrics=("steps", *sig[:1], "solve_time_ms_mean", "n_evals_mean"),
            done_key=cls.success_name, done_column=cls.goal_name if not cls.success_at_timeout
            else cls.success_name, digits={"steps": 1},
            quality=sig[0] if sig else "plan_quality_mean",
            quality_label=f"mean |{cls.signal_names[0]}|" if sig else "mean plan quality")
        return dataclasses.replace(spec, **cls.report)
