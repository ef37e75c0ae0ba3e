"""A point mass tracking a moving reference, solved by COBYLA: a problem of your own.

Nothing here is part of torchrl_warmstart and nothing of the library is edited: the
problem is found from its config (``env.name: point_mass:PointMassProblem``, with this
directory on ``PYTHONPATH``) and its configs from ``conf/`` (Hydra's search path).

- plant: a 2-D double integrator ``p'' = u`` (``|u_i| <= a_max``), Euler steps of ``dt``
  with Gaussian noise on the velocity; an episode follows one reference for
  ``max_steps`` steps and fails when the mass falls ``lost_distance`` behind;
- reference (the scenes): a point moving on a circle or a figure eight;
- MPC: ``H`` accelerations minimizing ``sum_t w_pos |p_t - r_t|^2 + w_u |u_t|^2``; the
  plan quality is its mean position error (m); the effort reward's tracking term is the
  plant's ``"error"`` (m).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numba
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from torchrl_warmstart import CobylaSolver, ConfigError, Episode, Problem

__all__ = ["Reference", "PointMassQuery", "PointMassObjective", "PointMassEnv",
           "PointMassProblem", "SCENES"]


@dataclass(frozen=True)
class Reference:
    """A moving reference: ``kind`` 0 a circle, 1 a figure eight, of ``radius`` (m) at
    ``omega`` (rad/s)."""

    name: str
    kind: int
    radius: float
    omega: float

    def at(self, t: float) -> np.ndarray:
        """``(x, y, vx, vy)`` of the reference at time ``t``."""
        return _reference(self.kind, self.radius, self.omega, t)


#: the scenes, by name
SCENES = {r.name: r for r in (Reference("circle", 0, 2.0, 0.5), Reference("eight", 1, 2.0, 0.4),
                              Reference("fast_circle", 0, 1.5, 0.9))}


@numba.njit(cache=True)
def _reference(kind, radius, omega, t):
    a = omega * t
    if kind == 0:
        return np.array([radius * math.cos(a), radius * math.sin(a),
                         -radius * omega * math.sin(a), radius * omega * math.cos(a)])
    return np.array([radius * math.sin(a), 0.5 * radius * math.sin(2 * a),
                     radius * omega * math.cos(a), radius * omega * math.cos(2 * a)])


@numba.njit(cache=True)
def point_mass_kernel(z, state, t0, kind, radius, omega, dt, a_max, w_pos, w_u):
    """``(cost, quality)`` of the normalized plan ``z`` (``H x 2``): no allocation per call."""
    horizon = z.shape[0] // 2
    x, y, vx, vy = state[0], state[1], state[2], state[3]
    cost = 0.0
    err = 0.0
    for h in range(horizon):
        ax = a_max * min(max(z[2 * h], -1.0), 1.0)
        ay = a_max * min(max(z[2 * h + 1], -1.0), 1.0)
        vx += ax * dt
        vy += ay * dt
        x += vx * dt
        y += vy * dt
        a = omega * (t0 + (h + 1) * dt)
        if kind == 0:
            rx, ry = radius * math.cos(a), radius * math.sin(a)
        else:
            rx, ry = radius * math.sin(a), 0.5 * radius * math.sin(2 * a)
        d2 = (x - rx) ** 2 + (y - ry) ** 2
        cost += w_pos * d2 + w_u * (ax * ax + ay * ay)
        err += math.sqrt(d2)
    return cost, err / horizon


@dataclass
class PointMassQuery:
    """One MPC problem: the state ``(x, y, vx, vy)`` at time ``t`` on ``reference``."""

    state: np.ndarray
    t: float
    reference: Reference


class PointMassObjective:
    """The COBYLA objective (:class:`torchrl_warmstart.Objective`) of the tracking MPC."""

    control_dim = 2

    def __init__(self, horizon: int, dt: float, a_max: float, w_pos: float, w_u: float) -> None:
        self.horizon, self.dt, self.a_max = int(horizon), float(dt), float(a_max)
        self.w_pos, self.w_u = float(w_pos), float(w_u)
        self.u_scale = np.array([self.a_max, self.a_max])

    def bind(self, q: PointMassQuery):
        r = q.reference
        return point_mass_kernel, (np.ascontiguousarray(q.state, dtype=np.float64), float(q.t),
                                   r.kind, r.radius, r.omega, self.dt, self.a_max, self.w_pos,
                                   self.w_u)


class PointMassEnv(EnvBase):
    """The plant: action = the acceleration applied; ``"error"`` = distance to the reference."""

    batch_locked = True

    def __init__(self, scenes: Sequence[Reference], dt: float, a_max: float, noise_std: float,
                 max_steps: int, lost_distance: float, random_start: bool = False,
                 seed: int | None = None) -> None:
        super().__init__(device="cpu", batch_size=torch.Size([]))
        self.scenes, self.dt, self.a_max = list(scenes), float(dt), float(a_max)
        self.noise_std, self.max_steps = float(noise_std), int(max_steps)
        self.lost_distance, self.random_start = float(lost_distance), bool(random_start)
        flag = lambda: Binary(n=1, shape=(1,), dtype=torch.bool)  # noqa: E731
        self.observation_spec = Composite(observation=Unbounded(shape=(8,)),
                                          error=Unbounded(shape=(1,)), state=Unbounded(shape=(4,)),
                                          tracked=flag(), lost=flag(), shape=())
        self.action_spec = Bounded(low=-self.a_max, high=self.a_max, shape=(2,))
        self.reward_spec = Unbounded(shape=(1,))
        self.done_spec = Composite({k: flag() for k in ("done", "terminated", "truncated")},
                                   shape=())
        self._rng = np.random.default_rng(seed)
        self.scene, self.t, self.steps, self.x = self.scenes[0], 0.0, 0, np.zeros(4)

    def _set_seed(self, seed: int | None) -> None:
        self._rng = np.random.default_rng(seed)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        self.scene = self.scenes[int(self._rng.integers(len(self.scenes)))]
        self.t = float(self._rng.uniform(0, 2 * math.pi / self.scene.omega)) \
            if self.random_start else 0.0
        self.x = self.scene.at(self.t) + (self._rng.normal(0, 0.3, 4) if self.random_start
                                          else np.zeros(4))
        self.steps = 0
        return self._observe(lost=False, tracked=False).update(self.full_done_spec.zero())

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        u = np.clip(np.nan_to_num(tensordict["action"].double().numpy()), -self.a_max, self.a_max)
        self.x[2:] += u * self.dt + self._rng.normal(0, self.noise_std, 2)
        self.x[:2] += self.x[2:] * self.dt
        self.t += self.dt
        self.steps += 1
        err = float(np.linalg.norm(self.x[:2] - self.scene.at(self.t)[:2]))
        lost, end = err > self.lost_distance, self.steps >= self.max_steps
        out = self._observe(lost=lost, tracked=end and not lost)
        out.set("reward", torch.tensor([-err]))
        for k, v in (("terminated", lost), ("truncated", end and not lost), ("done", lost or end)):
            out.set(k, torch.tensor([v]))
        return out

    def _observe(self, lost: bool, tracked: bool) -> TensorDict:
        r, r_next = self.scene.at(self.t), self.scene.at(self.t + 10 * self.dt)
        e = self.x - r
        obs = np.r_[e, r[2:], r_next[:2] - r[:2]]
        return TensorDict({"observation": torch.tensor(obs, dtype=torch.float32),
                           "error": torch.tensor([np.linalg.norm(e[:2])], dtype=torch.float32),
                           "state": torch.tensor(self.x, dtype=torch.float32),
                           "tracked": torch.tensor([tracked]), "lost": torch.tensor([lost])}, [])

    def mpc_query(self) -> PointMassQuery:
        return PointMassQuery(self.x.copy(), self.t, self.scene)


ENV_KEYS = ("name", "train_scenes", "test_scenes", "dt", "a_max", "noise_std", "max_steps",
            "lost_distance", "random_start")
SOLVER_KEYS = ("name", "horizon", "max_evals", "stop", "blocking", "rhobeg", "rhoend", "w_pos",
               "w_u", "reward_mode")
EXPERT_KEYS = ("max_evals", "rhobeg", "gate_threshold")


class PointMassProblem(Problem):
    """COBYLA tracking of a moving reference by a point mass."""

    name = "point_mass"
    default_env_group = "point_mass"
    default_solver_group = "point_mass"
    scene_word = "reference"
    quality_unit = "m of mean plan position error"
    success_key, failure_key = "tracked", "lost"
    default_reward_mode = "evals"
    tracking_key = "error"
    control_names = ("ax", "ay")
    record_fields = ("step", "x", "y", "error", "ax", "ay", "n_evals", "solve_time",
                     "policy_time", "plan_error")

    def validate(self) -> None:
        for cfg, keys, group in ((self.env_cfg, ENV_KEYS, "env"),
                                 (self.solver_cfg, SOLVER_KEYS, "solver"),
                                 (self.expert_cfg, EXPERT_KEYS, "expert")):
            unknown = sorted(set(cfg) - set(keys))
            if unknown:
                raise ConfigError(f"unknown key(s) {unknown} in {group}; allowed: {list(keys)}")
        super().validate()

    def scene_names(self, split: str) -> list[str]:
        return list(self.env_cfg[f"{split}_scenes"])

    def load_scene(self, name: str) -> Reference:
        if name not in SCENES:
            raise ConfigError(f"unknown reference {name!r}; choose from {sorted(SCENES)}")
        return SCENES[name]

    def make_solver(self, budget: int | None = None, seed: int | None = None,
                    **overrides: Any) -> CobylaSolver:
        s, e = {**self.solver_cfg, **overrides}, self.env_cfg
        objective = PointMassObjective(s["horizon"], e["dt"], e["a_max"], s["w_pos"], s["w_u"])
        return CobylaSolver(objective, max_evals=int(budget or s["max_evals"]), stop=s.get("stop"),
                            blocking=s.get("blocking"), rhobeg=s["rhobeg"], rhoend=s["rhoend"])

    def make_expert(self, seed: int | None = None) -> CobylaSolver:
        x = self.expert_cfg
        return self.make_solver(budget=x["max_evals"], stop=None,
                                rhobeg=x.get("rhobeg", self.solver_cfg["rhobeg"]))

    def make_plant(self, scenes: Sequence[Reference], seed: int | None = None, solver=None,
                   **overrides: Any) -> PointMassEnv:
        e = {**self.env_cfg, **overrides}
        return PointMassEnv(scenes, e["dt"], e["a_max"], e["noise_std"], e["max_steps"] or 200,
                            e["lost_distance"], bool(e["random_start"]), seed)

    def records(self, rollout: TensorDictBase) -> dict[str, np.ndarray]:
        nxt, n = rollout["next"], rollout.batch_size[0]
        s, u = nxt["state"].double().numpy(), nxt["mpc", "solution"][:, 0].double().numpy()
        return {**self.solver_records(rollout, "plan_error"), "x": s[:, 0], "y": s[:, 1],
                "error": self.column(nxt, "error", n), "ax": u[:, 0], "ay": u[:, 1]}

    def summarize(self, episode: Episode) -> dict:
        return {**self.generic_summary(episode),
                "error_mean": float(episode.records["error"].mean())}

    def step_metrics(self, next_td: TensorDictBase) -> dict[str, float]:
        return {"error": float(next_td["error"].mean())}
