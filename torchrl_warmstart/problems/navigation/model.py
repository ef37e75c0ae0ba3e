"""The navigation problem as an MPPI model: bicycle rollout, map cost, obstacle/border quality.

:class:`NavigationMPPIModel` is what :class:`~torchrl_warmstart.mpc.mppi.MPPISolver`
solves for Domain B: a :class:`~torchrl_warmstart.problems.navigation.query.NavigationQuery` is
prepared into a :class:`NavigationContext` (the state tensor and a
:func:`~torchrl_warmstart.problems.navigation.cost.local_map` crop of the map around it), sampled
control sequences are rolled through :func:`fast_bicycle_rollout` and scored by
:func:`~torchrl_warmstart.problems.navigation.cost.navigation_cost`. The plan quality is the
unweighted obstacle + border cost summed over the horizon (0 for a plan that keeps the
vehicle disc beyond every margin, at least ``weights.collision`` per step in contact).
"""
from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np
import torch

from torchrl_warmstart.mpc.mppi import MPPIModel, MPPISolver
from torchrl_warmstart.mpc.solver import SolverDivergedError
from torchrl_warmstart.problems.navigation.cost import (NavCostWeights, local_map, navigation_cost,
                                                        navigation_cost_terms, prepare_map)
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
    the clamped speed is stepped in a Python loop, and on CPU only when a speed would
    leave ``[v_min, v_max]`` (a scan would change the plans' last bits, and with them the
    closed loop). ``state`` is ``[4]`` or has the batch dims of ``controls``.

    Examples:
        >>> from torchrl_warmstart.problems.vehicle.dynamics import bicycle_rollout_torch
        >>> u = torch.randn(8, 25, 2) * 0.3
        >>> s0 = torch.tensor([1.0, 2.0, 0.3, 5.0])
        >>> torch.allclose(fast_bicycle_rollout(s0, u), bicycle_rollout_torch(s0, u), atol=1e-4)
        True
    """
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
        self._weights_t: dict[tuple[torch.device, torch.dtype], torch.Tensor] = {}
        #: full prepared maps of :meth:`assess_batch`, by (map, device, dtype)
        self._full_maps: dict[tuple[int, torch.device, torch.dtype], tuple[dict, dict]] = {}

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
        if not np.all(np.isfinite(query.state)):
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

    def cost(self, context: NavigationContext, states: torch.Tensor,
             controls: torch.Tensor) -> torch.Tensor:
        return navigation_cost(states, controls, context.local, self.weights, self.v_ref)

    def quality(self, context: NavigationContext, states: torch.Tensor,
                controls: torch.Tensor) -> torch.Tensor:
        return self.assess(context, states, controls)[1]

    def assess(self, context: NavigationContext, states: torch.Tensor, controls: torch.Tensor
               ) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """Cost, quality and the weighted cost terms of ``states`` / ``controls``, in one pass."""
        t = navigation_cost_terms(states, controls, context.local, self.weights, self.v_ref)
        sums = torch.stack([t[k] for k in COST_TERMS]).sum(-1)  # [6, ...]: one reduction
        w = self._term_weights(sums)
        weighted = sums * w.view((len(COST_TERMS),) + (1,) * (sums.dim() - 1))
        cost = weighted.sum(0)
        return cost, sums[_OBSTACLE] + sums[_BORDER], dict(zip(COST_TERMS, weighted.unbind(0)))

    def _term_weights(self, like: torch.Tensor) -> torch.Tensor:
        """The weights of :data:`COST_TERMS` as a tensor on ``like``'s device and dtype (cached)."""
        key = (like.device, like.dtype)
        w = self._weights_t.get(key)
        if w is None:
            w = self._weights_t[key] = torch.tensor(
                [float(getattr(self.weights, k)) for k in COST_TERMS], device=like.device,
                dtype=like.dtype)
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
