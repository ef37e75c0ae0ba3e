"""A third domain written only against the public API: pendulum swing-up with MPPI.

The documented "bring your own problem" example (see ``docs/bring_your_own_problem.md``):
the plant is :class:`~torchrl_warmstart.problems.pendulum.env.PendulumEnv` (action = the
torque), the solver the generic :class:`~torchrl_warmstart.mpc.mppi.MPPISolver` on
:class:`~torchrl_warmstart.problems.pendulum.model.PendulumMPPIModel`, the expert the same
MPPI with the ``expert`` group's larger budget. A scene is a named pendulum variant (a
mass / length / damping preset of the ``env`` group: train ``default``, ``heavy``; test
``long``). The plan quality is the plan's mean angle error to the upright (rad); an
episode starts hanging down at rest and succeeds once the pendulum is held upright.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np
from tensordict import TensorDictBase

from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.mpc.mppi import MPPISolver
from torchrl_warmstart.problems.base import Episode, Problem, ReportSpec, check_keys
from torchrl_warmstart.problems.pendulum.env import PendulumEnv
from torchrl_warmstart.problems.pendulum.model import (PendulumCostWeights, PendulumMPPIModel,
                                                       PendulumParams)

__all__ = ["PendulumProblem", "ENV_KEYS", "SCENE_KEYS", "SOLVER_KEYS", "EXPERT_KEYS"]

ENV_KEYS = ("name", "dt", "gravity", "torque_max", "noise_std", "upright_tol", "hold_steps",
            "max_steps", "random_start", "random_speed", "scenes", "train_scenes",
            "test_scenes")
#: the entries of one ``env.scenes`` preset
SCENE_KEYS = ("mass", "length", "damping")
SOLVER_KEYS = ("name", "horizon", "num_samples", "iterations", "temperature", "noise_sigma",
               "perturbation_cost", "weights", "device", "seed", "reward_mode")
#: what the ``expert`` group may change on the ``solver`` group
EXPERT_KEYS = ("name", "num_samples", "iterations", "temperature", "noise_sigma", "gate_threshold")
_WEIGHT_KEYS = tuple(PendulumCostWeights.__dataclass_fields__)


class PendulumProblem(Problem):
    """Torque-limited pendulum swing-up, solved by MPPI; one episode per scene from rest.

    Examples:
        >>> from torchrl_warmstart.config import load_group
        >>> p = PendulumProblem(load_group("env", "pendulum"),
        ...                     load_group("solver", "pendulum_mppi"),
        ...                     load_group("expert", "pendulum_mppi"))
        >>> p.scene_names("train"), p.scene_names("test")
        (['default', 'heavy'], ['long'])
        >>> p.make_env(p.load_scenes(["default"]), seed=0).action_spec.shape
        torch.Size([25, 1])
    """

    name = "pendulum"
    default_env_group = "pendulum"
    scene_word = "pendulum"
    quality_unit = "rad of mean plan angle error to the upright"
    success_key = "swung_up"
    record_fields = ("step", "theta", "theta_dot", "angle_error", "torque", "reward", "n_evals",
                     "solve_time", "policy_time", "plan_angle_error")
    default_solver_group = "pendulum_mppi"
    default_reward_mode = "plant"
    control_names = ("torque",)

    def validate(self) -> None:
        check_keys(self.env_cfg, ENV_KEYS, "env")
        for name, preset in (self.env_cfg.get("scenes") or {}).items():
            check_keys(preset or {}, SCENE_KEYS, f"env.scenes.{name}")
        check_keys(self.solver_cfg, SOLVER_KEYS, "solver")
        check_keys(self.solver_cfg.get("weights") or {}, _WEIGHT_KEYS, "solver.weights")
        check_keys(self.expert_cfg, EXPERT_KEYS, "expert")
        for group, cfg in (("solver", self.solver_cfg), ("expert", self.expert_cfg)):
            if cfg.get("name", "mppi") != "mppi":
                raise ConfigError(f"{group}.name={cfg['name']!r}: the pendulum is solved by MPPI "
                                  f"({group}=pendulum_mppi)")
        if self.reward_mode() != "plant":
            raise ConfigError(f"solver.reward_mode={self.reward_mode()!r}; the pendulum env's "
                              "reward is the plant's (use 'plant')")
        super().validate()

    # ------------------------------------------------------------------ scenes
    def scene_names(self, split: str) -> list[str]:
        if split not in ("train", "test"):
            raise ConfigError(f"split={split!r}; use 'train' or 'test'")
        names = self.env_cfg.get(f"{split}_scenes")
        if isinstance(names, str) or not names:
            raise ConfigError(f"env.{split}_scenes={names!r} must be a non-empty list of scene "
                              f"names, e.g. env.{split}_scenes=[default]; the presets are "
                              f"{sorted(self.env_cfg.get('scenes') or {})}")
        return [str(n) for n in names]

    def load_scene(self, name: str) -> PendulumParams:
        presets = self.env_cfg.get("scenes") or {}
        if name not in presets:
            raise ConfigError(f"unknown pendulum scene {name!r}; env.scenes defines "
                              f"{sorted(presets)} (add a preset there)")
        e = self.env_cfg
        try:
            return PendulumParams(name=name, gravity=float(e.get("gravity", 9.81)),
                                  dt=float(e.get("dt", 0.05)),
                                  **{k: float(v) for k, v in (presets[name] or {}).items()})
        except ValueError as err:
            raise ConfigError(f"env.scenes.{name}: {err}") from err

    # ------------------------------------------------------------------ solvers and envs
    def _weights(self, solver_cfg: Mapping) -> PendulumCostWeights:
        return PendulumCostWeights(**{k: float(v) for k, v in
                                      (solver_cfg.get("weights") or {}).items()})

    def make_solver(self, budget: int | None = None, seed: int | None = None,
                    **overrides: Any) -> MPPISolver:
        """The MPPI MPC; ``budget`` is its sample count ``K``; ``seed`` its generator's seed
        (``solver.seed`` when set wins)."""
        s = dict(self.solver_cfg)
        s.update(overrides)
        if budget is not None:
            s["num_samples"] = int(budget)
        check_keys(s, SOLVER_KEYS, "solver")
        sigma = s.get("noise_sigma", [2.0])
        sigma = [sigma] if isinstance(sigma, (int, float)) else list(sigma)
        solver_seed = s.get("seed") if s.get("seed") is not None else seed
        try:
            return MPPISolver(
                PendulumMPPIModel(self._weights(s)), u_max=[float(self.env_cfg["torque_max"])],
                noise_sigma=[float(v) for v in sigma], horizon=int(s.get("horizon", 25)),
                num_samples=int(s.get("num_samples", 128)), iterations=int(s.get("iterations", 1)),
                temperature=float(s.get("temperature", 1.0)),
                perturbation_cost=bool(s.get("perturbation_cost", False)), device=s.get("device"),
                seed=None if solver_seed is None else int(solver_seed))
        except KeyError as err:
            raise ConfigError(f"env.{err.args[0]} is missing (conf/env/pendulum.yaml)") from err
        except (ValueError, TypeError, RuntimeError) as err:
            raise ConfigError(f"solver config: {err}") from err

    def make_expert(self, seed: int | None = None) -> MPPISolver:
        """The ``solver`` group with the ``expert`` group's larger budget on top."""
        return self.make_solver(seed=seed, **{k: v for k, v in self.expert_cfg.items()
                                              if k not in ("name", "gate_threshold")})

    def make_plant(self, scenes: Sequence[PendulumParams], seed: int | None = None,
                   solver: MPPISolver | None = None, **overrides: Any) -> PendulumEnv:
        """The plant; its reward negates the running cost ``solver`` optimizes (its weights),
        else the ``solver`` group's."""
        e = dict(self.env_cfg)
        e.update(overrides)
        check_keys(e, ENV_KEYS, "env")
        weights = solver.model.weights if solver is not None else self._weights(self.solver_cfg)
        try:
            return PendulumEnv(
                list(scenes), torque_max=float(e["torque_max"]), cost_weights=weights,
                noise_std=float(e.get("noise_std", 0.0)),
                upright_tol=float(e.get("upright_tol", 0.1)),
                hold_steps=int(e.get("hold_steps", 20)), max_steps=int(e.get("max_steps", 300)),
                random_start=bool(e.get("random_start", False)),
                random_speed=float(e.get("random_speed", 2.0)), seed=seed)
        except KeyError as err:
            raise ConfigError(f"env.{err.args[0]} is missing (conf/env/pendulum.yaml)") from err
        except ValueError as err:
            raise ConfigError(f"env config: {err}") from err

    # ------------------------------------------------------------------ episodes
    def begin_episode(self, env, seed: int, start: int = 0) -> None:
        env.set_seed(seed)
        env.transform.solver.reseed(seed)

    def records(self, rollout: TensorDictBase) -> dict[str, np.ndarray]:
        nxt = rollout.get("next")
        n = rollout.batch_size[0]
        s = nxt.get("state").double().numpy()
        return {**self.solver_records(rollout, "plan_angle_error"),
                "theta": s[:, 0], "theta_dot": s[:, 1],
                "angle_error": self.column(nxt, "angle_error", n),
                "torque": nxt.get(("mpc", "solution"))[:, 0, 0].double().numpy(),
                "reward": self.column(nxt, "reward", n)}

    def summarize(self, episode: Episode) -> dict:
        r = episode.records
        dt = float(self.env_cfg.get("dt", 0.05))
        return {**episode.meta, "steps": episode.steps, "swung_up": episode.success,
                "time_to_upright_s": float(episode.steps * dt) if episode.success else None,
                "angle_error_mean": float(np.abs(r["angle_error"]).mean()),
                "final_angle_error": float(abs(r["angle_error"][-1])),
                "torque_std": float(r["torque"].std()), "return": float(r["reward"].sum()),
                **self.timing_summary(r),
                "plan_angle_error_mean": float(r["plan_angle_error"].mean())}

    def aggregate(self, rows: Sequence[dict]) -> list[dict]:
        """The generic aggregate (successes summed, numbers averaged), with the success rate
        and the mean time to upright over the episodes that got there."""
        out = super().aggregate(rows)
        for a in out:
            key = (a["track"], a["method"], a["cap"])
            times = [r["time_to_upright_s"] for r in rows
                     if (r["track"], r["method"], r["cap"]) == key and r["swung_up"]]
            a.pop("time_to_upright_s", None)  # averaged only when every episode got there
            a["success_rate"] = a["swung_up"] / a["episodes"]
            a["time_to_upright_s_mean"] = float(np.mean(times)) if times else None
        return out

    def eval_metrics(self, a: Mapping) -> dict[str, float]:
        return {"success_rate": a["success_rate"], "solve_time_ms": a["solve_time_ms_mean"],
                "angle_error": a["angle_error_mean"], "return": a["return"],
                "time_to_upright_s": a["time_to_upright_s_mean"] or math.nan}

    def log_line(self, a: Mapping) -> str:
        t = a["time_to_upright_s_mean"]
        return (f"{a['track']:<8} {a['method']:<9} {a['cap']:4d} samples: upright {a['swung_up']}/"
                f"{a['episodes']}, {float('nan') if t is None else t:.2f} s to upright, mean "
                f"|angle error| {a['angle_error_mean']:.3f} rad, "
                f"{a['solve_time_ms_mean']:.2f} ms/step")

    def step_metrics(self, next_td: TensorDictBase) -> dict[str, float]:
        return {"angle_error": float(next_td.get("angle_error").abs().mean()),
                "upright_rate": float(next_td.get("upright").float().mean()),
                "swung_up": float(next_td.get("swung_up").float().sum())}

    # ------------------------------------------------------------------ expert data
    def expert_entries(self, rollout: TensorDictBase) -> dict[str, Any]:
        n = rollout.batch_size[0]
        return {"angle_error": rollout.get("angle_error").float().reshape(n, 1)}

    # ------------------------------------------------------------------ plan cost
    plan_cost_kind = "model"

    query_codec = "torchrl_warmstart.problems.pendulum.query_codec"

    def plan_cost(self, scene_names=None, dtype=None):
        """The MPPI solver's own torch model on the guess
        (:class:`~torchrl_warmstart.mpc.plan_cost.MPPIPlanCost`)."""
        import functools

        from torchrl_warmstart.mpc.plan_cost import MPPIPlanCost

        scenes = self.load_scenes(list(scene_names or self.scene_names("train")))
        return MPPIPlanCost(self.make_solver(), functools.partial(self.decode_query, scenes=scenes))

    @classmethod
    def report_spec(cls) -> ReportSpec:
        metrics = ("steps", "angle_error_mean", "torque_std", "solve_time_ms_mean", "n_evals_mean")
        return ReportSpec(title="MPPI pendulum swing-up", table_prefix="pendulum", metrics=metrics,
                          done_key="swung_up", digits={"steps": 1},
                          compare_metrics=("steps", "angle_error_mean", "solve_time_ms_mean"),
                          done_column="upright", cap_word="samples", pair_word="scene x seed",
                          effort="steps", quality="angle_error_mean",
                          quality_label="mean |angle error| (rad)")
