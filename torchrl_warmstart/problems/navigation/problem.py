"""Domain B: obstacle navigation on road maps with an MPPI MPC (the paper's second domain).

Scenes are the obstacle maps of :mod:`torchrl_warmstart.problems.navigation.maps`, the plant is
:class:`~torchrl_warmstart.problems.navigation.env.NavigationEnv`, the solver
:class:`~torchrl_warmstart.mpc.mppi.MPPISolver` (K samples, a few iterations), the
expert the same MPPI with the ``expert`` group's larger budget. The plan quality is
the plan's unweighted obstacle + border cost (0 beyond every margin, >= 100 per step in
contact); an episode runs from a spawn to the goal disc.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from tensordict import TensorDictBase

from torchrl_warmstart.infra.config_files import group_declaration
from torchrl_warmstart.infra.errors import ConfigError, UnknownKeysError
from torchrl_warmstart.infra.scene_keys import SCENE_COLUMN
from torchrl_warmstart.mpc.mppi import MPPISolver
from torchrl_warmstart.mpc.portfolio import with_portfolio
from torchrl_warmstart.problems.base import Episode, Problem, ReportSpec, check_keys
from torchrl_warmstart.problems.navigation.cost import NavCostWeights
from torchrl_warmstart.problems.navigation.env import NavigationEnv
from torchrl_warmstart.problems.navigation.maps.io import (MAP_SPLITS, MapFormatError, get_map,
                                                           list_maps, load_map)
from torchrl_warmstart.problems.navigation.maps.navmap import NavMap
from torchrl_warmstart.problems.navigation.model import navigation_mppi
from torchrl_warmstart.problems.vehicle.plant import bicycle_params, bicycle_records

__all__ = ["NavigationProblem", "ENV_KEYS", "SOLVER_KEYS", "EXPERT_KEYS", "nav_cost_weights"]

#: the declaration of the ``env`` and ``solver`` groups: ``conf/env/nav.yaml`` and
#: ``conf/solver/mppi.yaml``, every key and its default written once there; the allowed
#: keys below and the values of keys a config built in Python leaves out are read from them
_ENV_DECLARED = group_declaration("env", "nav")
_SOLVER_DECLARED = group_declaration("solver", "mppi")
ENV_KEYS = tuple(_ENV_DECLARED)
_REWARD_KEYS = tuple(_ENV_DECLARED["reward"])
SOLVER_KEYS = tuple(_SOLVER_DECLARED)
#: what the ``expert`` group may change on the ``solver`` group for the MPPI expert: the
#: keys ``conf/expert/mppi.yaml`` declares, and the sampling noise and its weighting
EXPERT_KEYS = tuple(group_declaration("expert", "mppi")) + ("temperature", "noise_sigma")
_WEIGHT_KEYS = tuple(NavCostWeights.__dataclass_fields__)


def nav_cost_weights(solver_cfg: Mapping, env_cfg: Mapping) -> NavCostWeights:
    """The MPPI cost weights of ``solver.weights``, with the vehicle radius of the ``env`` group.

    The vehicle disc is a property of the vehicle: ``env.vehicle_radius`` sets
    ``NavCostWeights.vehicle_radius`` (the cost's contact test and the plant's hit test);
    a different ``solver.weights.vehicle_radius`` is rejected.

    Examples:
        >>> nav_cost_weights({"weights": {"obstacle": 2.0}}, {"vehicle_radius": 1.0}).obstacle
        2.0
    """
    weights = dict(solver_cfg.get("weights") or {})
    unknown = sorted(set(weights) - set(_WEIGHT_KEYS))
    if unknown:
        raise UnknownKeysError(f"unknown key(s) {unknown} in solver.weights; allowed: "
                               f"{sorted(_WEIGHT_KEYS)}", "solver.weights", unknown, _WEIGHT_KEYS)
    radius = env_cfg.get("vehicle_radius")
    if radius is not None:
        if "vehicle_radius" in weights and float(weights["vehicle_radius"]) != float(radius):
            raise ConfigError(f"solver.weights.vehicle_radius={weights['vehicle_radius']} differs "
                              f"from env.vehicle_radius={radius}; set it in the env group only")
        weights["vehicle_radius"] = float(radius)
    return NavCostWeights(**weights)


class NavigationProblem(Problem):
    """MPPI navigation on obstacle maps, one episode per spawn.

    Examples:
        >>> from torchrl_warmstart.infra.config_files import load_group
        >>> p = NavigationProblem(load_group("env", "nav"), load_group("solver", "mppi"),
        ...                       load_group("expert", "mppi"))
        >>> [m.name for m in p.load_scenes(p.scene_names("train"))][:2]
        ['straight_0', 'straight_1']
        >>> p.make_expert().max_evals
        20000
    """

    name = "navigation"
    default_env_group = "nav"
    scene_word = "map"
    quality_unit = "unweighted plan obstacle + border cost"
    success_key = "goal_reached"
    record_fields = ("step", "x", "y", "yaw", "v", "steer", "throttle", "hit", "n_hits",
                     "goal_distance", "reward", "n_evals", "solve_time", "policy_time",
                     "plan_obstacle_border")
    default_solver_group = "mppi"
    default_reward_mode = "plant"
    control_names = ("steer", "throttle")

    def validate(self) -> None:
        # the solver groups first: another problem's solver would list all its keys as unknown
        if self.solver_cfg.get("name", "mppi") != "mppi":
            raise ConfigError(f"solver={self.solver_cfg['name']} is not a navigation solver: it "
                              f"does not fit the {self.name} problem (env="
                              f"{self.default_env_group}), whose solver is MPPI; "
                              f"{self.solver_fix()} and expert=mppi, or the env of that "
                              "solver (e.g. env=f1tenth for solver=cobyla)")
        if self.expert_cfg.get("name", "mppi") != "mppi":
            raise ConfigError(f"expert={self.expert_cfg['name']} does not fit the {self.name} "
                              "problem: its expert is MPPI (expert=mppi)")
        check_keys(self.env_cfg, ENV_KEYS, "env")
        check_keys(self.env_cfg.get("reward") or {}, _REWARD_KEYS, "env.reward")
        check_keys(self.solver_cfg, SOLVER_KEYS, "solver")
        nav_cost_weights(self.solver_cfg, self.env_cfg)  # another MPPI problem's weights: named
        check_keys(self.expert_cfg, EXPERT_KEYS, "expert")
        map_dir = self.env_cfg.get("map_dir")
        if map_dir and not Path(str(map_dir)).expanduser().is_dir():
            raise ConfigError(f"env.map_dir={map_dir}: not a directory (does it exist?); fix the "
                              "path, or unset it (null) to use the shipped maps")
        if self.reward_mode() != "plant":
            raise ConfigError(f"solver.reward_mode={self.reward_mode()!r}; the navigation env's "
                              "reward is the plant's (use 'plant')")
        super().validate()

    # ------------------------------------------------------------------ scenes
    def scene_names(self, split: str) -> list[str]:
        if split not in MAP_SPLITS:
            raise ConfigError(f"split={split!r}; use one of {MAP_SPLITS}")
        listed = self.env_cfg.get(f"{split}_maps")
        if isinstance(listed, str):
            raise ConfigError(f"env.{split}_maps={listed!r} must be a list of map names, e.g. "
                              f"env.{split}_maps=[{listed}]")
        names = list(listed) if listed is not None else list_maps(split, self.env_cfg.get("map_dir"))
        if not names:
            raise ConfigError(f"no {split} maps: env.{split}_maps is empty and "
                              f"{self.env_cfg.get('map_dir') or 'the shipped maps directory'} has none")
        return [str(n) for n in names]

    def load_scene(self, name: str) -> NavMap:
        from torchrl_warmstart.problems.navigation.maps.io import DEFAULT_VEHICLE_RADIUS, check_map_for_vehicle

        try:
            if name.endswith(".json") and Path(name).is_file():
                nav_map = load_map(name)
            else:
                nav_map = get_map(name, root=self.env_cfg.get("map_dir"))
            radius = float(self.env_cfg.get("vehicle_radius", DEFAULT_VEHICLE_RADIUS))
            if radius != DEFAULT_VEHICLE_RADIUS:  # load_map checked the default disc
                check_map_for_vehicle(nav_map, radius,
                                      f"{nav_map.source} (env.vehicle_radius={radius})")
            return nav_map
        except (FileNotFoundError, MapFormatError) as err:
            raise ConfigError(f"env maps: {err}") from err

    # ------------------------------------------------------------------ solvers and envs
    def make_solver(self, budget: int | None = None, seed: int | None = None,
                    **overrides: Any) -> MPPISolver:
        """The MPPI MPC; ``budget`` is its sample count ``K``; ``seed`` its generator's seed
        (``solver.seed`` when set wins, so a fixed solver stream can be pinned in config)."""
        s = dict(self.solver_cfg)
        s.update(overrides)
        if budget is not None:
            s["num_samples"] = int(budget)
        check_keys(s, SOLVER_KEYS, "solver")
        e = self.env_cfg
        d = {**_SOLVER_DECLARED, **s}  # a key left out: its declared default
        sigma = d["noise_sigma"]
        if sigma is None or len(sigma) != 2:
            raise ConfigError(f"solver.noise_sigma={sigma!r} must be two stds [steer, throttle]")
        solver_seed = s.get("seed") if s.get("seed") is not None else seed
        portfolio = s.pop("portfolio", None)
        guard = s.pop("portfolio_guard", None)
        fallback = s.get("fallback")
        if fallback not in (None, "previous", "split"):
            raise ConfigError(f"solver.fallback={fallback!r}; use null (plain MPPI), previous "
                              "(the shifted previous plan, scored in the samples' rollout, "
                              "is returned when the plan from the guess costs more) or split "
                              "(half the samples around the guess, half around the shifted "
                              "previous plan, one weighted update)")
        fb_guard = s.get("fallback_guard")
        try:
            return with_portfolio(navigation_mppi(
                horizon=int(d["horizon"]), num_samples=int(d["num_samples"]),
                iterations=int(d["iterations"]), temperature=float(d["temperature"]),
                noise_sigma=(float(sigma[0]), float(sigma[1])),
                noise_beta=float(d["noise_beta"]), steer_max=float(e["steer_max"]), throttle_max=float(e["throttle_max"]),
                weights=nav_cost_weights(s, e), params=bicycle_params(e),
                v_ref=float(d["v_ref"]), perturbation_cost=bool(d["perturbation_cost"]),
                device=s.get("device"), seed=None if solver_seed is None else int(solver_seed),
                fallback=fallback, fallback_guard=None if fb_guard is None else float(fb_guard)),
                portfolio, guard)
        except KeyError as err:
            raise ConfigError(f"env.{err.args[0]} is missing (conf/env/nav.yaml)") from err
        except (ValueError, RuntimeError, TypeError) as err:
            if isinstance(err, ConfigError):
                raise
            raise ConfigError(f"solver config: {err}") from err

    def make_expert(self, seed: int | None = None) -> MPPISolver:
        """The ``solver`` group with the ``expert`` group's larger budget on top."""
        x = {k: v for k, v in self.expert_cfg.items() if k not in ("name", "gate_threshold")}
        if seed is not None:
            x["seed"] = seed  # the expert's stream is the caller's (a data shard, the gate)
        return self.make_solver(portfolio=None, portfolio_guard=None, fallback=None, **x)

    def make_plant(self, scenes: Sequence[NavMap], seed: int | None = None,
                   solver: MPPISolver | None = None, **overrides: Any) -> NavigationEnv:
        """The plant; its reward scores what ``solver`` optimizes (its weights and ``v_ref``),
        else the ``solver`` group's."""
        e = dict(self.env_cfg)
        e.update(overrides)
        check_keys(e, ENV_KEYS, "env")
        check_keys(e.get("reward") or {}, _REWARD_KEYS, "env.reward")
        if solver is not None:
            weights, v_ref = solver.model.weights, solver.model.v_ref
        else:
            weights = nav_cost_weights(self.solver_cfg, e)
            v_ref = float({**_SOLVER_DECLARED, **self.solver_cfg}["v_ref"])
        d = {**_ENV_DECLARED, **e}  # a key left out: its declared default
        reward = {**_ENV_DECLARED["reward"], **(e.get("reward") or {})}
        max_steps = e.get("max_steps")
        try:
            return NavigationEnv(
                list(scenes), params=bicycle_params(e), steer_max=float(e["steer_max"]),
                throttle_max=float(e["throttle_max"]), n_beams=int(d["n_beams"]),
                max_range=float(d["max_range"]),
                fov=float(e.get("fov") if e.get("fov") is not None else 2 * math.pi),
                cost_weights=weights, v_ref=float(v_ref),
                progress_weight=float(reward["progress"]), goal_bonus=float(reward["goal_bonus"]),
                terminate_on_hit=bool(d["terminate_on_hit"]),
                random_start=bool(d["random_start"]), v0=float(d["v0"]),
                max_steps=None if max_steps is None else int(max_steps), seed=seed)
        except ValueError as err:
            raise ConfigError(f"env config: {err}") from err

    def expert_env(self, scene_index: int, seed: int, solver, scene_names: Sequence[str]):
        # MPPI samples from the solver's generator: the shard's stream depends on its seed only
        return super().expert_env(scene_index, seed, solver, scene_names)

    # ------------------------------------------------------------------ episodes
    def num_starts(self, scene: NavMap) -> int:
        return len(scene.spawns)

    def begin_episode(self, env, seed: int, start: int = 0) -> None:
        env.set_seed(seed)
        env.transform.solver.reseed(seed)
        env.base_env.pin_start(0, start)

    def records(self, rollout: TensorDictBase) -> dict[str, np.ndarray]:
        nxt = rollout.get("next")
        n = rollout.batch_size[0]
        return {**self.solver_records(rollout, "plan_obstacle_border"), **bicycle_records(rollout),
                "hit": self.column(nxt, "hit", n),
                "n_hits": self.column(nxt, "n_hits", n),
                "goal_distance": nxt.get("observation")[:, 5].double().numpy(),
                "reward": self.column(nxt, "reward", n)}

    def episode_meta(self, start: int) -> dict:
        return {"spawn": int(start)}

    def episode_figures(self, episodes: Mapping[tuple, Episode], scenes: Mapping[str, Any],
                        methods: Sequence[str], caps: Sequence[int], seeds: Sequence[int],
                        out) -> list:
        """Per map and budget: the map with every method's trajectory from the first spawn
        and seed, its hit steps marked (``paths_<map>_cap<K>.png``)."""
        from pathlib import Path

        from torchrl_warmstart.problems.navigation.figures import nav_paths

        written = []
        seed0 = min(seeds)
        for name, nav_map in scenes.items():
            for cap in caps:
                eps = {m: episodes.get((name, m, int(cap), seed0, 0)) for m in methods}
                recs = {m: e.records for m, e in eps.items() if e is not None}
                if not recs:
                    continue
                goals = ", ".join(f"{m} {'goal' if eps[m].success else 'no goal'}" for m in recs)
                written.append(nav_paths(nav_map, recs, Path(out) / f"paths_{name}_cap{cap}.png",
                                         title=f"{name}, {int(cap)} samples, spawn 0, seed "
                                               f"{seed0}\n{goals}"))
        return written

    def summarize(self, episode: Episode) -> dict:
        r = episode.records
        hit = r["hit"] > 0.5
        dt = float(self.env_cfg["dt"])
        return {**episode.meta, "steps": episode.steps, "goal_reached": episode.success,
                "time_to_goal_s": float(episode.steps * dt) if episode.success else None,
                "hit_steps": int(hit.sum()),
                "hit_events": int((hit & ~np.r_[False, hit[:-1]]).sum()),
                "steer_std": float(r["steer"].std()), "return": float(r["reward"].sum()),
                **self.timing_summary(r),
                "plan_obstacle_border_mean": float(r["plan_obstacle_border"].mean())}

    def aggregate(self, rows: Sequence[dict]) -> list[dict]:
        out = []
        for (track, method, cap), rs in self.rows_by_job(rows):
            reached = [r["time_to_goal_s"] for r in rs if r["goal_reached"]]
            out.append({
                SCENE_COLUMN: track, "method": method, "cap": cap, "episodes": len(rs),
                "goal_reached": int(sum(r["goal_reached"] for r in rs)),
                "time_to_goal_s_mean": float(np.mean(reached)) if reached else None,
                "hit_steps_mean": float(np.mean([r["hit_steps"] for r in rs])),
                "hit_events_mean": float(np.mean([r["hit_events"] for r in rs])),
                "hit_free_episodes": int(sum(r["hit_steps"] == 0 for r in rs)),
                **{k: float(np.mean([r[k] for r in rs]))
                   for k in ("steer_std", "return", "solve_time_ms_mean", "solver_time_ms_mean",
                             "policy_time_ms_mean", "n_evals_mean", "plan_obstacle_border_mean")},
            })
        return out

    def eval_metrics(self, a: Mapping) -> dict[str, float]:
        return {"solve_time_ms": a["solve_time_ms_mean"], "goals": a["goal_reached"],
                "hit_steps": a["hit_steps_mean"], "steer_std": a["steer_std"],
                "time_to_goal_s": a["time_to_goal_s_mean"] or math.nan}

    def log_line(self, a: Mapping) -> str:
        return (f"{a[SCENE_COLUMN]:<13} {a['method']:<9} {a['cap']:4d} samples: goal {a['goal_reached']}/"
                f"{a['episodes']}, {a['time_to_goal_s_mean'] or float('nan'):.1f} s to goal, hit "
                f"steps {a['hit_steps_mean']:.1f}, steer std {a['steer_std']:.3f}, "
                f"{a['solve_time_ms_mean']:.2f} ms/step")

    def step_metrics(self, next_td: TensorDictBase) -> dict[str, float]:
        return {"hit_rate": float(next_td.get("hit").float().mean()),
                "goals_reached": float(next_td.get("goal_reached").float().sum())}

    # ------------------------------------------------------------------ expert data
    def expert_entries(self, rollout: TensorDictBase) -> dict[str, Any]:
        n = rollout.batch_size[0]
        return {"hit": rollout.get(("next", "hit")).bool().reshape(n, 1)}

    # ------------------------------------------------------------------ plan cost
    plan_cost_kind = "model"

    query_codec = "torchrl_warmstart.problems.navigation.query_codec"

    def plan_cost(self, scene_names=None, dtype=None):
        """The MPPI solver's own torch model on the guess
        (:class:`~torchrl_warmstart.mpc.plan_cost.MPPIPlanCost`)."""
        import functools

        from torchrl_warmstart.mpc.plan_cost import MPPIPlanCost

        scenes = self.load_scenes(list(scene_names or self.scene_names("train")))
        return MPPIPlanCost(self.make_solver(portfolio=None, portfolio_guard=None, fallback=None),
                            functools.partial(self.decode_query, scenes=scenes))

    # ------------------------------------------------------------------ report
    @classmethod
    def report_spec(cls) -> ReportSpec:
        # the paper's MPPI metrics: steering std, steps (to the goal or the step limit), hits
        metrics = ("steer_std", "steps", "hit_steps", "hit_events", "solve_time_ms_mean")
        return ReportSpec(title="MPPI navigation", table_prefix="mppi", metrics=metrics,
                          compare_metrics=("steer_std", "steps", "hit_steps"),
                          done_column="goals",
                          digits={"steer_std": 3, "steps": 1, "hit_steps": 2, "hit_events": 2},
                          cap_word="samples",
                          pair_word="map x seed x spawn", split_names=("train", "test"),
                          figures="torchrl_warmstart.problems.navigation.run_figures:navigation_figures",
                          done_key="goal_reached", effort="steps", hits="hit_steps",
                          quality="steer_std", quality_label="steering std")
