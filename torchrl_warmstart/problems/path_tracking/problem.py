"""Domain A: path tracking on race tracks with a COBYLA MPC (the paper's first domain).

Scenes are F1TENTH / generated tracks (:mod:`torchrl_warmstart.problems.path_tracking.tracks`),
the plant is
:class:`~torchrl_warmstart.problems.path_tracking.env.PathTrackingEnv`, the solver
:class:`~torchrl_warmstart.mpc.cobyla.CobylaSolver` on the path-tracking cost, the
expert the same solver from zeros with its stop rule off and a high cap. The plan
quality is the plan's accumulated ``|xte|`` (m); an episode is one lap.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from tensordict import TensorDictBase

from torchrl_warmstart.infra.config_files import group_declaration
from torchrl_warmstart.infra.errors import ConfigError, UnknownKeysError
from torchrl_warmstart.infra.scene_keys import SCENE_COLUMN
from torchrl_warmstart.mpc.cobyla import CobylaSolver
from torchrl_warmstart.mpc.portfolio import with_portfolio
from torchrl_warmstart.problems.base import Episode, Problem, ReportSpec, check_keys
from torchrl_warmstart.problems.path_tracking.cost import CostWeights, PathTrackingObjective
from torchrl_warmstart.problems.path_tracking.env import PathTrackingEnv
from torchrl_warmstart.problems.path_tracking.tracks.registry import get_track
from torchrl_warmstart.problems.path_tracking.tracks.track import Track
from torchrl_warmstart.problems.vehicle.plant import bicycle_params, bicycle_records

__all__ = ["PathTrackingProblem", "ENV_KEYS", "SOLVER_KEYS", "EXPERT_KEYS"]

#: the allowed ``env`` / ``solver`` / ``expert`` keys: those of the groups' declarations,
#: ``conf/env/f1tenth.yaml``, ``conf/solver/cobyla.yaml`` (its ``stop`` sub-group included)
#: and ``conf/expert/cobyla.yaml``
ENV_KEYS = tuple(group_declaration("env", "f1tenth"))
SOLVER_KEYS = tuple(group_declaration("solver", "cobyla"))
EXPERT_KEYS = tuple(group_declaration("expert", "cobyla"))


class PathTrackingProblem(Problem):
    """COBYLA path tracking on race tracks.

    Examples:
        >>> from torchrl_warmstart.infra.config_files import load_group
        >>> p = PathTrackingProblem(load_group("env", "f1tenth"), load_group("solver", "cobyla"),
        ...                         load_group("expert", "cobyla"))
        >>> env = p.make_env(p.load_scenes(["generated_0"]), seed=0)
        >>> env.action_spec.shape
        torch.Size([25, 2])
    """

    name = "path_tracking"
    default_env_group = "f1tenth"
    scene_word = "track"
    quality_unit = "m of accumulated plan |xte|"
    success_key = "lap_completed"
    records_dir = "laps"
    record_fields = ("step", "x", "y", "yaw", "v", "xte", "steer", "throttle", "n_evals",
                     "solve_time", "policy_time", "step_time", "early_stop", "plan_xte", "progress")
    default_solver_group = "cobyla"
    default_reward_mode = "time"
    tracking_key = "xte"
    control_names = ("steer", "throttle")

    def validate(self) -> None:
        # the solver group first: another problem's solver would list all its keys as unknown
        if self.solver_cfg.get("name", "cobyla") != "cobyla":
            raise ConfigError(f"solver={self.solver_cfg['name']} is not a path-tracking solver: "
                              f"it does not fit the {self.name} problem (env="
                              f"{self.default_env_group}), whose solver is COBYLA; "
                              f"{self.solver_fix()} and expert=cobyla, or the env of that "
                              "solver (e.g. env=nav for solver=mppi)")
        check_keys(self.env_cfg, ENV_KEYS, "env")
        check_keys(self.solver_cfg, SOLVER_KEYS, "solver")
        check_keys(self.expert_cfg, EXPERT_KEYS, "expert")
        mode = self.reward_mode()
        if mode not in ("time", "evals"):
            raise ConfigError(f"solver.reward_mode={mode!r}; use 'time' or 'evals'")
        super().validate()

    # ------------------------------------------------------------------ scenes
    def scene_names(self, split: str) -> list[str]:
        if split not in ("train", "test"):
            raise ConfigError(f"split={split!r}; use 'train' or 'test'")
        key = f"{split}_tracks"
        names = self.env_cfg.get(key)
        if names is None:
            raise ConfigError(f"env.{key} is missing")
        if isinstance(names, str):
            raise ConfigError(f"env.{key}={names!r} must be a list of track names, e.g. "
                              f"env.{key}=[{names}]")
        return [str(n) for n in names]

    def load_scene(self, name: str) -> Track:
        return get_track(name, self.env_cfg.get("track_dir"))

    # ------------------------------------------------------------------ solvers and envs
    def _solver(self, s: dict) -> CobylaSolver:
        e = self.env_cfg
        for key in ("horizon", "max_evals"):
            if key in s and int(s[key]) < 1:
                raise ConfigError(f"solver.{key}={s[key]} must be >= 1")
        for key in ("rhobeg", "rhoend"):  # COBYLA's trust radii, in units of the bounds
            v = s.get(key)
            if v is not None and not (isinstance(v, (int, float)) and not isinstance(v, bool)
                                      and 0 < float(v) < float("inf")):
                raise ConfigError(f"solver.{key}={v!r} must be a number > 0 (COBYLA's "
                                  f"{'initial' if key == 'rhobeg' else 'final'} trust radius, "
                                  "in units of the control bounds; rhobeg=0 stops every solve "
                                  "at its first simplex)")
        if s.get("rhobeg") is not None and s.get("rhoend") is not None \
                and float(s["rhoend"]) > float(s["rhobeg"]):
            raise ConfigError(f"solver.rhoend={s['rhoend']} must be <= solver.rhobeg="
                              f"{s['rhobeg']} (the trust radius only shrinks)")
        weights = s.get("weights") or {}
        unknown = sorted(set(weights) - set(CostWeights.__dataclass_fields__))
        if unknown:
            raise UnknownKeysError(f"unknown key(s) {unknown} in solver.weights; allowed: "
                                   f"{sorted(CostWeights.__dataclass_fields__)}",
                                   "solver.weights", unknown, CostWeights.__dataclass_fields__)
        try:
            objective = PathTrackingObjective(
                horizon=int(s["horizon"]), steer_max=float(e["steer_max"]),
                throttle_max=float(e["throttle_max"]), weights=CostWeights(**weights),
                params=bicycle_params(e), v_ref=float(s["v_ref"]),
                speed_profile=s.get("speed_profile"))
            blocking = s.get("blocking")
            solver = CobylaSolver(
                objective, max_evals=int(s["max_evals"]), stop=s.get("stop"),
                blocking=None if blocking is None else int(blocking),
                backend=str(s["backend"]), rhobeg=float(s["rhobeg"]), rhoend=float(s["rhoend"]))
            return self._with_stop_target(solver, s.get("stop"))
        except KeyError as err:
            raise ConfigError(f"solver.{err.args[0]} is missing (conf/solver/cobyla.yaml)") from err
        except (ValueError, ImportError) as err:
            raise ConfigError(f"solver config: {err}") from err

    def _with_stop_target(self, solver: CobylaSolver, stop: Any) -> Any:
        """Wraps ``solver`` so that each query carries the value head's target (near_target)."""
        from torchrl_warmstart.mpc.stop import NearTarget

        if not isinstance(solver.stop, NearTarget):
            return solver
        from torchrl_warmstart.mpc.targeted import StopTargetSolver
        from torchrl_warmstart.problems.path_tracking.value import load_value_head

        path = (stop or {}).get("value_head") if isinstance(stop, Mapping) else None
        if not path:
            raise ConfigError("solver.stop.rule=near_target needs solver.stop.value_head=PATH "
                              "(fit one: python -m torchrl_warmstart.fit_value_head "
                              "--out PATH)")
        p = Path(str(path)).expanduser()
        if not p.is_absolute() and not p.is_file():
            p = Path(__file__).resolve().parents[3] / p  # relative to the repository root
        key = str(p)
        cache = self.__dict__.setdefault("_value_heads", {})
        if key not in cache:
            cache[key] = load_value_head(p)
        return StopTargetSolver(solver, cache[key].target)

    def make_solver(self, budget: int | None = None, seed: int | None = None,
                    **overrides: Any) -> CobylaSolver:
        """The COBYLA MPC; ``budget`` is its evaluation cap (COBYLA is deterministic: no seed).

        With ``solver.portfolio`` (e.g. ``[guess, previous, zeros]``) it is wrapped in a
        :class:`~torchrl_warmstart.mpc.portfolio.PortfolioSolver` (never the expert).
        """
        s = dict(self.solver_cfg)
        s.update(overrides)
        if budget is not None:
            s["max_evals"] = int(budget)
        check_keys(s, SOLVER_KEYS, "solver")
        portfolio = s.pop("portfolio", None)
        guard = s.pop("portfolio_guard", None)
        try:
            return with_portfolio(self._solver(s), portfolio, guard)
        except ValueError as err:
            raise ConfigError(str(err)) from err

    def make_expert(self, seed: int | None = None) -> CobylaSolver:
        """The solver from zeros with the ``expert`` group's cap and stop rule (``expert.stop``,
        ``None``: none). Same formulation (move blocking) as the fast solver, so that its
        labels are plans the MPC can represent."""
        x = self.expert_cfg
        if "max_evals" not in x:
            raise ConfigError("expert.max_evals is missing (conf/expert/cobyla.yaml)")
        if isinstance(x["max_evals"], bool) or int(x["max_evals"]) < 1:
            raise ConfigError(f"expert.max_evals={x['max_evals']} must be >= 1 (the expert's "
                              "evaluation cap; the paper's expert uses hundreds)")
        rb = x.get("rhobeg")
        if rb is not None and (isinstance(rb, bool) or not isinstance(rb, (int, float))
                               or not 0 < float(rb) < float("inf")):
            raise ConfigError(f"expert.rhobeg={rb!r} must be a number > 0 (the expert's initial "
                              "trust radius, in units of the control bounds)")
        extra = {"rhobeg": float(x["rhobeg"])} if x.get("rhobeg") is not None else {}
        return self.make_solver(max_evals=int(x["max_evals"]), stop=x.get("stop"),
                                portfolio=None, portfolio_guard=None, **extra)

    def make_plant(self, scenes: Sequence[Track], seed: int | None = None, solver=None,
                   **overrides: Any) -> PathTrackingEnv:
        e = dict(self.env_cfg)
        e.update(overrides)
        check_keys(e, ENV_KEYS, "env")
        try:
            return PathTrackingEnv(
                list(scenes), params=bicycle_params(e), steer_max=float(e["steer_max"]),
                throttle_max=float(e["throttle_max"]), lookahead_points=int(e["lookahead_points"]),
                lookahead_spacing=float(e["lookahead_spacing"]),
                random_start=bool(e["random_start"]), v0=float(e["v0"]),
                max_steps=e.get("max_steps"), seed=seed)
        except KeyError as err:
            raise ConfigError(f"env.{err.args[0]} is missing (conf/env/f1tenth.yaml)") from err

    # ------------------------------------------------------------------ episodes
    def controller_episode(self, env, warm_start, max_steps, progress, meta) -> Episode:
        from torchrl_warmstart.problems.path_tracking.episode import controller_episode

        return controller_episode(env, warm_start, max_steps, progress, meta)

    def records(self, rollout: TensorDictBase) -> dict[str, np.ndarray]:
        nxt = rollout.get("next")
        n = rollout.batch_size[0]
        return {**self.solver_records(rollout, "plan_xte"), **bicycle_records(rollout),
                "xte": self.column(nxt, "xte", n),
                "early_stop": self.column(nxt, ("mpc", "early_stop"), n),
                "progress": self.column(nxt, "progress", n)}

    def summarize(self, episode: Episode) -> dict:
        r = episode.records
        total = r["step_time"] if "step_time" in r else r["solve_time"] + r["policy_time"]
        return {
            **episode.meta,
            "steps": episode.steps,
            "lap_completed": episode.success,
            "off_track": episode.failure,
            "completed": episode.completed,
            "progress": float(r["progress"][-1]) if episode.steps else 0.0,
            **self.timing_summary(r),
            "solve_time_ms_std": float(total.std() * 1e3),
            "n_evals_std": float(r["n_evals"].std()),
            "xte_abs_mean": float(np.abs(r["xte"]).mean()),
            "xte_abs_std": float(np.abs(r["xte"]).std()),
            "early_stop_rate": float(r["early_stop"].mean()),
        }

    def aggregate(self, rows: Sequence[dict]) -> list[dict]:
        out = []
        for (track, method, cap), rs in self.rows_by_job(rows):
            def m(k):
                return float(np.mean([r[k] for r in rs]))

            out.append({
                SCENE_COLUMN: track, "method": method, "cap": cap, "seeds": len(rs), "episodes": len(rs),
                "laps_completed": int(sum(r["lap_completed"] for r in rs)),
                "completed": int(sum(r.get("completed", r["lap_completed"]) for r in rs)),
                "solve_time_ms_mean": m("solve_time_ms_mean"),
                "solve_time_ms_std_over_seeds": float(np.std([r["solve_time_ms_mean"] for r in rs])),
                "solver_time_ms_mean": m("solver_time_ms_mean"),
                "policy_time_ms_mean": m("policy_time_ms_mean"),
                "n_evals_mean": m("n_evals_mean"),
                "xte_abs_mean": m("xte_abs_mean"),
                "early_stop_rate": m("early_stop_rate"),
                "progress_mean": m("progress"),
            })
        return out

    def eval_metrics(self, a: Mapping) -> dict[str, float]:
        return {"n_evals": a["n_evals_mean"], "solve_time_ms": a["solve_time_ms_mean"],
                "xte": a["xte_abs_mean"], "laps": a["laps_completed"]}

    def log_line(self, a: Mapping) -> str:
        return (f"{a[SCENE_COLUMN]:<13} {a['method']:<9} cap {a['cap']:3d}: "
                f"{a['solve_time_ms_mean']:6.2f} ms/step (policy {a['policy_time_ms_mean']:.3f}), "
                f"{a['n_evals_mean']:5.1f} evals, |xte| {a['xte_abs_mean']:.3f} m, "
                f"{self._laps_text(a)}, early stop {100 * a['early_stop_rate']:.1f}%")

    @staticmethod
    def _laps_text(a: Mapping) -> str:
        """``laps 3/3``; for ``max_steps`` segments, what the report counts: segments driven
        without leaving the track (``completed``), with the laps beside it."""
        n = a["episodes"]
        if a.get("completed", a["laps_completed"]) != a["laps_completed"]:
            return f"driven {a['completed']}/{n} segments (max_steps; laps {a['laps_completed']}/{n})"
        return f"laps {a['laps_completed']}/{n}"

    def episode_figures(self, episodes: Mapping[tuple, Episode], scenes: Mapping[str, Track],
                        methods: Sequence[str], caps: Sequence[int], seeds: Sequence[int],
                        out: Path) -> list[Path]:
        """Driven paths (first seed) and evaluations per solve, per track and cap."""
        from torchrl_warmstart.problems.path_tracking.lap_profile import plot_lap_profile
        from torchrl_warmstart.problems.path_tracking.plots import plot_eval_histogram, plot_paths
        from torchrl_warmstart.infra.scene_keys import scene_id

        written = []
        seed0 = min(seeds)
        for t, track in scenes.items():
            for cap in caps:
                eps = {m: episodes.get((t, m, int(cap), seed0, 0)) for m in methods}
                eps = {m: e for m, e in eps.items() if e is not None}
                if not eps:
                    continue
                paths = {m: np.c_[e.records["x"], e.records["y"]] for m, e in eps.items()}
                failed = [m for m, e in eps.items() if not e.success]
                sid = scene_id(t)  # a scene named by a path: a plain file name
                written.append(plot_paths(track, paths, out / f"paths_{sid}_cap{cap}.png",
                                          title=f"{t}, cap {cap}, seed {seed0}", failed=failed))
                written.append(plot_lap_profile(  # where along the lap the starts differ
                    track, {m: e.records for m, e in eps.items()}, out / f"lap_profile_{sid}_cap{cap}.png",
                    cap=int(cap), title=f"{t}, cap {cap}, seed {seed0}", failed=failed))
                hist = {m: np.concatenate([episodes[(t, m, int(cap), s, 0)].records["n_evals"]
                                           for s in seeds if (t, m, int(cap), s, 0) in episodes])
                        for m in methods}
                written.append(plot_eval_histogram(hist, out / f"evals_hist_{sid}_cap{cap}.png",
                                                   int(cap), title=f"{t}: evaluations per solve, cap {cap}"))
        return [p for p in written if p is not None]

    def step_metrics(self, next_td: TensorDictBase) -> dict[str, float]:
        return {"xte_abs": float(next_td.get("xte").abs().mean())}

    # ------------------------------------------------------------------ expert data
    def expert_entries(self, rollout: TensorDictBase) -> dict[str, Any]:
        n = rollout.batch_size[0]
        return {"xte": rollout.get("xte").float().reshape(n, 1)}

    # ------------------------------------------------------------------ plan cost
    plan_cost_kind = "twin"

    query_codec = "torchrl_warmstart.problems.path_tracking.query_codec"

    def plan_cost(self, scene_names=None, dtype=None):
        """The torch twin of the compiled kernel
        (:class:`~torchrl_warmstart.problems.path_tracking.plan_cost.PathTrackingPlanCost`), with
        the solver's move blocking."""
        import torch

        from torchrl_warmstart.problems.path_tracking.plan_cost import PathTrackingPlanCost

        solver = self.make_solver(portfolio=None, portfolio_guard=None)
        tracks = self.load_scenes(list(scene_names or self.scene_names("train")))
        b = solver.blocking
        return PathTrackingPlanCost(solver.objective, tracks,
                                    None if b is None else b.basis @ b._pinv,
                                    dtype=dtype or torch.float32)

    def plan_queries(self, data, scene_names=None):
        """Rebuilds the queries of expert data collected without them (state, the last
        control of the observation, the segment by projection, ``("episode", "track")``)."""
        from torchrl_warmstart.problems.path_tracking.query_codec import queries_from_expert_data

        if "query" in data.keys():
            return data
        return queries_from_expert_data(data, self.load_scenes(
            list(scene_names or self.scene_names("train"))))

    # ------------------------------------------------------------------ report
    @classmethod
    def report_spec(cls) -> ReportSpec:
        # solve time = solver + policy inference (both parts shown), evaluations, tracking error
        metrics = ("solve_time_ms_mean", "solver_time_ms_mean", "policy_time_ms_mean",
                   "n_evals_mean", "xte_abs_mean")
        return ReportSpec(title="COBYLA path tracking", table_prefix="cobyla", metrics=metrics,
                          compare_metrics=("solve_time_ms_mean", "n_evals_mean", "xte_abs_mean"),
                          done_column="laps", done_key="lap_completed",
                          digits={"xte_abs_mean": 3, "policy_time_ms_mean": 3}, cap_word="evaluation cap", pair_word="track x seed",
                          split_names=("train", "zero-shot"),
                          figures="torchrl_warmstart.problems.path_tracking.run_figures:tracking_figures",
                          overview="torchrl_warmstart.problems.path_tracking.run_figures:tracking_overview",
                          effort="n_evals_mean",
                          quality="xte_abs_mean", quality_label="mean |xte| (m)")
