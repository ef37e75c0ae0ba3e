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

:func:`prepare_map` adds the per-map constants the distances would compute on every call
(edge and segment fields), and :func:`local_map` crops them with the map. On CPU without
autograd the cost's elementwise chains, the distances' fused multiply-adds and minima,
and the crop's arithmetic around its norms run as compiled kernels
(:mod:`~torchrl_warmstart.problems.navigation.kernels`); the square roots, norms and sums
stay torch's, and every value is the torch chain's, bit for bit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch

from torchrl_warmstart.problems.navigation import kernels
from torchrl_warmstart.problems.navigation.maps.geometry import (_segment_clamps, edge_table,
                                                                 min_polygon_sdf,
                                                                 min_sdf_from_fields,
                                                                 polygon_fields, polygon_sdf,
                                                                 road_distance,
                                                                 road_distance_from_fields,
                                                                 segment_fields)

__all__ = [
    "NavCostWeights",
    "navigation_cost",
    "navigation_cost_terms",
    "cost_term_stack",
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


#: the per-step terms, in the order of :func:`cost_term_stack`
_TERMS = ("throttle", "steer", "speed", "obstacle", "border", "goal")


def _hinge2(x: torch.Tensor, scale: float) -> torch.Tensor:
    h = x.clamp_min(0.0) * (1.0 / scale)
    return h * h


def _obstacle_distance(xy: torch.Tensor, map_t: dict) -> torch.Tensor | None:
    """Signed distance ``[...]`` to the nearest obstacle (``None`` without obstacles), from
    the precomputed edge constants when the map has them for ``xy``'s dtype."""
    obstacles = map_t["obstacles"]
    if obstacles.shape[0] == 0:
        return None
    table = map_t.get("edge_table")
    if table is not None:
        return min_polygon_sdf(xy, table)
    fields = map_t.get("obstacle_fields")
    if fields is not None and fields[0] is obstacles and fields[1].dtype == xy.dtype \
            and fields[1].device == xy.device:
        return min_sdf_from_fields(xy, fields[1])
    return polygon_sdf(xy, obstacles).amin(-1)


def _road_distance(xy: torch.Tensor, map_t: dict) -> torch.Tensor:
    """Distance ``[...]`` to the centerline, from the precomputed segment constants when the
    map has them for ``xy``'s dtype and its ``extend_ends``."""
    ends = map_t.get("extend_ends", (True, True))
    seg = map_t.get("segment_fields")
    if seg is not None and seg[0] is map_t["centerline"] and seg[1].dtype == xy.dtype \
            and seg[1].device == xy.device:
        clamps = seg[3] if seg[2] == ends else _segment_clamps(seg[1].shape[1], ends, seg[1])
        return road_distance_from_fields(xy, seg[1], clamps)
    return road_distance(xy, map_t["centerline"], ends)


def _point_terms(xy: torch.Tensor, v: torch.Tensor, u: torch.Tensor, map_t: dict,
                 w: NavCostWeights, v_ref: float) -> dict[str, torch.Tensor]:
    """Unweighted running terms at positions ``xy[..., 2]``: each ``[...]``."""
    r = w.vehicle_radius
    terms = {"throttle": u[..., 1] * u[..., 1], "steer": u[..., 0] * u[..., 0]}
    dv = v - v_ref
    terms["speed"] = dv * dv
    d = _obstacle_distance(xy, map_t)
    if d is not None:
        terms["obstacle"] = _hinge2(r + w.obstacle_margin - d, w.obstacle_margin) + \
            w.collision * (d < r).to(xy.dtype)
    else:
        terms["obstacle"] = torch.zeros_like(v)
    a = _road_distance(xy, map_t)
    hw = map_t["half_width"]
    terms["border"] = _hinge2(a - (hw - r - w.border_margin), w.border_margin) + \
        w.collision * (a > hw - r).to(xy.dtype)
    return terms


def _goal_term(xy: torch.Tensor, map_t: dict) -> torch.Tensor:
    dist = (xy - map_t["goal_center"]).norm(dim=-1)
    return (dist - map_t["goal_radius"]).clamp_min(0.0)


#: the kernels' constants per (map scalars, weights, v_ref, dtype); holds the map scalars
_CONSTANTS: dict[tuple, tuple] = {}


def _kernel_constants(map_t: dict, w: NavCostWeights, v_ref: float, like: torch.Tensor
                      ) -> np.ndarray:
    """The constants of :func:`~torchrl_warmstart.problems.navigation.kernels.navigation_terms`:
    the map's scalars combined by the very torch ops of :func:`_point_terms`, then rounded
    to ``like``'s dtype as torch rounds a scalar operand (cached)."""
    hw, gr = map_t["half_width"], map_t["goal_radius"]
    key = (id(hw), id(gr), w, float(v_ref), like.dtype)
    hit = _CONSTANTS.get(key)
    if hit is not None and hit[0] is hw and hit[1] is gr:
        return hit[2]
    r = w.vehicle_radius
    c = kernels.constants([float(v_ref), r + w.obstacle_margin, 1.0 / w.obstacle_margin, r,
                           w.collision, float(hw - r - w.border_margin), 1.0 / w.border_margin,
                           float(hw - r), float(gr), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0,
                           w.throttle, w.steer, w.speed, w.obstacle, w.border], like)
    if len(_CONSTANTS) >= 256:  # a handful of maps x weights in practice
        _CONSTANTS.clear()
    _CONSTANTS[key] = (hw, gr, c)
    return c


def _compiled(states: torch.Tensor, controls: torch.Tensor, map_t: dict) -> bool:
    """Whether the compiled terms (CPU, one dtype, no autograd) may score these plans."""
    return (states.shape[:-1] == controls.shape[:-1] and controls.shape[-1] >= 2
            and states.shape[-2] > 0 and states.numel() > 0
            and kernels.cpu_exact(states, controls, map_t["goal_center"]))


class KernelGeometry(NamedTuple):
    """A map dict's operands of the compiled distances (numpy views; see
    :func:`_kernel_geometry`)."""

    #: ``(seg, lo, hi, poly, unit)`` of :func:`~torchrl_warmstart.problems.navigation.kernels.navigation_distances`
    distances: tuple
    #: the goal centre ``[2]``
    goal_center: np.ndarray
    #: the number of polygons (rows of ``poly``)
    polygons: int


def _kernel_geometry(map_t: dict, like: torch.Tensor) -> KernelGeometry | None:
    """The map's segment and polygon fields as the arrays of
    :func:`~torchrl_warmstart.problems.navigation.kernels.navigation_distances`, or ``None``
    where it cannot stand in for the torch distances (a map without :func:`prepare_map`'s
    fields for ``like``'s dtype, or a torch whose ``addcmul`` is no fused multiply-add).
    Kept in the map dict, beside the tensors it was made from."""
    cl, obstacles = map_t["centerline"], map_t["obstacles"]
    table = map_t.get("edge_table")
    ends = map_t.get("extend_ends", (True, True))
    hit = map_t.get("kernel_geometry")
    if hit is not None and hit[0] is cl and hit[1] is obstacles and hit[2] is table \
            and hit[3] == ends and hit[4] == like.dtype:
        return hit[5]
    seg = map_t.get("segment_fields")
    gc = map_t["goal_center"]
    if seg is None or seg[0] is not cl or seg[1].dtype != like.dtype or seg[1].device.type != "cpu" \
            or seg[1].shape[1] == 0 or not kernels.cpu_exact(gc, like) \
            or not kernels.fma_is_addcmul():
        return None
    clamps = seg[3] if seg[2] == ends else _segment_clamps(seg[1].shape[1], ends, seg[1])
    n_seg = seg[1].shape[1]
    lo, hi = ((torch.zeros(n_seg, dtype=like.dtype), torch.ones(n_seg, dtype=like.dtype))
              if isinstance(clamps[0], float) else clamps)
    if obstacles.shape[0] == 0 or (table is not None and table.shape[0] == 0):
        poly = like.new_empty((0, 1, 8))
    elif table is not None:
        poly = table.to(like.dtype)[None]
    else:
        fields = map_t.get("obstacle_fields")
        if fields is None or fields[0] is not obstacles or fields[1].dtype != like.dtype:
            return None
        poly = fields[1]
    geo = KernelGeometry((seg[1].numpy(), lo.numpy(), hi.numpy(), poly.contiguous().numpy(),
                          kernels.constants([0.0, 1.0], like)), gc.numpy(), poly.shape[0])
    map_t["kernel_geometry"] = (cl, obstacles, table, ends, like.dtype, geo)
    return geo


def _kernel_operands(states: torch.Tensor, controls: torch.Tensor, map_t: dict, g0: int,
                     goal: bool) -> tuple:
    """The numpy operands of the term kernels: ``u, states, dist, parity, gd`` (flattened
    batch); ``dist`` and ``parity`` by :func:`~torchrl_warmstart.problems.navigation.kernels.navigation_distances`
    and torch's square root, or from the torch distances where that cannot stand in."""
    h = states.shape[-2]
    xy = states[..., :2]
    n = states.numel() // (h * states.shape[-1])
    st = states.reshape(n, h, states.shape[-1]).numpy()
    geo = _kernel_geometry(map_t, states)
    if geo is not None:
        m = geo.polygons
        d2 = torch.empty(n * h, 1 + m, dtype=states.dtype)
        parity = torch.empty(n * h, m, dtype=torch.uint8)
        kernels.navigation_distances(st, *geo.distances, d2.numpy(), parity.numpy())
        dist = d2.sqrt_()
    else:
        d = _obstacle_distance(xy, map_t)
        a = _road_distance(xy, map_t)
        dist = (a if d is None else torch.stack([a, d], -1)).reshape(n * h, -1)
        parity = torch.zeros(n * h, dist.shape[1] - 1, dtype=torch.uint8)
    gd = (xy[..., g0:, :] - map_t["goal_center"]).norm(dim=-1).reshape(n, h - g0) if goal \
        else states.new_empty((n, 0))
    return (controls.reshape(n, h, controls.shape[-1]).numpy(), st, dist.numpy(),
            parity.numpy(), gd.numpy())


def cost_term_stack(states: torch.Tensor, controls: torch.Tensor, map_tensors: dict,
                    weights: NavCostWeights = NavCostWeights(), v_ref: float = 8.0
                    ) -> torch.Tensor:
    """:func:`navigation_cost_terms` stacked: ``[6, ..., H]`` in the order ``throttle, steer,
    speed, obstacle, border, goal`` (one tensor to reduce; compiled on CPU without autograd,
    the same numbers as the torch terms, bit for bit)."""
    h = states.shape[-2]
    g0 = h - min(weights.goal_steps, h)
    if not _compiled(states, controls, map_tensors):
        t = navigation_cost_terms(states, controls, map_tensors, weights, v_ref)
        return torch.stack(list(t.values()))
    ops = _kernel_operands(states, controls, map_tensors, g0, True)
    out = torch.empty((6,) + states.shape[:-1], dtype=states.dtype)
    kernels.navigation_terms(*ops, _kernel_constants(map_tensors, weights, v_ref, states),
                             out.view(6, -1, h).numpy())
    return out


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
    if _compiled(states, controls, map_tensors):
        stack = cost_term_stack(states, controls, map_tensors, weights, v_ref)
        return dict(zip(_TERMS, stack.unbind(0)))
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
    g = min(w.goal_steps, states.shape[-2])
    goal = g > 0 and w.goal != 0
    if _compiled(states, controls, map_tensors):
        h = states.shape[-2]
        ops = _kernel_operands(states, controls, map_tensors, h - g, goal)
        running = torch.empty(states.shape[:-1], dtype=states.dtype)
        goal_terms = torch.empty(ops[-1].shape, dtype=states.dtype)
        kernels.navigation_running(*ops, _kernel_constants(map_tensors, w, v_ref, states),
                                   running.view(-1, h).numpy(), goal_terms.numpy())
        running = running.sum(-1)
        if goal:
            running = running + w.goal * goal_terms.view(states.shape[:-2] + (g,)).sum(-1)
        return running
    xy = states[..., :2]
    t = _point_terms(xy, states[..., 3], controls, map_tensors, w, v_ref)
    running = (w.throttle * t["throttle"] + w.steer * t["steer"] + w.speed * t["speed"]
               + w.obstacle * t["obstacle"] + w.border * t["border"]).sum(-1)
    if goal:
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
    """Adds the per-map constants :func:`local_map` and the cost need (compute once per map,
    reuse).

    Added keys: ``obstacle_center`` ``(M, 2)`` (vertex means), ``obstacle_radius``
    ``(M,)`` (bounding radius about it), ``obstacles_disjoint`` (a bool: bounding
    circles pairwise disjoint), ``all_edges`` ``(E, 8)`` (:func:`edge_table` of every
    polygon), ``edge_owner`` ``(E,)`` (the polygon of each edge), and the constants the
    cost would compute on every call, each beside the tensor it belongs to (a crop
    replaces both): ``obstacle_fields`` ``(obstacles, polygon_fields(obstacles))``,
    ``segment_fields`` ``(centerline, segment_fields(centerline), extend_ends, clamps)``
    and ``segment_vectors`` ``(centerline, starts, vectors, squared lengths)``.
    """
    if "segment_fields" in map_tensors:
        return map_tensors
    out = dict(map_tensors)
    obs = map_tensors["obstacles"]
    if "obstacle_center" not in map_tensors:
        center = obs.mean(-2)
        rad = (obs - center[:, None]).norm(dim=-1).amax(-1) if obs.shape[0] else center[:, 0]
        sep = (center[:, None] - center[None]).norm(dim=-1) - (rad[:, None] + rad[None])
        sep.fill_diagonal_(math.inf)
        d = torch.roll(obs, -1, dims=-2) - obs
        owner = torch.arange(obs.shape[0], device=obs.device)[:, None].expand(obs.shape[:2])
        out.update(obstacle_center=center, obstacle_radius=rad,
                   obstacles_disjoint=bool((sep > 0).all()), all_edges=edge_table(obs),
                   edge_owner=owner[(d * d).sum(-1) > 1e-12])
    cl = map_tensors["centerline"]
    if cl.shape[0] >= 2 and cl.is_floating_point():
        fields = segment_fields(cl)
        ends = (True, True)
        a = cl[:-1]
        d = cl[1:] - a
        out.update(obstacle_fields=(obs, polygon_fields(obs)),
                   segment_fields=(cl, fields, ends, _segment_clamps(fields.shape[1], ends, fields)),
                   segment_vectors=(cl, a, d, (d * d).sum(-1).clamp_min(1e-12)))
    return out


def _crop(map_tensors: dict, idx: torch.Tensor | None, keep: torch.Tensor | None,
          i0: int | None, i1: int | None) -> dict:
    """The :func:`local_map` dict of the kept obstacles ``idx`` (mask ``keep``) and segments
    ``i0..i1`` (``None``: the whole road, extended at both ends)."""
    out = dict(map_tensors)
    if idx is not None:
        out["obstacles"] = map_tensors["obstacles"].index_select(0, idx)
        out["obstacle_nverts"] = map_tensors["obstacle_nverts"].index_select(0, idx)
        if map_tensors["obstacles_disjoint"]:
            out["edge_table"] = map_tensors["all_edges"][keep[map_tensors["edge_owner"]]]
        fields = map_tensors.get("obstacle_fields")
        if fields is not None and fields[0] is map_tensors["obstacles"]:
            out["obstacle_fields"] = (out["obstacles"], fields[1].index_select(0, idx))
    if i0 is None:
        out["extend_ends"] = (True, True)
        return out
    cl = map_tensors["centerline"]
    out["centerline"] = cl[i0: i1 + 2]
    ends = (i0 == 0, i1 == cl.shape[0] - 2)
    out["extend_ends"] = ends
    seg = map_tensors.get("segment_fields")
    if seg is not None and seg[0] is cl and seg[2] == (True, True):
        lo, hi = seg[3]
        clamps = (0.0, 1.0) if not (ends[0] or ends[1]) else (lo[i0: i1 + 1], hi[i0: i1 + 1])
        out["segment_fields"] = (out["centerline"], seg[1][:, i0: i1 + 1], ends, clamps)
    return out


class _CropArrays:
    """A prepared map's operands of the compiled :func:`local_map` (numpy views of its
    tensors) and the buffers of the offsets and their norms, kept beside the map."""

    def __init__(self, map_tensors: dict) -> None:
        _, a, d, len2 = map_tensors["segment_vectors"]
        center = map_tensors["obstacle_center"]
        self.centerline, self.obstacles = map_tensors["centerline"], map_tensors["obstacles"]
        self.dtype = center.dtype
        self.center, self.radius = center.numpy(), map_tensors["obstacle_radius"].numpy()
        self.a, self.d, self.len2 = a.numpy(), d.numpy(), len2.numpy()
        m, n_seg = center.shape[0], a.shape[0]
        self.c_diff = torch.empty(m, 2, dtype=center.dtype)
        self.s_diff = torch.empty(n_seg, 2, dtype=center.dtype)
        self.c_norm = torch.empty(m, dtype=center.dtype)
        self.s_norm = torch.empty(n_seg, dtype=center.dtype)
        self._bind_views()
        self.keep = np.empty(m, dtype=np.bool_)
        self.constants: dict[tuple, np.ndarray] = {}
        #: ``((kept obstacles, i0, i1), crop)`` of the last call: consecutive states of an
        #: episode mostly keep the same parts
        self.last: tuple | None = None

    def _bind_views(self) -> None:
        """The numpy views of the offset and norm buffers (a pickle copies each view on its
        own, so unpickled arrays bind them again)."""
        self.c_diff_np, self.s_diff_np = self.c_diff.numpy(), self.s_diff.numpy()
        self.c_norm_np, self.s_norm_np = self.c_norm.numpy(), self.s_norm.numpy()

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind_views()


def _compiled_crop(map_tensors: dict, p: torch.Tensor, reach: float,
                   weights: NavCostWeights) -> dict | None:
    """:func:`local_map` with the arithmetic around its norms compiled (CPU; the norms stay
    torch's): the same crop, or ``None`` where the compiled path does not apply."""
    cl = map_tensors["centerline"]
    arrays = map_tensors.get("crop_arrays")
    if arrays is None or arrays.centerline is not cl \
            or arrays.obstacles is not map_tensors["obstacles"]:
        vec = map_tensors.get("segment_vectors")
        if cl.shape[0] <= 2 or vec is None or vec[0] is not cl \
                or not kernels.cpu_exact(p, cl, map_tensors["obstacle_center"]):
            return None
        arrays = map_tensors["crop_arrays"] = _CropArrays(map_tensors)
    if p.dtype != arrays.dtype or p.device.type != "cpu":
        return None
    key = (reach, weights.vehicle_radius, weights.obstacle_margin)
    c = arrays.constants.get(key)
    if c is None:
        if len(arrays.constants) >= 64:
            arrays.constants.clear()
        c = arrays.constants[key] = kernels.constants(
            [reach + weights.vehicle_radius + weights.obstacle_margin + 1e-3, 2 * reach, 1e-3,
             0.0, 1.0], p)
    kernels.local_map_offsets(p.numpy(), arrays.center, arrays.a, arrays.d, arrays.len2, c,
                              arrays.c_diff_np, arrays.s_diff_np)
    keep = arrays.keep
    torch.linalg.vector_norm(arrays.c_diff, dim=-1, out=arrays.c_norm)
    torch.linalg.vector_norm(arrays.s_diff, dim=-1, out=arrays.s_norm)
    n_keep, i0, i1 = kernels.local_map_select(arrays.c_norm_np, arrays.radius, c,
                                              arrays.s_norm_np, keep)
    key = (keep.tobytes(), i0, i1)
    last = arrays.last
    if last is not None and last[0] == key:  # the crop of the previous state: its tensors
        return dict(last[1])
    if keep.shape[0] == 0:
        out = _crop(map_tensors, None, None, i0, i1)
    else:
        out = _crop(map_tensors, torch.from_numpy(np.flatnonzero(keep)),
                    torch.from_numpy(keep.copy()), i0, i1)
    _kernel_geometry(out, p)  # kept in the dict, and so in its copies
    arrays.last = (key, out)
    return dict(out)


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
    map through :func:`prepare_map` once to skip the per-map part here. On CPU the
    arithmetic around the two norms is compiled, and a prepared map keeps its last crop:
    a state that keeps the same obstacles and segments gets those tensors again (in a new
    dict).

    Examples:
        >>> from torchrl_warmstart.problems.navigation.maps import generate_map
        >>> m = generate_map(2, "curved")
        >>> full = m.to_tensors()
        >>> loc = local_map(full, torch.tensor(m.spawn_states(8.0)[0]), reach=4.0)
        >>> loc["obstacles"].shape[0] < full["obstacles"].shape[0], loc["extend_ends"]
        (True, (True, False))
    """
    map_tensors = prepare_map(map_tensors)
    dtype = map_tensors["centerline"].dtype
    p = state[:2] if state.dim() == 1 and state.dtype == dtype else \
        state[..., :2].to(dtype).reshape(2)
    crop = _compiled_crop(map_tensors, p, reach, weights)
    if crop is not None:
        return crop
    idx = keep = i0 = i1 = None
    if map_tensors["obstacles"].shape[0] > 0:
        gap = (map_tensors["obstacle_center"] - p).norm(dim=-1) - map_tensors["obstacle_radius"]
        keep = gap <= reach + weights.vehicle_radius + weights.obstacle_margin + 1e-3
        idx = keep.nonzero().view(-1)
    cl = map_tensors["centerline"]
    if cl.shape[0] > 2:
        vec = map_tensors.get("segment_vectors")
        if vec is not None and vec[0] is cl:
            _, a, d, len2 = vec
        else:
            a = cl[:-1]
            d = cl[1:] - a
            len2 = (d * d).sum(-1).clamp_min(1e-12)
        t = (((p - a) * d).sum(-1) / len2).clamp(0.0, 1.0)
        dist = (a + t[:, None] * d - p).norm(dim=-1)
        near = torch.nonzero(dist <= dist.min() + 2 * reach + 1e-3).flatten()
        if near.numel() == 0:  # non-finite state: keep the whole road
            near = torch.tensor([0, cl.shape[0] - 2])
        i0, i1 = near[[0, -1]].tolist()  # nonzero lists the indices in ascending order
    return _crop(map_tensors, idx, keep, i0, i1)
