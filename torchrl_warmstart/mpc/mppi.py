"""Batched torch MPPI for the navigation domain, warm-started from an initial guess.

One iteration (Williams et al.'s MPPI with the guess as nominal sequence ``U``)::

    eps_k ~ N(0, diag(sigma^2))                     k = 1..K, each (H, 2)
    V_k   = clip(U + eps_k, -u_max, u_max);  eps_k = V_k - U
    S_k   = cost(rollout(x0, V_k), V_k) [+ lambda sum_t U_t^T Sigma^-1 eps_k,t]
    w_k   = exp(-(S_k - min S) / lambda) / sum_j exp(-(S_j - min S) / lambda)
    U    <- U + sum_k w_k eps_k

All ``K`` rollouts and their costs are evaluated at once (float32 by default, on CUDA
when asked): the dynamics loop over the ``H`` steps touches only the speed (the
clamped one); yaw and position are cumulative sums. The cost is
:func:`~torchrl_warmstart.mpc.nav_costs.navigation_cost` on a
:func:`~torchrl_warmstart.mpc.nav_costs.local_map` crop around the state.
"""
from __future__ import annotations

import time

import numpy as np
import torch

from torchrl_warmstart.dynamics import BicycleParams
from torchrl_warmstart.mpc.cobyla import SolverDivergedError
from torchrl_warmstart.mpc.nav_costs import (NavCostWeights, local_map, navigation_cost,
                                             navigation_cost_terms, prepare_map)
from torchrl_warmstart.mpc.nav_problem import NavigationQuery
from torchrl_warmstart.mpc.solver import GuessSanitizer, SolveResult, SolveStatus, SymmetricBounds

__all__ = ["MPPISolver", "fast_bicycle_rollout", "resolve_device"]


def resolve_device(device: str | torch.device | None) -> torch.device:
    """``None`` -> CPU, ``"auto"`` -> CUDA when available (else CPU), else as given.

    Examples:
        >>> resolve_device(None)
        device(type='cpu')
    """
    if device is None:
        return torch.device("cpu")
    if isinstance(device, str) and device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


def fast_bicycle_rollout(state: torch.Tensor, controls: torch.Tensor,
                         params: BicycleParams = BicycleParams()) -> torch.Tensor:
    """Noise-free bicycle rollout ``state[4]``, ``controls[..., H, 2]`` -> ``[..., H, 4]``.

    The same model as :func:`~torchrl_warmstart.dynamics.bicycle_rollout_torch` (equal
    up to float round-off), with the position and yaw updates as cumulative sums: only
    the clamped speed is stepped in a Python loop, and on CPU only when a speed would
    leave ``[v_min, v_max]``. ``state`` is ``[4]`` or has the batch dims of ``controls``.

    Examples:
        >>> from torchrl_warmstart.dynamics import bicycle_rollout_torch
        >>> u = torch.randn(8, 25, 2) * 0.3
        >>> s0 = torch.tensor([1.0, 2.0, 0.3, 5.0])
        >>> torch.allclose(fast_bicycle_rollout(s0, u), bicycle_rollout_torch(s0, u), atol=1e-4)
        True
    """
    dt = params.dt
    steer = controls[..., 0]
    dv = controls[..., 1] * dt
    horizon = controls.shape[-2]
    batch = controls.shape[:-2]
    x0, y0, yaw0, v0 = (state[..., i, None] for i in range(4))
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


