"""The MPPI navigation objective (the paper's), as pure batched torch functions.

Per horizon step ``k``::

    w_throttle a_k^2 + w_steer delta_k^2 + w_speed (v_k - v_ref)^2
        + w_obstacle C_obstacle(x_k) + w_border C_border(x_k)

summed over the horizon, plus ``w_goal C_goal(x_k)`` on the last ``goal_steps`` steps.
With ``r`` the vehicle radius, ``m`` the obstacle margin, ``d`` the signed distance
to the nearest polygon, ``l`` the lateral offset from the centerline, ``hw`` the
half-width and ``mb`` the border margin:

- ``C_obstacle = collision [d < r] + relu((r + m - d) / m)^2``: a large penalty once
  the vehicle disc touches an obstacle, smooth and zero beyond the inflated margin;
- ``C_border = collision [|l| > hw - r] + relu((|l| - (hw - r - mb)) / mb)^2``;
- ``C_goal = relu(|p - goal_center| - goal_radius)`` (m).

The cost works on the full map tensors or on a :func:`local_map` crop around the
state (exactly the same values for every trajectory that starts at that state, much
faster: a 0.5 s horizon reaches only a few metres).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from torchrl_warmstart.problems.navigation.maps.geometry import (edge_table, min_polygon_sdf,
                                                                 polygon_sdf, road_distance)

__all__ = [
    "NavCostWeights",
    "navigation_cost",
    "navigation_cost_terms",
    "navigation_step_cost",
    "local_map",
    "prepare_map",
]


@dataclass(frozen=True)
class NavCostWeights:
    """Weights and margins of the navigation cost (see the module docstring).

    Defaults: obstacles and borders dominate (one step in collision costs as much as
    100 m^2/s^2 of speed error); the goal term (1 per metre on each of the last 3 steps)
    pulls the plan forward; the speed term keeps it near ``v_ref``; the small control
    terms break ties towards gentle plans.

    Attributes:
        throttle: ``w1`` on throttle^2 ((m/s^2)^-2).
        steer: ``w2`` on steer^2 (rad^-2).
        speed: ``w3`` on (v - v_ref)^2.
        obstacle: ``w4`` on C_obstacle.
        border: ``w5`` on C_border.
        goal: ``w6`` on C_goal (per metre).
        goal_steps: number of final steps that carry the goal term.
        vehicle_radius: radius ``r`` of the vehicle disc (m).
        obstacle_margin: ``m``, the smooth zone beyond contact (m).
        border_margin: ``mb`` (m).
        collision: the contact penalty inside C_obstacle and C_border.
    """

    throttle: float = 0.01
    steer: float = 0.1
    speed: float = 0.1
    obstacle: float = 1.0
    border: float = 1.0
    goal: float = 1.0
    goal_steps: int = 3
    vehicle_radius: float = 1.0
    obstacle_margin: float = 0.5
    border_margin: float = 0.3
    collision: float = 100.0


def _hinge2(x: torch.Tensor, scale: float) -> torch.Tensor:
    h = x.clamp_min(0.0) * (1.0 / scale)
    return h * h


def _point_terms(xy: torch.Tensor, v: torch.Tensor, u: torch.Tensor, map_t: dict,
                 w: NavCostWeights, v_ref: float) -> dict[str, torch.Tensor]:
    """Unweighted running terms at positions ``xy[..., 2]``: each ``[...]``."""
    r = w.vehicle_radius
    terms = {"throttle": u[..., 1] * u[..., 1], "steer": u[..., 0] * u[..., 0]}
    dv = v - v_ref
    terms["speed"] = dv * dv
    obstacles = map_t["obstacles"]
    if obstacles.shape[0] > 0:
        table = map_t.get("edge_table")
        d = polygon_sdf(xy, obstacles).amin(-1) if table is None else min_polygon_sdf(xy, table)
        terms["obstacle"] = _hinge2(r + w.obstacle_margin - d, w.obstacle_margin) + \
            w.collision * (d < r).to(xy.dtype)
    else:
        terms["obstacle"] = torch.zeros_like(v)
    a = road_distance(xy, map_t["centerline"], map_t.get("extend_ends", (True, True)))
    hw = map_t["half_width"]
    terms["border"] = _hinge2(a - (hw - r - w.border_margin), w.border_margin) + \
        w.collision * (a > hw - r).to(xy.dtype)
    return terms


def _goal_term(xy: torch.Tensor, map_t: dict) -> torch.Tensor:
    dist = (xy - map_t["goal_center"]).norm(dim=-1)
    return (dist - map_t["goal_radius"]).clamp_min(0.0)


def navigation_cost_terms(states: torch.Tensor, controls: torch.Tensor, map_tensors: dict,
                          weights: NavCostWeights = NavCostWeights(), v_ref: float = 8.0
                          ) -> dict[str, torch.Tensor]:
    """The unweighted per-step terms, each ``[..., H]`` (``goal`` is 0 before the last steps).

    Args:
        states: ``[..., H, 4]`` predicted states after each control.
        controls: ``[..., H, 2]`` ``(steer, throttle)``.
        map_tensors: :meth:`NavMap.to_tensors` or :func:`local_map` output.
        weights: weights and margins.
        v_ref: reference speed (m/s).
    """
    xy = states[..., :2]
    terms = _point_terms(xy, states[..., 3], controls, map_tensors, weights, v_ref)
    g = states.shape[-2] - min(weights.goal_steps, states.shape[-2])
    goal = torch.zeros_like(terms["speed"])
    goal[..., g:] = _goal_term(xy[..., g:, :], map_tensors)
    terms["goal"] = goal
    return terms


def navigation_cost(states: torch.Tensor, controls: torch.Tensor, map_tensors: dict,
                    weights: NavCostWeights = NavCostWeights(), v_ref: float = 8.0
                    ) -> torch.Tensor:
    """Total cost of each trajectory: ``[..., H, 4]``, ``[..., H, 2]`` -> ``[...]``.

    Examples:
        >>> from torchrl_warmstart.problems.navigation.maps import generate_map
        >>> from torchrl_warmstart.problems.vehicle.dynamics import bicycle_rollout_torch
        >>> m = generate_map(0)
        >>> s0 = torch.tensor(m.spawn_states(v0=8.0)[0], dtype=torch.float32)
        >>> u = torch.zeros(3, 25, 2)
        >>> c = navigation_cost(bicycle_rollout_torch(s0, u), u, m.to_tensors())
        >>> c.shape, bool(torch.all(c == c[0]))
        (torch.Size([3]), True)
    """
    w = weights
    xy = states[..., :2]
    t = _point_terms(xy, states[..., 3], controls, map_tensors, w, v_ref)
    running = (w.throttle * t["throttle"] + w.steer * t["steer"] + w.speed * t["speed"]
               + w.obstacle * t["obstacle"] + w.border * t["border"]).sum(-1)
    g = min(w.goal_steps, states.shape[-2])
    if g > 0 and w.goal != 0:
        running = running + w.goal * _goal_term(xy[..., -g:, :], map_tensors).sum(-1)
    return running


def navigation_step_cost(state: torch.Tensor, control: torch.Tensor, map_tensors: dict,
                         weights: NavCostWeights = NavCostWeights(), v_ref: float = 8.0,
                         goal: bool = False) -> torch.Tensor:
    """The cost of one step (``state[..., 4]`` after ``control[..., 2]``) -> ``[...]``.

    Summing it over the horizon with ``goal=True`` on the last ``goal_steps`` steps gives
    :func:`navigation_cost`; it is the ``running_cost`` for step-wise MPPI code such as
    ``pytorch_mppi``.
    """
    w = weights
    xy = state[..., :2]
    t = _point_terms(xy, state[..., 3], control, map_tensors, w, v_ref)
    c = (w.throttle * t["throttle"] + w.steer * t["steer"] + w.speed * t["speed"]
         + w.obstacle * t["obstacle"] + w.border * t["border"])
    if goal and w.goal != 0:
        c = c + w.goal * _goal_term(xy, map_tensors)
    return c


def prepare_map(map_tensors: dict) -> dict:
    """Adds the per-map constants :func:`local_map` needs (compute once per map, reuse).

    Added keys: ``obstacle_center`` ``(M, 2)`` (vertex means), ``obstacle_radius``
    ``(M,)`` (bounding radius about it), ``obstacles_disjoint`` (a bool: bounding
    circles pairwise disjoint), ``all_edges`` ``(E, 8)`` (:func:`edge_table` of every
    polygon) and ``edge_owner`` ``(E,)`` (the polygon of each edge).
    """
    if "obstacle_center" in map_tensors:
        return map_tensors
    out = dict(map_tensors)
    obs = map_tensors["obstacles"]
    center = obs.mean(-2)
    rad = (obs - center[:, None]).norm(dim=-1).amax(-1) if obs.shape[0] else center[:, 0]
    sep = (center[:, None] - center[None]).norm(dim=-1) - (rad[:, None] + rad[None])
    sep.fill_diagonal_(math.inf)
    d = torch.roll(obs, -1, dims=-2) - obs
    owner = torch.arange(obs.shape[0], device=obs.device)[:, None].expand(obs.shape[:2])
    out.update(obstacle_center=center, obstacle_radius=rad,
               obstacles_disjoint=bool((sep > 0).all()), all_edges=edge_table(obs),
               edge_owner=owner[(d * d).sum(-1) > 1e-12])
    return out


def local_map(map_tensors: dict, state: torch.Tensor, reach: float,
              weights: NavCostWeights = NavCostWeights()) -> dict:
    """The part of the map that can matter to plans starting at ``state``.

    ``reach`` bounds how far any predicted position gets from ``state[:2]`` (for the
    bicycle: ``max(v0, v_max) * dt * H``). Kept: obstacles whose bounding circle comes
    within ``reach + vehicle_radius + obstacle_margin`` (the others add exactly 0), and
    the contiguous centerline stretch holding every segment within ``d0 + 2 reach`` of
    the state (``d0``: its distance to the centerline), which holds the nearest
    segment of every reachable point. ``extend_ends`` (a tuple of bools, not a tensor)
    tells :func:`~torchrl_warmstart.problems.navigation.maps.geometry.road_distance` whether the
    crop still
    ends where the road does. When the polygons' bounding circles are pairwise
    disjoint, ``edge_table`` holds the kept polygons' flattened edges for the faster
    :func:`~torchrl_warmstart.problems.navigation.maps.geometry.min_polygon_sdf` (same values).
    Pass the
    map through :func:`prepare_map` once to skip the per-map part here.

    Examples:
        >>> from torchrl_warmstart.problems.navigation.maps import generate_map
        >>> m = generate_map(2, "curved")
        >>> full = m.to_tensors()
        >>> loc = local_map(full, torch.tensor(m.spawn_states(8.0)[0]), reach=4.0)
        >>> loc["obstacles"].shape[0] < full["obstacles"].shape[0], loc["extend_ends"]
        (True, (True, False))
    """
    map_tensors = prepare_map(map_tensors)
    p = state[..., :2].to(map_tensors["centerline"].dtype).reshape(2)
    out = dict(map_tensors)
    if map_tensors["obstacles"].shape[0] > 0:
        gap = (map_tensors["obstacle_center"] - p).norm(dim=-1) - map_tensors["obstacle_radius"]
        keep = gap <= reach + weights.vehicle_radius + weights.obstacle_margin + 1e-3
        out["obstacles"] = map_tensors["obstacles"][keep]
        out["obstacle_nverts"] = map_tensors["obstacle_nverts"][keep]
        if map_tensors["obstacles_disjoint"]:
            out["edge_table"] = map_tensors["all_edges"][keep[map_tensors["edge_owner"]]]
    cl = map_tensors["centerline"]
    if cl.shape[0] > 2:
        a = cl[:-1]
        d = cl[1:] - a
        t = (((p - a) * d).sum(-1) / (d * d).sum(-1).clamp_min(1e-12)).clamp(0.0, 1.0)
        dist = (a + t[:, None] * d - p).norm(dim=-1)
        near = torch.nonzero(dist <= dist.min() + 2 * reach + 1e-3).flatten()
        if near.numel() == 0:  # non-finite state: keep the whole road
            near = torch.tensor([0, cl.shape[0] - 2])
        i0, i1 = int(near.min()), int(near.max())
        out["centerline"] = cl[i0: i1 + 2]
        out["extend_ends"] = (i0 == 0, i1 == cl.shape[0] - 2)
    else:
        out["extend_ends"] = (True, True)
    return out
