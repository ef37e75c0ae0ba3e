"""The navigation problem as an MPPI model: bicycle rollout, map cost, obstacle/border quality.

:class:`NavigationMPPIModel` is what :class:`~torchrl_warmstart.mpc.mppi.MPPISolver`
solves for Domain B: a :class:`~torchrl_warmstart.problems.navigation.query.NavigationQuery` is
prepared into a :class:`NavigationContext` (the state tensor and a
:func:`~torchrl_warmstart.problems.navigation.cost.local_map` crop of the map around it), sampled
control sequences are rolled through :func:`fast_bicycle_rollout` and scored by
:func:`~torchrl_warmstart.problems.navigation.cost.navigation_cost`. The plan quality is the
unweighted obstacle + border cost summed over the horizon (0 for a plan that keeps the
vehicle disc beyond every margin, at least ``weights.collision`` per step in contact).

On CPU the solver's evaluations (:meth:`NavigationMPPIModel.rollout_cost`, ``rollout_assess``)
are fused: three compiled kernels (:mod:`~torchrl_warmstart.problems.navigation.kernels`) on
buffers kept by the model, and the few torch ops they cannot reproduce (``tan``, ``cos``,
``sin``, ``sqrt``, the goal norm, the sums); the numbers are those of ``rollout`` and
``cost``/``assess``, bit for bit. Elsewhere (CUDA, autograd, another dtype, a subclass
with its own ``rollout``/``cost``/``assess``) the torch ops run.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np
import torch

from torchrl_warmstart.mpc.mppi import MPPIModel, MPPISolver
from torchrl_warmstart.mpc.solver import SolverDivergedError
from torchrl_warmstart.problems.navigation import kernels
from torchrl_warmstart.problems.navigation.cost import (NavCostWeights, _kernel_constants,
                                                        _kernel_geometry, cost_term_stack,
                                                        local_map, navigation_cost, prepare_map)
from torchrl_warmstart.problems.navigation.query import NavigationQuery
from torchrl_warmstart.problems.vehicle.dynamics import BicycleParams

__all__ = ["NavigationContext", "NavigationMPPIModel", "fast_bicycle_rollout",
           "navigation_mppi"]

#: the weighted terms of the navigation cost, in the order they are reported
COST_TERMS = ("throttle", "steer", "speed", "obstacle", "border", "goal")
_OBSTACLE, _BORDER = COST_TERMS.index("obstacle"), COST_TERMS.index("border")


def fast_bicycle_rollout(state: torch.Tensor, controls: torch.Tensor,
                         params: BicycleParams = BicycleParams()) -> torch.Tensor:
    """Noise-free bicycle rollout ``state[4]``, ``controls[..., H, 2]`` -> ``[..., H, 4]``.

    The same model as :func:`~torchrl_warmstart.problems.vehicle.dynamics.bicycle_rollout_torch`
    (equal up to float round-off), with the position and yaw updates as cumulative sums: only
    the clamped speed is stepped sequentially, and on CPU only when a speed would
    leave ``[v_min, v_max]`` (a scan would change the plans' last bits, and with them the
    closed loop). ``state`` is ``[4]`` or has the batch dims of ``controls``. On CPU without
    autograd the chain runs as two compiled kernels around torch's ``tan``/``cos``/``sin``
    (:func:`~torchrl_warmstart.problems.navigation.kernels.bicycle_speed_yaw`: no Python loop
    over the horizon), the same numbers bit for bit.

    Examples:
        >>> from torchrl_warmstart.problems.vehicle.dynamics import bicycle_rollout_torch
        >>> u = torch.randn(8, 25, 2) * 0.3
        >>> s0 = torch.tensor([1.0, 2.0, 0.3, 5.0])
        >>> torch.allclose(fast_bicycle_rollout(s0, u), bicycle_rollout_torch(s0, u), atol=1e-4)
        True
    """
    if _compiled_rollout(state, controls):
        return _rollout_compiled(state, controls, params)
    dt = params.dt
    steer = controls[..., 0]
    dv = controls[..., 1] * dt
    batch = controls.shape[:-2]
    x0, y0, yaw0, v0 = (state[..., i, None] for i in range(4))
    horizon = controls.shape[-2]
    v = torch.cumsum(dv, -1).add_(v0)  # speed after each step, before the clamp
    # the speed clamp is a sequential recursion; step it only when some speed leaves the
    # bounds (the same result otherwise; on CUDA always, to avoid a host sync)
    if controls.device.type != "cpu" or bool((v.amin() < params.v_min) | (v.amax() > params.v_max)):
        vk = v0.expand(*batch, 1)
        steps = []
        for k in range(horizon):
            vk = torch.clamp(vk + dv[..., k:k + 1], params.v_min, params.v_max)
            steps.append(vk)
        v = torch.cat(steps, -1)
    v_prev = torch.cat([v0.expand(*batch, 1), v[..., :-1]], -1)
    yaw = torch.cumsum(v_prev * torch.tan(steer), -1).mul_(dt / params.wheelbase).add_(yaw0)
    yaw_prev = torch.cat([yaw0.expand(*batch, 1), yaw[..., :-1]], -1)
    step = v_prev * dt
    x = torch.cumsum(step * torch.cos(yaw_prev), -1).add_(x0)
    y = torch.cumsum(step * torch.sin(yaw_prev), -1).add_(y0)
    return torch.stack([x, y, yaw, v], -1)


def _compiled_rollout(state: torch.Tensor, controls: torch.Tensor) -> bool:
    """Whether the compiled rollout (CPU, one dtype, no autograd) may roll these controls out."""
    return (controls.dim() >= 2 and controls.shape[-1] >= 2 and controls.shape[-2] > 0
            and controls.numel() > 0 and state.shape[-1] == 4
            and (state.dim() == 1 or state.shape[:-1] == controls.shape[:-2])
            and kernels.cpu_exact(controls, state))


#: the rollout kernels' constants per (params, dtype)
_ROLLOUT_CONSTANTS: dict[tuple, np.ndarray] = {}


def _rollout_constants(params: BicycleParams, dtype: torch.dtype) -> np.ndarray:
    """``dt, v_min, v_max, dt / wheelbase`` in ``dtype`` (rounded as torch rounds a scalar)."""
    key = (params, dtype)
    c = _ROLLOUT_CONSTANTS.get(key)
    if c is None:
        c = _ROLLOUT_CONSTANTS[key] = np.asarray(
            [params.dt, params.v_min, params.v_max, params.dt / params.wheelbase],
            dtype=kernels.NUMPY_DTYPES[dtype])
    return c


def _rollout_compiled(state: torch.Tensor, controls: torch.Tensor,
                      params: BicycleParams) -> torch.Tensor:
    """:func:`fast_bicycle_rollout` by the compiled twins of its ops (the same numbers, bit
    for bit): the speed, its clamp and the yaw in one kernel, ``tan``/``cos``/``sin`` by torch,
    the positions in a second kernel."""
    c = _rollout_constants(params, controls.dtype)
    h = controls.shape[-2]
    u = controls.reshape(-1, h, controls.shape[-1])
    n = u.shape[0]
    s0 = state.reshape(-1, 4).numpy()
    states = torch.empty(controls.shape[:-1] + (4,), dtype=controls.dtype)
    out = states.view(n, h, 4).numpy()
    tan = torch.tan(controls[..., 0]).reshape(n, h)
    v_prev = torch.empty(n, h, dtype=controls.dtype)
    yaw_prev = torch.empty(n, h, dtype=controls.dtype)
    kernels.bicycle_speed_yaw(u.numpy(), tan.numpy(), s0, c, out, v_prev.numpy(), yaw_prev.numpy())
    kernels.bicycle_positions(v_prev.numpy(), torch.cos(yaw_prev).numpy(),
                              torch.sin(yaw_prev).numpy(), s0, c, out)
    return states


class _Workspace:
    """The buffers of the fused rollout and cost of plans ``[*batch, h, m]`` (CPU), kept
    across solves with their flat numpy views (nothing here leaves the model: the costs are
    fresh tensors)."""

    def __init__(self, batch: tuple, h: int, g: int, dtype: torch.dtype) -> None:
        n = int(np.prod(batch, dtype=np.int64))
        self.n, self.h, self.g, self.dtype = n, h, g, dtype
        self.states = torch.empty(n, h, 4, dtype=dtype)
        self.tan = torch.empty(batch + (h,), dtype=dtype)  # tan of the steering
        self.v_prev = torch.empty(n, h, dtype=dtype)  # the speed before each step
        self.yaw_prev = torch.empty(n, h, dtype=dtype)  # the yaw before each step
        self.cos = torch.empty(n, h, dtype=dtype)
        self.sin = torch.empty(n, h, dtype=dtype)
        self.goal_offset = torch.empty(n, g, 2, dtype=dtype)
        self.gd = torch.empty(n, g, dtype=dtype)  # the goal-centre distances
        self.running = torch.empty(batch + (h,), dtype=dtype)
        self.goal = torch.empty(batch + (g,), dtype=dtype)
        self.terms = torch.empty((len(COST_TERMS),) + batch + (h,), dtype=dtype)
        for name in ("states", "v_prev", "yaw_prev", "cos", "sin", "goal_offset", "gd"):
            setattr(self, name + "_np", getattr(self, name).numpy())
        self.tan_np = self.tan.view(n, h).numpy()
        self.running_np = self.running.view(n, h).numpy()
        self.goal_np = self.goal.view(n, g).numpy()
        self.terms_np = self.terms.view(len(COST_TERMS), n, h).numpy()
        self.m = -1
        self.c = self.u = self.u_of = None

    def set_obstacles(self, m: int) -> None:
        """Sizes the distance buffers for ``m`` polygons (the road's distance is column 0)."""
        if m != self.m:
            self.m = m
            self.d2 = torch.empty(self.n * self.h, 1 + m, dtype=self.dtype)
            self.parity = torch.empty(self.n * self.h, m, dtype=torch.uint8)
            self.d2_np, self.parity_np = self.d2.numpy(), self.parity.numpy()


class NavigationContext(NamedTuple):
    """What one navigation solve works on (unpacks as ``state, local = context``).

    Attributes:
        state: ``(x, y, yaw, v)`` on the solver's device and dtype.
        local: the :func:`~torchrl_warmstart.problems.navigation.cost.local_map` crop around it.
    """

    state: torch.Tensor
    local: dict


class NavigationMPPIModel(MPPIModel):
    """Obstacle navigation for MPPI: kinematic bicycle on a :class:`NavMap`'s local crop.

    Args:
        weights: cost weights and margins (:class:`NavCostWeights` or a dict of its fields).
        params: the MPC's internal (noise-free) vehicle model.
        v_ref: reference speed (m/s).

    Examples:
        >>> from torchrl_warmstart.problems.navigation.maps import generate_map
        >>> from torchrl_warmstart.mpc.mppi import MPPISolver
        >>> m = generate_map(0)
        >>> solver = MPPISolver(NavigationMPPIModel(), u_max=(0.6, 5.0),
        ...                     noise_sigma=(0.3, 1.5), num_samples=64, seed=0)
        >>> q = NavigationQuery.from_map(m, m.spawn_states(v0=5.0)[0])
        >>> res = solver.solve(q, np.zeros((25, 2)))
        >>> res.solution.shape, sorted(res.info["cost_terms"])[:2]
        ((25, 2), ['border', 'goal'])
    """

    def __init__(self, weights: NavCostWeights | dict = NavCostWeights(),
                 params: BicycleParams = BicycleParams(), v_ref: float = 8.0) -> None:
        self.weights = NavCostWeights(**weights) if isinstance(weights, dict) else weights
        self.params = params
        self.v_ref = float(v_ref)
        self._map_cache: tuple[int, torch.device, torch.dtype, dict] | None = None
        self._weights_t: dict[tuple[torch.device, torch.dtype, int], torch.Tensor] = {}
        #: full prepared maps of :meth:`assess_batch`, by (map, device, dtype)
        self._full_maps: dict[tuple[int, torch.device, torch.dtype], tuple[dict, dict]] = {}
        #: the fused rollout and cost's buffers, by (plans' shape but the controls, dtype)
        self._workspaces: dict[tuple, _Workspace] = {}
        self._state_np: tuple | None = None
        self._cost_c: tuple | None = None
        cls = type(self)
        self._fusable = (cls.rollout is NavigationMPPIModel.rollout
                         and cls.cost is NavigationMPPIModel.cost
                         and cls.assess is NavigationMPPIModel.assess)

    def __setstate__(self, state: dict) -> None:
        # the caches hold views and identities (``is`` checks, ``id()`` keys) of objects a
        # pickle copies: an unpickled model starts them afresh (the same numbers)
        self.__dict__.update(state)
        self._map_cache = self._state_np = self._cost_c = None
        self._full_maps, self._workspaces = {}, {}

    def _on_device(self, map_tensors: dict, device: torch.device, dtype: torch.dtype) -> dict:
        cached = self._map_cache
        if cached is not None and cached[0] is map_tensors and cached[1:3] == (device, dtype):
            return cached[3]
        moved = prepare_map({k: (v.to(device, dtype) if v.is_floating_point() else v.to(device))
                             if torch.is_tensor(v) else v for k, v in map_tensors.items()})
        self._map_cache = (map_tensors, device, dtype, moved)
        return moved

    def prepare(self, query: NavigationQuery, horizon: int, device: torch.device,
                dtype: torch.dtype) -> NavigationContext:
        """The state tensor and the local map a solve from ``query`` works on.

        Raises:
            SolverDivergedError: if the state is not finite.
        """
        if not all(map(math.isfinite, query.state.tolist())):
            raise SolverDivergedError(
                f"the vehicle state {query.state.tolist()} is non-finite; every plan from it "
                "would have a non-finite cost (check the simulator / state estimate)")
        state = torch.as_tensor(query.state, device=device, dtype=dtype)
        reach = max(float(query.state[3]), self.params.v_max) * self.params.dt * horizon
        local = local_map(self._on_device(query.map_tensors, device, dtype), state, reach,
                          self.weights)
        return NavigationContext(state, local)

    def rollout(self, context: NavigationContext, controls: torch.Tensor) -> torch.Tensor:
        return fast_bicycle_rollout(context.state, controls, self.params)

    def rollout_cost(self, context: NavigationContext, controls: torch.Tensor) -> torch.Tensor:
        """``cost(rollout(controls))`` in one pass on CPU (three compiled kernels and the few
        torch ops they cannot reproduce: ``tan``, ``cos``, ``sin``, ``sqrt``, the goal norm
        and the sums), the same numbers bit for bit; elsewhere the two calls."""
        ws = self._fused(context, controls)
        if ws is None:
            return self.cost(context, self.rollout(context, controls), controls)
        kernels.navigation_running(ws.u, ws.states_np, ws.d2_np, ws.parity_np, ws.gd_np, ws.c,
                                   ws.running_np, ws.goal_np)
        running = ws.running.sum(-1)
        w = self.weights
        if ws.g > 0 and w.goal != 0:
            running = running + w.goal * ws.goal.sum(-1)
        return running

    def rollout_assess(self, context: NavigationContext, controls: torch.Tensor
                       ) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """``assess(rollout(controls))`` in one pass on CPU (see :meth:`rollout_cost`)."""
        ws = self._fused(context, controls)
        if ws is None:
            return self.assess(context, self.rollout(context, controls), controls)
        kernels.navigation_terms(ws.u, ws.states_np, ws.d2_np, ws.parity_np, ws.gd_np, ws.c,
                                 ws.terms_np)
        return self._weigh(ws.terms.sum(-1))

    def _fused(self, context: NavigationContext, controls: torch.Tensor) -> _Workspace | None:
        """Rolls ``controls`` out into a workspace and computes the distances the cost needs
        (its first two kernels and torch's ``tan``/``cos``/``sin``/``sqrt``/norm); ``None``
        where the fused path does not apply (not CPU, autograd, another dtype, a subclass
        with its own rollout or cost, a map without the precomputed fields)."""
        state, local = context
        if not self._fusable or controls.dim() < 2 or controls.shape[-1] < 2 \
                or controls.device.type != "cpu" or controls.dtype not in kernels.NUMPY_DTYPES \
                or controls.numel() == 0 or controls.requires_grad \
                or not (state.dim() == 1 or state.shape[:-1] == controls.shape[:-2]):
            return None
        s0 = self._state_array(state, controls.dtype)
        geo = None if s0 is None else _kernel_geometry(local, controls)
        if geo is None:
            return None
        key = (controls.shape[:-1], controls.dtype)
        ws = self._workspaces.get(key)
        if ws is None:
            if len(self._workspaces) >= 8:
                self._workspaces.clear()
            h = controls.shape[-2]
            ws = self._workspaces[key] = _Workspace(controls.shape[:-2], h,
                                                    min(self.weights.goal_steps, h),
                                                    controls.dtype)
        n, h = ws.n, ws.h
        ws.set_obstacles(geo.polygons)
        ws.c = self._cost_constants(local, controls)
        c = _rollout_constants(self.params, controls.dtype)
        if ws.u_of is not controls:  # the solver passes its one sample buffer each time
            ws.u = controls.numpy() if controls.dim() == 3 else controls.reshape(n, h, -1).numpy()
            ws.u_of = controls
        torch.tan(controls[..., 0], out=ws.tan)
        kernels.bicycle_speed_yaw(ws.u, ws.tan_np, s0, c, ws.states_np, ws.v_prev_np,
                                  ws.yaw_prev_np)
        torch.cos(ws.yaw_prev, out=ws.cos)
        torch.sin(ws.yaw_prev, out=ws.sin)
        kernels.positions_distances(ws.v_prev_np, ws.cos_np, ws.sin_np, s0, c, ws.states_np,
                                    *geo.distances, geo.goal_center, ws.d2_np, ws.parity_np,
                                    ws.goal_offset_np)
        ws.d2.sqrt_()
        torch.linalg.vector_norm(ws.goal_offset, dim=-1, out=ws.gd)
        return ws

    def _state_array(self, state: torch.Tensor, dtype: torch.dtype) -> np.ndarray | None:
        """``state`` as a numpy ``[1 or B, 4]`` view for the kernels (``None`` where they
        cannot take it); the last one is kept (a solve's evaluations share it)."""
        cached = self._state_np
        if cached is not None and cached[0] is state and cached[1] == dtype:
            return cached[2]
        ok = state.shape[-1] == 4 and kernels.cpu_exact(state) and state.dtype == dtype
        arr = state.reshape(-1, 4).numpy() if ok else None
        self._state_np = (state, dtype, arr)
        return arr

    def _cost_constants(self, local: dict, like: torch.Tensor) -> np.ndarray:
        """:func:`~torchrl_warmstart.problems.navigation.cost._kernel_constants` of the map,
        kept for the map's scalars (a crop shares them with its map)."""
        hw, gr = local["half_width"], local["goal_radius"]
        cached = self._cost_c
        if cached is not None and cached[0] is hw and cached[1] is gr and cached[2] == like.dtype:
            return cached[3]
        c = _kernel_constants(local, self.weights, self.v_ref, like)
        self._cost_c = (hw, gr, like.dtype, c)
        return c

    def cost(self, context: NavigationContext, states: torch.Tensor,
             controls: torch.Tensor) -> torch.Tensor:
        return navigation_cost(states, controls, context.local, self.weights, self.v_ref)

    def quality(self, context: NavigationContext, states: torch.Tensor,
                controls: torch.Tensor) -> torch.Tensor:
        return self.assess(context, states, controls)[1]

    def assess(self, context: NavigationContext, states: torch.Tensor, controls: torch.Tensor
               ) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """Cost, quality and the weighted cost terms of ``states`` / ``controls``, in one pass."""
        sums = cost_term_stack(states, controls, context.local, self.weights,
                               self.v_ref).sum(-1)  # [6, ...]: one reduction
        return self._weigh(sums)

    def _weigh(self, sums: torch.Tensor
               ) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """``(cost, quality, weighted terms)`` from the terms' horizon sums ``[6, ...]``."""
        weighted = sums * self._term_weights(sums)
        cost = weighted.sum(0)
        return cost, sums[_OBSTACLE] + sums[_BORDER], dict(zip(COST_TERMS, weighted.unbind(0)))

    def _term_weights(self, like: torch.Tensor) -> torch.Tensor:
        """The weights of :data:`COST_TERMS` as a tensor on ``like``'s device and dtype, shaped
        to broadcast over ``like[6, ...]`` (cached)."""
        key = (like.device, like.dtype, like.dim())
        w = self._weights_t.get(key)
        if w is None:
            w = self._weights_t[key] = torch.tensor(
                [float(getattr(self.weights, k)) for k in COST_TERMS], device=like.device,
                dtype=like.dtype).view((len(COST_TERMS),) + (1,) * (like.dim() - 1))
        return w

    def full_map(self, map_tensors: dict, device: torch.device, dtype: torch.dtype) -> dict:
        """The whole map, prepared for the cost (every obstacle, the whole road).

        :func:`~torchrl_warmstart.problems.navigation.cost.prepare_map` on ``device`` /
        ``dtype``, with the flattened ``edge_table`` when the obstacles are pairwise
        disjoint (as :func:`~torchrl_warmstart.problems.navigation.cost.local_map` keeps it)
        and the road's own ends extended. Its cost equals that of the
        :meth:`prepare` crop of any state (the crop drops only what adds exactly 0, or
        what is farther than a kept part); cached per map.
        """
        key = (id(map_tensors), torch.device(device), dtype)
        hit = self._full_maps.get(key)
        if hit is not None and hit[0] is map_tensors:
            return hit[1]
        full = dict(prepare_map({k: (v.to(device, dtype) if v.is_floating_point() else v.to(device))
                                 if torch.is_tensor(v) else v for k, v in map_tensors.items()}))
        if full["obstacles"].shape[0] > 0 and full["obstacles_disjoint"]:
            full["edge_table"] = full["all_edges"]
        full["extend_ends"] = (True, True)
        if len(self._full_maps) >= 64:  # a bounded cache (a handful of maps in practice)
            self._full_maps.clear()
        self._full_maps[key] = (map_tensors, full)  # holds the map: its id stays unique
        return full

    def assess_batch(self, queries: Sequence[NavigationQuery], controls: torch.Tensor
                     ) -> tuple[torch.Tensor, torch.Tensor]:
        """Cost and quality ``(B,)`` of one plan per query, all at once, differentiable.

        The batched equivalent of ``assess(prepare(q), rollout(prepare(q), u), u)`` row by
        row (the value the solver computes for the plan): the rows are grouped by map,
        and every group is rolled out in one call (``[b, 4]`` states, ``[b, H, 2]``
        controls) and scored on the :meth:`full_map`, whose cost is exactly the local
        crop's. ``controls`` are used as given (clip them to the bounds first, as
        :meth:`~torchrl_warmstart.mpc.mppi.MPPISolver.evaluate_plans` does); device and
        dtype are theirs.

        Args:
            queries: ``B`` navigation queries (any mix of maps).
            controls: ``[B, H, 2]`` plans (steer, throttle).

        Returns:
            ``(cost, quality)``, each ``[B]``, in the order of ``queries``; the cost
            carries the gradient w.r.t. ``controls``.

        Raises:
            ValueError: if ``controls`` is not ``[len(queries), H, 2]``.
            SolverDivergedError: if a query's state is not finite.

        Examples:
            >>> from torchrl_warmstart.problems.navigation.maps import generate_map
            >>> maps = [generate_map(0), generate_map(2, "curved")]
            >>> qs = [NavigationQuery.from_map(m, s) for m in maps for s in m.spawn_states(5.0)[:2]]
            >>> model = NavigationMPPIModel()
            >>> u = torch.zeros(len(qs), 25, 2, dtype=torch.float64, requires_grad=True)
            >>> cost, quality = model.assess_batch(qs, u)
            >>> ctx = model.prepare(qs[2], 25, torch.device("cpu"), torch.float64)
            >>> ref = model.assess(ctx, model.rollout(ctx, u[2].detach()), u[2].detach())[0]
            >>> cost.shape, bool(torch.allclose(cost[2], ref, rtol=1e-12))
            (torch.Size([4]), True)
        """
        n = len(queries)
        if controls.dim() != 3 or controls.shape[0] != n or controls.shape[-1] != 2:
            raise ValueError(f"controls must be [B={n}, H, 2] (one plan per query), got "
                             f"{tuple(controls.shape)}")
        if n == 0:
            empty = controls.new_zeros(0)
            return empty, empty
        device, dtype = controls.device, controls.dtype
        states = np.stack([q.state for q in queries])
        bad = ~np.isfinite(states).all(-1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise SolverDivergedError(
                f"the vehicle state {states[i].tolist()} (query {i}) is non-finite; every plan "
                "from it would have a non-finite cost (check the simulator / state estimate)")
        groups: dict[int, list[int]] = {}
        for i, q in enumerate(queries):
            groups.setdefault(id(q.map_tensors), []).append(i)
        s0 = torch.as_tensor(states, device=device, dtype=dtype)
        costs, quals, order = [], [], []
        for rows in groups.values():
            full = self.full_map(queries[rows[0]].map_tensors, device, dtype)
            idx = torch.as_tensor(rows, device=device)
            u = controls.index_select(0, idx)
            ctx = NavigationContext(s0.index_select(0, idx), full)
            c, q, _ = self.assess(ctx, self.rollout(ctx, u), u)
            costs.append(c)
            quals.append(q)
            order.extend(rows)
        inverse = torch.empty(n, dtype=torch.long, device=device)
        inverse[torch.as_tensor(order, device=device)] = torch.arange(n, device=device)
        return torch.cat(costs)[inverse], torch.cat(quals)[inverse]

    def describe(self, context: NavigationContext) -> dict:
        return {"num_obstacles_local": int(context.local["obstacles"].shape[0])}


def navigation_mppi(steer_max: float = 0.6, throttle_max: float = 5.0,
                    weights: NavCostWeights | dict | None = None,
                    params: BicycleParams | None = None, v_ref: float = 8.0,
                    noise_sigma=(0.3, 1.5), **solver_kwargs) -> MPPISolver:
    """The navigation MPC: the generic :class:`~torchrl_warmstart.mpc.mppi.MPPISolver` on a
    :class:`NavigationMPPIModel`, with the navigation defaults (``conf/solver/mppi.yaml``).

    Args:
        steer_max, throttle_max: the control bounds (rad, m/s^2).
        weights, params, v_ref: the model's (see :class:`NavigationMPPIModel`).
        noise_sigma: the (steer, throttle) perturbation stds.
        **solver_kwargs: the solver's other arguments (``horizon``, ``num_samples``, ...).

    Examples:
        >>> navigation_mppi(num_samples=32).model.v_ref
        8.0
    """
    model = NavigationMPPIModel(NavCostWeights() if weights is None else weights,
                                BicycleParams() if params is None else params, v_ref)
    return MPPISolver(model, u_max=(float(steer_max), float(throttle_max)),
                      noise_sigma=noise_sigma, **solver_kwargs)