class MPPISolver(SymmetricBounds):
    """Sampling-based navigation MPC (MPPI) whose nominal sequence is the initial guess.

    Args:
        horizon: number of control steps ``H``.
        num_samples: sampled trajectories ``K`` per iteration.
        iterations: MPPI updates per solve (each samples ``K`` new trajectories).
        temperature: ``lambda`` of the softmax weights (cost units).
        noise_sigma: standard deviations of the (steer, throttle) perturbations.
        steer_max: steering bound (rad).
        throttle_max: acceleration bound (m/s^2).
        weights: cost weights and margins (:class:`NavCostWeights` or a dict of its fields).
        params: the MPC's internal (noise-free) vehicle model.
        v_ref: reference speed (m/s).
        perturbation_cost: add the information-theoretic control cost
            ``lambda sum_t U_t^T Sigma^-1 eps_t`` to each sample's cost before weighting
            (as ``pytorch_mppi`` does); off by default (the paper's objective only).
        device: ``None`` (CPU), ``"auto"`` (CUDA when available) or a torch device.
        seed: seed of the solver's own ``torch.Generator`` (``None``: nondeterministic).
        dtype: compute dtype.

    Examples:
        >>> from torchrl_warmstart.maps import generate_map
        >>> m = generate_map(0)
        >>> solver = MPPISolver(num_samples=64, seed=0)
        >>> q = NavigationQuery.from_map(m, m.spawn_states(v0=5.0)[0])
        >>> res = solver.solve(q, np.zeros((25, 2)))
        >>> res.solution.shape, res.n_evals
        ((25, 2), 64)
    """

    def __init__(self, horizon: int = 25, num_samples: int = 200, iterations: int = 1,
                 temperature: float = 1.0, noise_sigma: tuple[float, float] = (0.3, 1.5),
                 steer_max: float = 0.6, throttle_max: float = 5.0,
                 weights: NavCostWeights | dict = NavCostWeights(),
                 params: BicycleParams = BicycleParams(), v_ref: float = 8.0,
                 perturbation_cost: bool = False, device: str | torch.device | None = None,
                 seed: int | None = None, dtype: torch.dtype = torch.float32) -> None:
        if num_samples < 1 or iterations < 1 or horizon < 1:
            raise ValueError(f"horizon, num_samples and iterations must be >= 1, got "
                             f"{horizon}, {num_samples}, {iterations}")
        if not temperature > 0:
            raise ValueError(f"temperature must be positive, got {temperature}")
        if len(noise_sigma) != 2 or min(noise_sigma) <= 0:
            raise ValueError(f"noise_sigma must be two positive stds (steer, throttle), got "
                             f"{noise_sigma}")
        if isinstance(weights, dict):
            weights = NavCostWeights(**weights)
        self.horizon = int(horizon)
        self.num_samples = int(num_samples)
        self.iterations = int(iterations)
        self.max_evals = self.num_samples * self.iterations
        self.temperature = float(temperature)
        self.weights = weights
        self.params = params
        self.v_ref = float(v_ref)
        self.perturbation_cost = bool(perturbation_cost)
        self.device = resolve_device(device)
        self.dtype = dtype
        self.u_scale = np.array([steer_max, throttle_max], dtype=np.float64)
        kw = dict(device=self.device, dtype=dtype)
        self._u_max = torch.as_tensor(self.u_scale, **kw)
        self._sigma = torch.as_tensor(noise_sigma, **kw)
        self._sigma_inv2 = 1.0 / (self._sigma * self._sigma)
        self.generator = torch.Generator(device=self.device)
        self.reseed(seed)
        self.sanitizer = GuessSanitizer(-self.u_scale, self.u_scale, horizon=self.horizon)
        self._map_cache: tuple[int, dict] | None = None

    def reseed(self, seed: int | None) -> None:
        """Restarts the solver's random stream (``None``: from OS entropy)."""
        if seed is None:
            self.generator.seed()
        else:
            self.generator.manual_seed(int(seed))

    def _on_device(self, map_tensors: dict) -> dict:
        cached = self._map_cache
        if cached is not None and cached[0] is map_tensors:
            return cached[1]
        moved = prepare_map({k: (v.to(self.device, self.dtype) if v.is_floating_point()
                                 else v.to(self.device)) if torch.is_tensor(v) else v
                             for k, v in map_tensors.items()})
        self._map_cache = (map_tensors, moved)
        return moved

    def prepare(self, query: NavigationQuery) -> tuple[torch.Tensor, dict]:
        """The state tensor and the local map a solve from ``query`` works on.

        Raises:
            SolverDivergedError: if the state is not finite.
        """
        if not np.all(np.isfinite(query.state)):
            raise SolverDivergedError(
                f"the vehicle state {query.state.tolist()} is non-finite; every plan from it "
                "would have a non-finite cost (check the simulator / state estimate)")
        state = torch.as_tensor(query.state, device=self.device, dtype=self.dtype)
        reach = max(float(query.state[3]), self.params.v_max) * self.params.dt * self.horizon
        return state, local_map(self._on_device(query.map_tensors), state, reach, self.weights)

    def sample_noise(self, horizon: int | None = None) -> torch.Tensor:
        """``K`` unclipped perturbations ``[K, H, 2]`` from the solver's generator."""
        h = self.horizon if horizon is None else horizon
        z = torch.randn(self.num_samples, h, 2, generator=self.generator, device=self.device,
                        dtype=self.dtype)
        return z * self._sigma

    def evaluate(self, state: torch.Tensor, controls: torch.Tensor, local: dict) -> torch.Tensor:
        """Costs ``[...]`` of control sequences ``[..., H, 2]`` from ``state``."""
        states = fast_bicycle_rollout(state, controls, self.params)
        return navigation_cost(states, controls, local, self.weights, self.v_ref)

    def iterate(self, state: torch.Tensor, nominal: torch.Tensor, noise: torch.Tensor,
                local: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One MPPI update of ``nominal[H, 2]`` with the given perturbations ``noise[K, H, 2]``.

        Returns:
            ``(new_nominal[H, 2], sample_costs[K], samples[K, H, 2])``; ``sample_costs``
            include the perturbation cost when enabled and are ``inf`` where non-finite.
        """
        samples = torch.maximum(torch.minimum(nominal + noise, self._u_max), -self._u_max)
        eps = samples - nominal
        costs = self.evaluate(state, samples, local)
        if self.perturbation_cost:
            costs = costs + self.temperature * (nominal * eps * self._sigma_inv2).sum((-2, -1))
        costs = torch.nan_to_num(costs, nan=float("inf"), posinf=float("inf"))
        beta = costs.min()
        w = torch.exp((beta - costs) / self.temperature)
        w = w / w.sum()
        new = nominal + (w @ eps.reshape(eps.shape[0], -1)).view_as(nominal)
        return new, costs, samples

    @torch.no_grad()
    def evaluate_plan(self, query: NavigationQuery, plan: np.ndarray) -> tuple[float, float]:
        """``(cost, quality)`` of ``plan`` (``(H, 2)``, physical units): one rollout, no search.

        ``quality`` is the plan's unweighted obstacle + border cost (as in :meth:`solve`).
        Non-finite entries count as 0 and out-of-bound ones are clipped.
        """
        g = np.nan_to_num(np.asarray(plan, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        g = np.clip(g.reshape(self.horizon, -1), self.u_low, self.u_high)
        state, local = self.prepare(query)
        u = torch.as_tensor(g, device=self.device, dtype=self.dtype)
        states = fast_bicycle_rollout(state, u, self.params)
        cost = navigation_cost(states, u, local, self.weights, self.v_ref)
        terms = navigation_cost_terms(states, u, local, self.weights, self.v_ref)
        quality = terms["obstacle"].sum() + terms["border"].sum()
        return float(cost.cpu()), float(quality.cpu())

    def solve(self, query: NavigationQuery, initial_guess: np.ndarray) -> SolveResult:
        """Runs ``iterations`` MPPI updates from ``initial_guess`` (``(H, 2)``, physical units).

        The result's ``cost`` is that of the returned plan (the final nominal sequence,
        rolled out once more), ``n_evals`` is ``num_samples * iterations``, ``status`` is
        ``max_evals`` (the sample budget is always spent), and ``plan_xte`` is the plan's
        unweighted accumulated obstacle + border cost (0 for a plan that keeps the
        vehicle disc beyond every margin). ``info`` holds the weighted cost terms of the
        plan, the best sampled trajectory's cost and the number of obstacles in reach.

        Raises:
            SolverDivergedError: if the state or every sampled trajectory's cost is
                non-finite.
        """
        t0 = time.perf_counter()
        guess = self.sanitizer(initial_guess)
        state, local = self.prepare(query)
        nominal = torch.as_tensor(guess, device=self.device, dtype=self.dtype)
        best_sample = torch.full((), float("inf"), device=self.device, dtype=self.dtype)
        for _ in range(self.iterations):
            nominal, costs, _ = self.iterate(state, nominal, self.sample_noise(), local)
            best_sample = torch.minimum(best_sample, costs.min())
        nominal = torch.maximum(torch.minimum(nominal, self._u_max), -self._u_max)
        states = fast_bicycle_rollout(state, nominal, self.params)
        terms = navigation_cost_terms(states, nominal, local, self.weights, self.v_ref)
        w = self.weights
        parts = torch.stack([
            w.throttle * terms["throttle"].sum(), w.steer * terms["steer"].sum(),
            w.speed * terms["speed"].sum(), w.obstacle * terms["obstacle"].sum(),
            w.border * terms["border"].sum(), w.goal * terms["goal"].sum(),
            terms["obstacle"].sum(), terms["border"].sum(), best_sample])
        parts_np = parts.cpu().numpy().astype(np.float64)  # one device sync
        solution = np.clip(nominal.cpu().numpy().astype(np.float64), -self.u_scale, self.u_scale)
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        elapsed = time.perf_counter() - t0
        if not np.isfinite(parts_np[8]):
            raise SolverDivergedError(
                f"every MPPI sample from state {query.state.tolist()} had a non-finite cost; the "
                "vehicle state is invalid or the model diverged (check for NaN in the state)")
        cost = float(parts_np[:6].sum())
        status = SolveStatus.MAX_EVALS if np.isfinite(cost) else SolveStatus.FAILED
        info = {"cost_terms": dict(zip(("throttle", "steer", "speed", "obstacle", "border", "goal"),
                                       parts_np[:6].tolist())),
                "best_sample_cost": float(parts_np[8]),
                "num_obstacles_local": int(local["obstacles"].shape[0]),
                "device": str(self.device)}
        return SolveResult(solution=solution, cost=cost, n_evals=self.max_evals,
                           solve_time=elapsed, early_stop=False, status=status,
                           quality=float(parts_np[6] + parts_np[7]), info=info)
