"""The obstacle-map navigation plant (Domain B) as a TorchRL :class:`~torchrl.envs.EnvBase`.

Its action is the control ``[steer, throttle]`` actually applied; wrap it in
:class:`~torchrl_warmstart.envs.mpc_transform.MPCTransform` with ``reward_mode="plant"``
(and an :class:`~torchrl_warmstart.mpc.mppi.MPPISolver`) to get an env whose action is
the MPC's initial guess and whose reward is this plant's.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Composite, Unbounded

from torchrl_warmstart.problems.navigation.cost import NavCostWeights, navigation_cost_terms
from torchrl_warmstart.problems.navigation.maps.geometry import (polygon_sdf, ray_ranges,
                                                                 road_offset, vehicle_hits)
from torchrl_warmstart.problems.navigation.maps.navmap import NavMap
from torchrl_warmstart.problems.navigation.query import NavigationQuery
from torchrl_warmstart.problems.vehicle.dynamics import BicycleParams
from torchrl_warmstart.problems.vehicle.plant import BicyclePlant

__all__ = ["NavigationEnv", "navigation_observation_size", "NAV_STATE_FEATURES"]

#: names of the leading entries of ``"observation"`` (the range readings follow)
NAV_STATE_FEATURES = ("v", "last_steer", "last_throttle", "heading_error", "lateral_offset",
                      "goal_distance", "goal_cos", "goal_sin")


def navigation_observation_size(n_beams: int) -> int:
    """Length of the ``"observation"`` vector with ``n_beams`` range readings.

    Examples:
        >>> navigation_observation_size(16)
        24
    """
    return len(NAV_STATE_FEATURES) + int(n_beams)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class _MapGeometry:
    """Per-map constants the plant needs every step (built once per map)."""

    def __init__(self, nav_map: NavMap) -> None:
        self.map = nav_map
        self.t64 = nav_map.to_tensors(dtype=torch.float64)  # cached by the map itself
        cl = nav_map.centerline
        seg = np.diff(cl, axis=0)
        self.seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self.cum = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self.seg_heading = np.arctan2(seg[:, 1], seg[:, 0])
        self.length = float(self.cum[-1])
        pts = torch.as_tensor(np.r_[np.asarray(nav_map.spawns).reshape(-1, 3)[:, :2],
                                    nav_map.goal_center[None]], dtype=torch.float64)
        _, arc = road_offset(pts, self.t64["centerline"])
        self.spawn_arc = float(arc[:-1].min())
        self.goal_arc = float(arc[-1])

    def heading_at(self, arc: float) -> float:
        i = int(np.clip(np.searchsorted(self.cum, arc, side="right") - 1, 0,
                        len(self.seg_len) - 1))
        return float(self.seg_heading[i])

    def point_at(self, arc: float) -> np.ndarray:
        i = int(np.clip(np.searchsorted(self.cum, arc, side="right") - 1, 0,
                        len(self.seg_len) - 1))
        t = (arc - self.cum[i]) / max(self.seg_len[i], 1e-12)
        return self.map.centerline[i] + t * (self.map.centerline[i + 1] - self.map.centerline[i])


class NavigationEnv(BicyclePlant):
    """Kinematic-bicycle navigation from a spawn point to the goal disc of an obstacle map.

    The plant is the noisy bicycle of Domain A
    (:func:`~torchrl_warmstart.problems.vehicle.dynamics.bicycle_step_np`
    with ``params.noise_std`` Gaussian noise on each of the four state updates; the MPC's
    model is noise-free). Each reset picks a map uniformly and one of its spawn poses
    (left or right) uniformly, from the env's seeded RNG; the car starts at speed ``v0``.

    Observation ``"observation"`` (float32, :data:`NAV_STATE_FEATURES` then the beams)::

        [0] v                 speed (m/s)
        [1] last_steer        control applied at the previous step (rad; 0 after reset)
        [2] last_throttle     (m/s^2)
        [3] heading_error     yaw - road direction at the nearest centerline point, in [-pi, pi)
        [4] lateral_offset    signed distance from the centerline (m, + left of the driving
                              direction)
        [5] goal_distance     |goal_center - p| (m)
        [6] goal_cos          cos of the goal bearing in the vehicle frame (1: straight ahead)
        [7] goal_sin          sin of the bearing (+: goal to the left)
        [8:8+n_beams]         range readings (m, clipped to max_range) to obstacle edges and
                              road borders; beam 0 straight ahead, counter-clockwise over fov
                              (:func:`~torchrl_warmstart.problems.navigation.maps.geometry
                              .ray_ranges`)

    Also exposed: ``"state"`` (x, y, yaw, v), ``"hit"`` (this step ended with the vehicle
    disc of radius ``cost_weights.vehicle_radius`` touching an obstacle or crossing a road
    border, :func:`~torchrl_warmstart.problems.navigation.maps.geometry.vehicle_hits`),
    ``"n_hits"`` (int64,
    steps with a hit so far in the episode), ``"goal_reached"`` and ``"progress"`` (the
    decrease of ``goal_distance`` over the step, m).

    Hits: by default a hit does NOT end the episode and the car is not moved back: the
    kinematic plant has no contact model, the car keeps driving (through the obstacle or
    beside the road) and every step in contact is counted in ``n_hits`` and penalized by
    the reward's collision terms. That is the paper's metric (obstacle hits are counted
    over an episode that goes on to the goal). ``terminate_on_hit=True`` ends the episode
    (``terminated``) on the first hit instead, e.g. for training, where a step spent
    inside an obstacle teaches nothing.

    Termination: ``terminated`` when the vehicle position enters the goal disc
    (``|p - goal_center| <= goal_radius``, ``goal_reached`` set) or, with
    ``terminate_on_hit``, on a hit; ``truncated`` after ``max_steps`` steps otherwise.

    Reward of a step from state ``s_t`` with the applied (clipped) control
    ``u_t = (delta, a)`` to ``s_{t+1} = (p, yaw, v)``: minus the MPPI running cost of the
    realized step (the same terms and weights as
    :func:`~torchrl_warmstart.problems.navigation.cost.navigation_step_cost`, no goal term and no
    solve-time term, as the paper's MPPI reward) plus goal progress and a goal bonus::

        r_t = -( w_throttle a^2 + w_steer delta^2 + w_speed (v - v_ref)^2
                 + w_obstacle C_obstacle(p) + w_border C_border(p) )
              + progress_weight * (d_t - d_{t+1}) + goal_bonus * [d_{t+1} <= goal_radius]

    with ``d`` the distance to the goal centre and ``C_obstacle``, ``C_border`` the
    collision-plus-margin penalties of :mod:`torchrl_warmstart.problems.navigation.cost` (100 per
    step in contact with the default weights). Defaults: the :class:`NavCostWeights`
    defaults (``w_throttle`` 0.01, ``w_steer`` 0.1, ``w_speed`` 0.1, ``w_obstacle`` =
    ``w_border`` = 1, collision 100), ``v_ref`` 8 m/s, ``progress_weight`` 1 per metre
    (driving at ``v_ref`` straight at the goal earns ``v_ref dt`` per step) and
    ``goal_bonus`` 10. Pass the solver's weights and ``v_ref`` so the reward scores what
    the MPC optimizes (the builders do).

    Args:
        maps: a map or several; each reset picks one uniformly (seeded).
        params: vehicle parameters (the plant adds ``params.noise_std`` noise).
        steer_max: steering bound (rad); use the MPPI solver's.
        throttle_max: acceleration bound (m/s^2).
        n_beams: number of range beams.
        max_range: range-finder reach (m).
        fov: field of view of the beams (rad, default the full circle).
        cost_weights: the MPPI cost weights used in the reward; its ``vehicle_radius`` is
            the disc of the hit test.
        v_ref: reference speed of the reward's speed term (m/s).
        progress_weight: reward per metre of distance-to-goal decrease.
        goal_bonus: reward on the step that reaches the goal.
        terminate_on_hit: end the episode at the first hit (default: keep driving).
        random_start: instead of a spawn pose, start at a random collision-free pose on
            the road between the spawns and the goal (heading within 0.3 rad of the road,
            speed uniform in ``[0, v_ref]``): data diversity for expert collection and
            fine-tuning; evaluation uses the spawns.
        v0: initial speed at a spawn (m/s).
        max_steps: truncation; default 3x the steps of the road length at ``params.v_max``.
        seed: RNG seed (noise, map, spawn and random-start choice).

    Examples:
        >>> from torchrl.envs.utils import check_env_specs
        >>> from torchrl_warmstart.problems.navigation.maps import get_map
        >>> env = NavigationEnv(get_map("straight_0"), seed=0)
        >>> check_env_specs(env)
        >>> env.rollout(5)["next", "observation"].shape
        torch.Size([5, 24])
    """

    def __init__(self, maps: NavMap | Sequence[NavMap], params: BicycleParams = BicycleParams(),
                 steer_max: float = 0.6, throttle_max: float = 5.0, n_beams: int = 16,
                 max_range: float = 15.0, fov: float = 2 * math.pi,
                 cost_weights: NavCostWeights = NavCostWeights(), v_ref: float = 8.0,
                 progress_weight: float = 1.0, goal_bonus: float = 10.0,
                 terminate_on_hit: bool = False, random_start: bool = False, v0: float = 0.0,
                 max_steps: int | None = None, seed: int | None = None,
                 device: torch.device | str = "cpu") -> None:
        super().__init__(params, steer_max, throttle_max, seed=seed, device=device)
        self.maps = [maps] if isinstance(maps, NavMap) else list(maps)
        if not self.maps:
            raise ValueError("NavigationEnv needs at least one map")
        for m in self.maps:
            if not m.spawns:
                raise ValueError(f"map {m.name!r} has no spawn pose")
        if n_beams < 1 or not max_range > 0:
            raise ValueError(f"n_beams must be >= 1 and max_range > 0, got {n_beams}, {max_range}")
        self.n_beams = int(n_beams)
        self.max_range = float(max_range)
        self.fov = float(fov)
        self.cost_weights = cost_weights
        self.v_ref = float(v_ref)
        self.progress_weight = float(progress_weight)
        self.goal_bonus = float(goal_bonus)
        self.terminate_on_hit = bool(terminate_on_hit)
        self.random_start = bool(random_start)
        self.v0 = float(v0)
        self._max_steps_cfg = max_steps
        self._geo = [_MapGeometry(m) for m in self.maps]
        self._make_specs()
        self.map_index = 0
        self.spawn_index = 0
        self._pinned: tuple[int | None, int | None] = (None, None)
        self._goal_dist = 0.0
        self._n_hits = 0
        self.last_cost_terms: dict[str, float] = {}
        if seed is not None:
            self.set_seed(seed)

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        dev = self.device
        obs_dim = navigation_observation_size(self.n_beams)
        self.observation_spec = Composite(
            observation=Unbounded(shape=(obs_dim,), dtype=torch.float32, device=dev),
            state=Unbounded(shape=(4,), dtype=torch.float32, device=dev),
            hit=Binary(n=1, shape=(1,), dtype=torch.bool, device=dev),
            n_hits=Unbounded(shape=(1,), dtype=torch.int64, device=dev),
            goal_reached=Binary(n=1, shape=(1,), dtype=torch.bool, device=dev),
            progress=Unbounded(shape=(1,), dtype=torch.float32, device=dev),
            shape=(),
        )
        self._make_control_specs()

    # ------------------------------------------------------------------ TorchRL API
    @property
    def nav_map(self) -> NavMap:
        """The map of the current episode."""
        return self.maps[self.map_index]

    def _max_steps(self) -> int:
        if self._max_steps_cfg is not None:
            return int(self._max_steps_cfg)
        g = self._geo[self.map_index]
        return int(math.ceil(3.0 * g.length / (self.params.v_max * self.params.dt)))

    def _random_pose(self, g: _MapGeometry) -> np.ndarray | None:
        w = self.cost_weights
        lat_max = max(g.map.half_width - w.vehicle_radius - w.border_margin, 0.0)
        s_lo = g.spawn_arc
        s_hi = max(g.goal_arc - g.map.goal_radius - 5.0, s_lo)
        obstacles = g.t64["obstacles"]
        for _ in range(100):
            s = float(self._rng.uniform(s_lo, s_hi))
            lat = float(self._rng.uniform(-lat_max, lat_max))
            h = g.heading_at(s)
            p = g.point_at(s) + lat * np.array([-math.sin(h), math.cos(h)])
            if obstacles.shape[0] > 0:
                d = float(polygon_sdf(torch.as_tensor(p, dtype=torch.float64), obstacles).min())
                if d < w.vehicle_radius + w.obstacle_margin:
                    continue
            yaw = h + float(self._rng.uniform(-0.3, 0.3))
            return np.array([p[0], p[1], yaw, float(self._rng.uniform(0.0, self.v_ref))])
        return None

    def pin_start(self, map_index: int | None = None, spawn_index: int | None = None) -> None:
        """Makes the following resets use this map and/or spawn (``None``: drawn at random).

        The random draws still happen, so the noise stream does not depend on the pin.
        Evaluation uses it to run every (map, spawn) pair.

        Raises:
            IndexError: for an index out of range.
        """
        if map_index is not None and not 0 <= map_index < len(self.maps):
            raise IndexError(f"map_index {map_index} out of range for {len(self.maps)} map(s)")
        if spawn_index is not None:
            allowed = len(self.maps[map_index].spawns) if map_index is not None else \
                min(len(m.spawns) for m in self.maps)
            if not 0 <= spawn_index < allowed:
                raise IndexError(f"spawn_index {spawn_index} out of range ({allowed} spawns)")
        self._pinned = (map_index, spawn_index)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        self.map_index = int(self._rng.integers(len(self.maps))) if len(self.maps) > 1 else 0
        if self._pinned[0] is not None:
            self.map_index = self._pinned[0]
        g = self._geo[self.map_index]
        self.spawn_index = int(self._rng.integers(len(g.map.spawns)))
        if self._pinned[1] is not None:
            self.spawn_index = self._pinned[1]
        state = self._random_pose(g) if self.random_start else None
        if state is None:
            x, y, yaw = g.map.spawns[self.spawn_index]
            state = np.array([x, y, yaw, self.v0])
        self._state = state
        self._last_u = np.zeros(2)
        self._n_hits = 0
        self._steps = 0
        self.last_cost_terms = {}
        out, self._goal_dist = self._observe()
        hit = self._hit()
        out.update(self._flags(hit=hit, goal=False, progress=0.0))
        out.update(self.full_done_spec.zero())
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        u = self._apply_control(tensordict)
        out, dist = self._observe()
        progress = self._goal_dist - dist
        self._goal_dist = dist
        hit = self._hit()
        self._n_hits += int(hit)
        goal = dist <= self.nav_map.goal_radius
        reward = -self._step_cost(u) + self.progress_weight * progress \
            + (self.goal_bonus if goal else 0.0)
        out.update(self._flags(hit=hit, goal=goal, progress=progress))
        terminated = goal or (self.terminate_on_hit and hit)
        truncated = (not terminated) and self._steps >= self._max_steps()
        out.set("reward", torch.tensor([reward], dtype=torch.float32, device=self.device))
        self._done_entries(out, terminated, truncated)
        return out

    # ------------------------------------------------------------------ helpers
    def _step_cost(self, u: np.ndarray) -> float:
        """The MPPI running cost of the realized step (weighted terms kept in last_cost_terms)."""
        g = self._geo[self.map_index]
        s = torch.as_tensor(self._state, dtype=torch.float64).view(1, 4)
        c = torch.as_tensor(u, dtype=torch.float64).view(1, 2)
        terms = navigation_cost_terms(s, c, g.t64, self.cost_weights, self.v_ref)
        w = self.cost_weights
        weighted = {k: float(getattr(w, k) * terms[k][0])
                    for k in ("throttle", "steer", "speed", "obstacle", "border")}
        self.last_cost_terms = weighted
        return sum(weighted.values())

    def _hit(self) -> bool:
        g = self._geo[self.map_index]
        t = g.t64
        p = torch.as_tensor(self._state[:2], dtype=torch.float64)
        return bool(vehicle_hits(p, self.cost_weights.vehicle_radius, t["obstacles"],
                                 t["obstacle_nverts"], t["centerline"], t["half_width"]))

    def _flags(self, hit: bool, goal: bool, progress: float) -> dict:
        dev = self.device
        return {"hit": torch.tensor([hit], dtype=torch.bool, device=dev),
                "n_hits": torch.tensor([self._n_hits], dtype=torch.int64, device=dev),
                "goal_reached": torch.tensor([goal], dtype=torch.bool, device=dev),
                "progress": torch.tensor([progress], dtype=torch.float32, device=dev)}

    def _observe(self) -> tuple[TensorDict, float]:
        """Observation and state entries, and the distance to the goal (float64)."""
        g = self._geo[self.map_index]
        t = g.t64
        x, y, yaw, v = self._state
        pose = torch.as_tensor(self._state[:3], dtype=torch.float64)
        lat, arc = road_offset(pose[:2], t["centerline"])
        heading_err = _wrap(yaw - g.heading_at(float(arc)))
        gx, gy = g.map.goal_center[0] - x, g.map.goal_center[1] - y
        c, s = math.cos(yaw), math.sin(yaw)
        lx, ly = c * gx + s * gy, -s * gx + c * gy
        dist = math.hypot(lx, ly)
        gc, gs = (lx / dist, ly / dist) if dist > 1e-9 else (1.0, 0.0)
        ranges = ray_ranges(pose, self.n_beams, self.max_range, t["obstacles"],
                            t["obstacle_nverts"], t["centerline"], t["half_width"], self.fov)
        head = np.array([v, self._last_u[0], self._last_u[1], heading_err, float(lat), dist,
                         gc, gs])
        dev = self.device
        obs = torch.cat([torch.as_tensor(head, dtype=torch.float32),
                         ranges.to(torch.float32)]).to(dev)
        td = TensorDict(
            {"observation": obs,
             "state": torch.as_tensor(self._state, dtype=torch.float32, device=dev)},
            batch_size=[], device=dev)
        return td, dist

    def mpc_query(self) -> NavigationQuery:
        """The MPC problem at the current (measured) state, for the MPC transform.

        The map tensors are the map's cached float32 CPU tensors (built once per map, the
        same dict object every step, so the solver's per-map preparation is reused too).
        """
        return NavigationQuery.from_map(self.nav_map, self._state.copy(), self._last_u.copy())

    @property
    def goal_distance(self) -> float:
        """Distance from the vehicle position to the goal centre (m)."""
        return float(self._goal_dist)
