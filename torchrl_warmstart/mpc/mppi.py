"""Batched torch MPPI for any problem given as a model, warm-started from an initial guess.

One iteration (Williams et al.'s MPPI with the guess as nominal sequence ``U``)::

    eps_k ~ N(0, diag(sigma^2))                     k = 1..K, each (H, m)
    V_k   = clip(U + eps_k, -u_max, u_max);  eps_k = V_k - U
    S_k   = cost(rollout(x0, V_k), V_k) [+ lambda sum_t U_t^T Sigma^-1 eps_k,t]
    w_k   = exp(-(S_k - min S) / lambda) / sum_j exp(-(S_j - min S) / lambda)
    U    <- U + sum_k w_k eps_k

The problem is an :class:`MPPIModel`: ``prepare`` turns a query into a context (the
initial state and whatever the cost needs, on the solver's device), ``rollout`` maps
``K`` control sequences ``[K, H, m]`` to their states ``[K, H, n]`` at once, ``cost``
scores them ``[K]``, ``quality`` is the problem's plan-quality measure. As in
``pytorch_mppi``, a problem can also be given as plain functions
(:class:`FunctionalMPPIModel`: batched ``dynamics``, ``running_cost``, optional
``terminal_cost``). Each problem builds its own model.

All ``K`` rollouts and their costs are evaluated at once (float32 by default, on CUDA
when asked), by the model's ``rollout_cost`` (``cost(rollout(...))`` unless the model
fuses the two; ``rollout_assess`` likewise for the returned plan); the model decides how
its rollout avoids a Python loop over the horizon. A solve allocates little: the
perturbations, the batch of sampled plans, their offsets from the nominal sequence and
the weights live in buffers kept across solves (one batched rollout and cost per
iteration). On CPU the update's elementwise steps (perturb and clip, the softmax
logits) run compiled on numpy views of those buffers, each operation rounded as the
torch op rounds it; ``exp``, the sums and the weighted mean stay torch's, so a solve
gives the same numbers, bit for bit, as the plain torch ops (the CUDA path).

**Safe fallback** (``fallback="previous"``): the solver keeps its last solution and
appends it, shifted by one step, as one extra row to the first iteration's batch, so it
is evaluated in the same rollout as the samples. When the plan MPPI returns from the
guess costs more than that shifted previous plan (with ``fallback_guard`` set: only
when the plan's quality also exceeds the guard), the solve returns the previous plan
instead: a guess can move the MPC away from its own last plan only to a cheaper one.

**Split samples** (``fallback="split"``): the ``K`` samples of the first iteration are
drawn half around the guess and half around the shifted previous plan (each cloud's
first row is its centre, unperturbed), all scored in the one batched rollout, and the
update is the softmax-weighted mean of every sampled plan (``U <- sum_k w_k V_k``, which
is MPPI's ``U + sum_k w_k eps_k`` for one centre). A cloud whose plans hit an obstacle
(``+collision`` per step in contact) gets ~0 weight, so a guess that drives into an
obstacle leaves MPPI from the previous plan with half the samples; the previous plan's
accumulated optimisation is never thrown away. ``n_evals`` stays ``K``; a guess equal to
the shifted previous plan (the previous start) is the plain solve.
"""
from __future__ import annotations

import math
import time
from typing import Any, Callable, Sequence

import numba
import numpy as np
import torch

from torchrl_warmstart.mpc.solver import (GuessSanitizer, SolveResult, SolverDivergedError,
                                          SolveStatus, SymmetricBounds)
from torchrl_warmstart.mpc.warmstart import GUESS, PREVIOUS, shift_solution

__all__ = ["MPPIModel", "FunctionalMPPIModel", "StepwiseMPPIModel", "MPPISolver", "resolve_device",
           "ar1_filter"]


@numba.njit(cache=True)
def _perturb(nominal, noise, low, high, samples, eps):
    """``samples = clamp(nominal + noise, low, high)``, ``eps = samples - nominal`` (the
    torch ops of :meth:`MPPISolver.iterate`, each rounded as torch rounds it)."""
    k, h, m = noise.shape
    for i in range(k):
        for t in range(h):
            for j in range(m):
                v = nominal[t, j] + noise[i, t, j]
                if v < low[j]:
                    v = low[j]
                if v > high[j]:
                    v = high[j]
                samples[i, t, j] = v
                eps[i, t, j] = v - nominal[t, j]


@numba.njit(cache=True)
def _logits(costs, k, c, w):
    """``nan_to_num_(costs, nan=inf, posinf=inf)`` in place, then ``w = (min(costs[:k]) -
    costs[:k]) / temperature`` (the softmax weights before ``exp``); ``c`` is ``temperature,
    lowest`` in the costs' dtype (``lowest``: where ``nan_to_num_`` puts ``-inf``)."""
    inf = np.inf
    temperature = c[0]
    lowest = c[1]
    for i in range(costs.shape[0]):
        x = costs[i]
        if x != x or x == inf:
            costs[i] = inf
        elif x == -inf:
            costs[i] = lowest
    mn = costs[0]
    for i in range(1, k):
        if costs[i] < mn:
            mn = costs[i]
    for i in range(k):
        w[i] = (mn - costs[i]) / temperature


def ar1_filter(horizon: int, beta: float, device=None, dtype=torch.float32) -> torch.Tensor:
    """The ``[H, H]`` lower-triangular filter ``L`` that turns white noise ``z`` into AR(1)
    noise ``e = L z`` with unit marginal variance at every step::

        e_0 = z_0,    e_t = beta e_{t-1} + sqrt(1 - beta^2) z_t

    (``beta = 0``: ``L = I``). Correlated in time, a perturbation moves a whole stretch of
    the plan the same way, which is what steering around an obstacle takes; white noise
    averages out over the horizon.

    Examples:
        >>> ar1_filter(3, 0.5)
        tensor([[1.0000, 0.0000, 0.0000],
                [0.5000, 0.8660, 0.0000],
                [0.2500, 0.4330, 0.8660]])
        >>> torch.allclose((ar1_filter(25, 0.9) ** 2).sum(1), torch.ones(25))
        True
    """
    t = torch.arange(horizon, dtype=torch.float64)
    lag = t[:, None] - t[None, :]
    scale = torch.full((horizon,), math.sqrt(1.0 - beta * beta), dtype=torch.float64)
    scale[0] = 1.0
    filt = torch.where(lag >= 0, torch.as_tensor(beta, dtype=torch.float64) ** lag.clamp(min=0),
                       torch.zeros((), dtype=torch.float64)) * scale[None, :]
    return filt.to(device=device, dtype=dtype)


def resolve_device(device: str | torch.device | None) -> torch.device:
    """``None`` -> CPU, ``"auto"`` -> CUDA when available (else CPU), else as given.

    Raises:
        ValueError: a device this torch cannot use (``cuda`` on a CPU-only build or a
            machine without a GPU, a GPU index beyond the GPUs, an unknown name), naming
            ``device=auto`` / ``cpu`` as the fix (instead of torch's assertion, mid-run).

    Examples:
        >>> resolve_device(None)
        device(type='cpu')
        >>> resolve_device("cuda:99")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: device='cuda:99': ... use device=auto ...
    """
    if device is None:
        return torch.device("cpu")
    if isinstance(device, str) and device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as err:
        raise ValueError(f"device={device!r} is not a torch device ({err}); use auto, cpu or "
                         "cuda") from None
    if dev.type == "cuda":
        n = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if n == 0 or (dev.index is not None and dev.index >= n):
            why = ("this torch was built without CUDA" if torch.version.cuda is None
                   else f"this machine has {n} usable CUDA device(s)")
            raise ValueError(f"device={str(device)!r}: {why}; use device=auto (CUDA when "
                             "there is one, else the CPU) or device=cpu")
    return dev


class MPPIModel:
    """The problem an :class:`MPPISolver` solves; subclass it and write ``rollout`` and ``cost``.

    All tensors are batched over leading dims: ``controls[..., H, m]`` ->
    ``states[..., H, n]`` -> ``cost[...]``. ``rollout`` and ``cost`` are the hot path
    (called once per MPPI iteration on all ``K`` samples); the other methods run once
    per solve.

    Examples:
        >>> class Integrator(MPPIModel):  # x' = u, drive x to 1
        ...     def rollout(self, x0, u):
        ...         return x0 + 0.1 * torch.cumsum(u, -2)
        ...     def cost(self, x0, x, u):
        ...         return ((x - 1.0) ** 2).sum((-2, -1))
        >>> solver = MPPISolver(Integrator(), horizon=10, u_max=[1.0], noise_sigma=[0.5],
        ...                     iterations=5, seed=0)
        >>> res = solver.solve(np.zeros(1), np.zeros((10, 1)))
        >>> res.cost < solver.evaluate_plan(np.zeros(1), np.zeros((10, 1)))[0]
        True
    """

    def prepare(self, query: Any, horizon: int, device: torch.device, dtype: torch.dtype) -> Any:
        """The context of one solve from ``query`` (default: ``query`` as a tensor, the state).

        Raises:
            SolverDivergedError: when the query cannot be solved (e.g. a non-finite state).
        """
        x0 = query if torch.is_tensor(query) else np.asarray(query, dtype=np.float64)
        x0 = torch.as_tensor(x0, device=device, dtype=dtype)
        if not bool(torch.isfinite(x0).all()):
            raise SolverDivergedError(f"the initial state {x0.tolist()} is non-finite; every "
                                      "plan from it would have a non-finite cost")
        return x0

    def rollout(self, context: Any, controls: torch.Tensor) -> torch.Tensor:
        """States ``[..., H, n]`` after each control of ``controls[..., H, m]``."""
        raise NotImplementedError(f"{type(self).__name__} must define rollout(context, controls)")

    def cost(self, context: Any, states: torch.Tensor, controls: torch.Tensor) -> torch.Tensor:
        """Total cost ``[...]`` of each trajectory."""
        raise NotImplementedError(f"{type(self).__name__} must define cost(context, states, "
                                  "controls)")

    def quality(self, context: Any, states: torch.Tensor, controls: torch.Tensor) -> torch.Tensor:
        """The plan-quality measure ``[...]`` (lower is better; default: the cost)."""
        return self.cost(context, states, controls)

    def assess(self, context: Any, states: torch.Tensor, controls: torch.Tensor
               ) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """``(cost, quality, cost_terms)`` of a plan; ``cost_terms`` (named parts of the
        cost, reported in ``SolveResult.info``) may be empty. Override to share work."""
        return (self.cost(context, states, controls), self.quality(context, states, controls), {})

    def rollout_cost(self, context: Any, controls: torch.Tensor) -> torch.Tensor:
        """Costs ``[...]`` of ``controls[..., H, m]``: ``cost(rollout(controls))``, the solver's
        batched evaluation. Override to fuse the two (the same numbers)."""
        return self.cost(context, self.rollout(context, controls), controls)

    def rollout_assess(self, context: Any, controls: torch.Tensor
                       ) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """:meth:`assess` of the rollout of ``controls``. Override to fuse the two."""
        return self.assess(context, self.rollout(context, controls), controls)

    def describe(self, context: Any) -> dict:
        """Extra ``SolveResult.info`` entries about the prepared context (default: none)."""
        return {}


class FunctionalMPPIModel(MPPIModel):
    """An :class:`MPPIModel` from plain functions, in the spirit of ``pytorch_mppi.MPPI``.

    Unlike ``pytorch_mppi``, the functions see the whole horizon at once (so that the
    hot path needs no Python call per step); the context is the initial state.

    Args:
        dynamics: ``(x0[n], controls[..., H, m]) -> states[..., H, n]``.
        running_cost: ``(states, controls) -> [..., H]`` (summed over the horizon) or ``[...]``.
        terminal_cost: ``(states, controls) -> [...]``, added to the running cost.
        prepare: ``query -> x0`` (array or tensor; default: the query itself).
        quality: ``(states, controls) -> [...]`` (default: the cost).

    Examples:
        >>> model = FunctionalMPPIModel(lambda x0, u: x0 + torch.cumsum(u, -2),
        ...                             lambda x, u: (x ** 2).sum(-1))
        >>> x0 = model.prepare([1.0], 3, torch.device("cpu"), torch.float32)
        >>> u = -torch.ones(3, 1)
        >>> model.cost(x0, model.rollout(x0, u), u).item()  # 0^2 + 1^2 + 2^2
        5.0
    """

    def __init__(self, dynamics: Callable, running_cost: Callable,
                 terminal_cost: Callable | None = None, prepare: Callable | None = None,
                 quality: Callable | None = None) -> None:
        self.dynamics = dynamics
        self.running_cost = running_cost
        self.terminal_cost = terminal_cost
        self._prepare = prepare
        self._quality = quality

    def prepare(self, query: Any, horizon: int, device: torch.device, dtype: torch.dtype) -> Any:
        return super().prepare(query if self._prepare is None else self._prepare(query),
                               horizon, device, dtype)

    def rollout(self, context: torch.Tensor, controls: torch.Tensor) -> torch.Tensor:
        return self.dynamics(context, controls)

    def cost(self, context: torch.Tensor, states: torch.Tensor,
             controls: torch.Tensor) -> torch.Tensor:
        c = self.running_cost(states, controls)
        if c.dim() == controls.dim() - 1:  # per step [..., H]
            c = c.sum(-1)
        if self.terminal_cost is not None:
            c = c + self.terminal_cost(states, controls)
        return c

    def quality(self, context: torch.Tensor, states: torch.Tensor,
                controls: torch.Tensor) -> torch.Tensor:
        if self._quality is None:
            return self.cost(context, states, controls)
        return self._quality(states, controls)


class StepwiseMPPIModel(MPPIModel):
    """An MPPI model from pytorch_mppi-style per-step functions.

    Args:
        dynamics: ``(x[B, n], u[B, m]) -> x_next[B, n]``.
        running_cost: ``(x_next[B, n], u[B, m]) -> [B]``.
        terminal_cost: ``(states[B, H, n], controls[B, H, m]) -> [B]``.
        prepare: ``query -> x0`` (default: the query is the state).
        quality: ``(states, controls) -> [B]`` (default: the cost).

    Raises:
        ValueError: (at the first rollout) ``dynamics`` does not map ``[B, n]`` states to
            ``[B, n]`` (e.g. a whole-horizon function: give it as ``rollout=``).

    Examples:
        >>> model = StepwiseMPPIModel(lambda x, u: x + u, lambda x, u: (x ** 2).sum(-1))
        >>> x0 = model.prepare([1.0], 3, torch.device("cpu"), torch.float32)
        >>> u = -torch.ones(3, 1)
        >>> model.cost(x0, model.rollout(x0, u), u).item()  # 0^2 + (-1)^2 + (-2)^2
        5.0
    """

    def __init__(self, dynamics: Callable, running_cost: Callable,
                 terminal_cost: Callable | None = None, prepare: Callable | None = None,
                 quality: Callable | None = None) -> None:
        self.dynamics, self.running_cost, self.terminal_cost = dynamics, running_cost, terminal_cost
        self._prepare, self._quality = prepare, quality

    def prepare(self, query: Any, horizon: int, device: torch.device, dtype: torch.dtype) -> Any:
        return super().prepare(query if self._prepare is None else self._prepare(query),
                               horizon, device, dtype)

    def rollout(self, context: torch.Tensor, controls: torch.Tensor) -> torch.Tensor:
        lead, n = controls.shape[:-2], context.shape[-1]
        u_all = controls.reshape(-1, *controls.shape[-2:])
        x = context.expand(u_all.shape[0], n)
        hint = (f"the dynamics= of MPPISolver is pytorch_mppi's per-step x_next = f(x[K, n], "
                f"u[K, m]); give a whole-horizon f(x0[n], U[..., H, m]) -> X[..., H, n] as rollout=")
        try:
            x = self.dynamics(x, u_all[:, 0])
        except RuntimeError as err:
            raise ValueError(f"dynamics(x[B, {n}], u[B, {u_all.shape[-1]}]) failed ({err}); "
                             + hint) from err
        if tuple(x.shape) != (u_all.shape[0], n):
            raise ValueError(f"dynamics(x[{u_all.shape[0]}, {n}], u[{u_all.shape[0]}, "
                             f"{u_all.shape[-1]}]) returned shape {tuple(x.shape)}; " + hint)
        xs = [x]
        for t in range(1, u_all.shape[1]):
            x = self.dynamics(x, u_all[:, t])
            xs.append(x)
        return torch.stack(xs, -2).reshape(*lead, u_all.shape[1], n)

    def cost(self, context: torch.Tensor, states: torch.Tensor,
             controls: torch.Tensor) -> torch.Tensor:
        x = states.reshape(-1, *states.shape[-2:])
        u = controls.reshape(-1, *controls.shape[-2:])
        c = sum(self.running_cost(x[:, t], u[:, t]).reshape(-1) for t in range(x.shape[1]))
        if self.terminal_cost is not None:
            c = c + self.terminal_cost(x, u).reshape(-1)
        return c.reshape(states.shape[:-2])

    def quality(self, context: torch.Tensor, states: torch.Tensor,
                controls: torch.Tensor) -> torch.Tensor:
        if self._quality is None:
            return self.cost(context, states, controls)
        return self._quality(states, controls)


def _functional_model(model, dynamics, rollout, running_cost, terminal_cost, prepare,
                      quality) -> MPPIModel:
    """The model of ``MPPISolver``'s function arguments (per-step ``dynamics`` or
    whole-horizon ``rollout``), refusing ambiguous combinations."""
    if model is not None or running_cost is None or (dynamics is None) == (rollout is None):
        raise ValueError("give either a model, or running_cost with exactly one of dynamics= "
                         "(per step, as pytorch_mppi: x_next = f(x[K, n], u[K, m])) and rollout= "
                         "(the whole horizon: X[..., H, n] = F(x0[n], U[..., H, m]))")
    if rollout is not None:
        return FunctionalMPPIModel(rollout, running_cost, terminal_cost, prepare, quality)
    return StepwiseMPPIModel(dynamics, running_cost, terminal_cost, prepare, quality)


class MPPISolver(SymmetricBounds):
    """Sampling-based MPC (MPPI) of an :class:`MPPIModel` whose nominal sequence is the guess.

    Args:
        model: the problem (an :class:`MPPIModel`); or, as in ``pytorch_mppi``, the
            per-step ``dynamics(x[K, n], u[K, m]) -> x_next`` and ``running_cost(x_next,
            u) -> [K]`` (optionally ``terminal_cost(states, controls)``, ``prepare``,
            ``quality``: a :class:`StepwiseMPPIModel`);
            or the whole-horizon ``rollout(x0[n], U[..., H, m]) -> X[..., H, n]`` with
            ``running_cost(X, U) -> [..., H]`` (a :class:`FunctionalMPPIModel`).
        horizon: number of control steps ``H``.
        num_samples: sampled trajectories ``K`` per iteration.
        iterations: MPPI updates per solve (each samples ``K`` new trajectories).
        temperature: ``lambda`` of the softmax weights (cost units).
        noise_sigma: standard deviations of the ``m`` control perturbations.
        u_max: symmetric control bounds ``[m]`` (required).
        perturbation_cost: add the information-theoretic control cost
            ``lambda sum_t U_t^T Sigma^-1 eps_t`` to each sample's cost before weighting
            (as ``pytorch_mppi`` does); off by default (the problem's objective only).
        device: ``None`` (CPU), ``"auto"`` (CUDA when available) or a torch device.
        seed: seed of the solver's own ``torch.Generator`` (``None``: nondeterministic).
        dtype: compute dtype.
        fallback: ``None`` (plain MPPI); ``"previous"``: evaluate the solver's last
            solution, shifted by one step, as one extra row of the first batched rollout
            and return it when the plan found from the guess costs more (``n_evals``
            then counts that row); ``"split"``: half the samples around the guess, half
            around the shifted previous plan, one weighted update over both (see the
            module docstring). :meth:`reset` forgets the last solution.
        fallback_guard: with a fallback: ``None`` compares costs only; a number keeps
            the plan found from the guess while its quality is ``<= fallback_guard``
            (for navigation 0: no obstacle or border margin touched).

    Examples:
        >>> solver = MPPISolver(dynamics=lambda x, u: x + 0.1 * u,  # per step, as pytorch_mppi
        ...                     running_cost=lambda x, u: ((x - 1.0) ** 2).sum(-1),
        ...                     horizon=10, u_max=[1.0], noise_sigma=[0.5], num_samples=64,
        ...                     seed=0)
        >>> res = solver.solve(np.zeros(1), np.zeros((10, 1)))
        >>> res.solution.shape, res.n_evals
        ((10, 1), 64)
    """

    def __init__(self, model: MPPIModel | None = None, *, dynamics: Callable | None = None,
                 rollout: Callable | None = None, running_cost: Callable | None = None, terminal_cost: Callable | None = None,
                 prepare: Callable | None = None, quality: Callable | None = None,
                 horizon: int = 25, num_samples: int = 200, iterations: int = 1,
                 temperature: float = 1.0, noise_sigma: Sequence[float] = (0.3, 1.5),
                 u_max: Sequence[float] | None = None, perturbation_cost: bool = False,
                 device: str | torch.device | None = None, seed: int | None = None,
                 dtype: torch.dtype = torch.float32, fallback: str | None = None,
                 fallback_guard: float | None = None, noise_beta: float = 0.0) -> None:
        if num_samples < 1 or iterations < 1 or horizon < 1:
            raise ValueError(f"horizon, num_samples and iterations must be >= 1, got "
                             f"{horizon}, {num_samples}, {iterations}")
        if not temperature > 0:
            raise ValueError(f"temperature must be positive, got {temperature}")
        if dynamics is not None or rollout is not None or running_cost is not None:
            model = _functional_model(model, dynamics, rollout, running_cost, terminal_cost,
                                      prepare, quality)
        if model is None:
            raise TypeError("MPPISolver needs the problem: a model (an MPPIModel) or "
                            "dynamics= and running_cost=")
        if u_max is None:
            raise ValueError("u_max (the symmetric control bounds, one per control) is required")
        self.model = model
        self.u_scale = np.asarray(u_max, dtype=np.float64).reshape(-1)
        m = self.u_scale.shape[0]
        if np.any(self.u_scale <= 0):
            raise ValueError(f"u_max must be positive, got {self.u_scale.tolist()}")
        if len(noise_sigma) != m or min(noise_sigma) <= 0:
            raise ValueError(f"noise_sigma must be {m} positive stds (one per control), got "
                             f"{list(noise_sigma)}")
        if fallback not in (None, PREVIOUS, "split"):
            raise ValueError(f"fallback must be None, 'previous' or 'split', got {fallback!r}")
        if fallback == "split" and (perturbation_cost or num_samples < 2):
            raise ValueError("fallback='split' needs num_samples >= 2 and no perturbation cost "
                             "(the samples have two centres)")
        if fallback_guard is not None and not float(fallback_guard) >= 0:
            raise ValueError(f"fallback_guard must be a quality >= 0 (or None), got "
                             f"{fallback_guard!r}")
        if not 0.0 <= float(noise_beta) < 1.0:
            raise ValueError(f"noise_beta must be in [0, 1) (0: white noise), got {noise_beta!r}")
        self.noise_beta = float(noise_beta)
        self.fallback = fallback
        self.fallback_guard = None if fallback_guard is None else float(fallback_guard)
        self.horizon = int(horizon)
        self.num_samples = int(num_samples)
        self.iterations = int(iterations)
        self.max_evals = self.num_samples * self.iterations + (fallback == PREVIOUS)
        self.temperature = float(temperature)
        self.perturbation_cost = bool(perturbation_cost)
        self.device = resolve_device(device)
        self._device_name = str(self.device)
        self.dtype = dtype
        kw = dict(device=self.device, dtype=dtype)
        self._u_max = torch.as_tensor(self.u_scale, **kw)
        self._sigma = torch.as_tensor(tuple(noise_sigma), **kw)
        self._sigma_inv2 = 1.0 / (self._sigma * self._sigma)
        self._neg_u_max = -self._u_max
        # per-solve buffers: the perturbations and the batch of plans one rollout scores
        # (the K samples, then the shifted previous plan when there is a fallback)
        self._noise = torch.empty(self.num_samples, self.horizon, m, **kw)
        self._batch = torch.empty(self.num_samples + 1, self.horizon, m, **kw)
        self._eps = torch.empty(self.num_samples, self.horizon, m, **kw)
        self._w = torch.empty(self.num_samples, **kw)
        # time-correlated noise: the white draws, and the AR(1) filter that colours them
        self._white = torch.empty(self.num_samples, self.horizon, m, **kw) if self.noise_beta else None
        self._ar = ar1_filter(self.horizon, self.noise_beta, **kw) if self.noise_beta else None
        self._guess64 = torch.empty(self.horizon * m, dtype=torch.float64)
        self._unit_scale = np.ones(m)
        # on CPU the update's elementwise ops run compiled, on numpy views of the buffers
        self._compiled = self.device.type == "cpu" and dtype in (torch.float32, torch.float64)
        self._make_views()
        self._previous: torch.Tensor | None = None
        #: with a fallback: how many solves returned the plan from the guess / the previous plan
        self.start_counts = {GUESS: 0, PREVIOUS: 0}
        self.generator = torch.Generator(device=self.device)
        self.reseed(seed)
        self.sanitizer = GuessSanitizer(-self.u_scale, self.u_scale, horizon=self.horizon)

    _VIEWS = ("_guess", "_samples", "_eps_flat", "_guess64_np", "_views")

    def _make_views(self) -> None:
        """The views of the kept buffers (torch views, and the numpy views the compiled
        steps write through)."""
        self._guess = self._guess64.view(self.horizon, -1)
        self._samples = self._batch[: self.num_samples]
        self._eps_flat = self._eps.view(self.num_samples, -1)
        self._guess64_np = self._guess64.numpy()  # the sanitizer writes the guess here
        self._views = None
        if self._compiled:
            self._views = (self._noise.numpy(), self._batch.numpy(), self._eps.numpy(),
                           self._w.numpy(), self._neg_u_max.numpy(), self._u_max.numpy(),
                           np.array([self.temperature, torch.finfo(self.dtype).min],
                                    dtype=self._w.numpy().dtype))

    def __getstate__(self) -> dict:
        # pickled, a view (torch's or numpy's) becomes a copy: unpickled, it would no longer
        # be the buffer the other ops read (a resumed run would solve from stale samples),
        # so the views are rebuilt instead
        return {k: v for k, v in self.__dict__.items() if k not in self._VIEWS}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._make_views()

    def reset(self) -> None:
        """Forgets the last solution (the fallback's previous plan); call it per episode."""
        self._previous = None

    def reseed(self, seed: int | None) -> None:
        """Restarts the solver's random stream (``None``: from OS entropy)."""
        if seed is None:
            self.generator.seed()
        else:
            self.generator.manual_seed(int(seed))

    def prepare(self, query: Any) -> Any:
        """The model's context of a solve from ``query`` (for navigation: ``state, local``).

        Raises:
            SolverDivergedError: if the model cannot prepare the query (non-finite state).
        """
        return self.model.prepare(query, self.horizon, self.device, self.dtype)

    def sample_noise(self, horizon: int | None = None, out: torch.Tensor | None = None
                     ) -> torch.Tensor:
        """``K`` unclipped perturbations ``[K, H, m]`` from the solver's generator.

        ``out`` (``[K, H, m]``) receives them in place (the same numbers as a new tensor).
        """
        h = self.horizon if horizon is None else horizon
        shape = (self.num_samples, h, self._sigma.shape[0])
        if self.noise_beta:  # the same white draws, coloured in time (one matrix product)
            white = self._white if h == self.horizon else None
            z = torch.randn(shape, generator=self.generator, device=self.device,
                            dtype=self.dtype, out=white)
            ar = self._ar if h == self.horizon else ar1_filter(h, self.noise_beta,
                                                                device=self.device, dtype=self.dtype)
            if out is None:
                return torch.matmul(ar, z).mul_(self._sigma)
            return torch.matmul(ar, z, out=out).mul_(self._sigma)
        if out is None:
            z = torch.randn(shape, generator=self.generator, device=self.device,
                            dtype=self.dtype)
            return z * self._sigma
        torch.randn(shape, generator=self.generator, out=out)
        return out.mul_(self._sigma)

    def evaluate(self, context: Any, controls: torch.Tensor) -> torch.Tensor:
        """Costs ``[...]`` of control sequences ``[..., H, m]`` from a prepared context."""
        return self.model.rollout_cost(context, controls)

    def iterate(self, context: Any, nominal: torch.Tensor, noise: torch.Tensor,
                extra: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One MPPI update of ``nominal[H, m]`` with the given perturbations ``noise[K, H, m]``.

        ``extra`` (``[E, H, m]``, optional) are plans scored in the same batched rollout
        as the samples, without a part in the update (the fallback's previous plan).

        Returns:
            ``(new_nominal[H, m], sample_costs[K (+ E)], samples[K, H, m])``;
            ``sample_costs`` include the perturbation cost when enabled (not on the
            ``extra`` rows) and are ``inf`` where non-finite.
        """
        k = noise.shape[0]
        e = 0 if extra is None else extra.shape[0]
        if self._compiled and noise is self._noise and (e == 0 or e == 1) \
                and nominal.dtype == self.dtype and nominal.device.type == "cpu" \
                and not nominal.requires_grad:
            return self._iterate_compiled(context, nominal, extra)
        if noise.shape[1:] == self._batch.shape[1:] and k + e <= self._batch.shape[0]:
            batch = self._batch[: k + e]  # a view of the kept buffer: no allocation
        else:
            batch = noise.new_empty((k + e,) + tuple(noise.shape[1:]))
        samples = batch[:k]
        torch.clamp(torch.add(nominal, noise, out=samples), self._neg_u_max, self._u_max,
                    out=samples)
        if e:
            batch[k:] = extra
        eps = samples - nominal
        costs = self.evaluate(context, batch)
        sample_costs = costs[:k]
        if self.perturbation_cost:
            sample_costs.add_(self.temperature * (nominal * eps * self._sigma_inv2).sum((-2, -1)))
        costs = torch.nan_to_num_(costs, nan=float("inf"), posinf=float("inf"))
        w = torch.exp_((sample_costs.min() - sample_costs).div_(self.temperature))
        w.div_(w.sum())
        new = nominal + (w @ eps.view(k, -1)).view_as(nominal)
        return new, costs, samples

    def _iterate_compiled(self, context: Any, nominal: torch.Tensor,
                          extra: torch.Tensor | None
                          ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`iterate` on the solver's own noise buffer, its elementwise ops compiled
        (the same numbers as the torch ops, bit for bit; ``exp``, the sums and the matrix
        product stay torch's)."""
        noise_np, batch_np, eps_np, w_np, low_np, high_np, c = self._views
        k = self.num_samples
        samples = self._samples
        eps = self._eps
        _perturb(nominal.numpy(), noise_np, low_np, high_np, batch_np, eps_np)
        if extra is None:
            batch = samples
        else:
            batch = self._batch
            batch[k:] = extra
        costs = self.evaluate(context, batch)
        if self.perturbation_cost:
            costs[:k].add_(self.temperature * (nominal * eps * self._sigma_inv2).sum((-2, -1)))
        if costs.dtype != self.dtype or costs.device.type != "cpu" or costs.dim() != 1 \
                or costs.requires_grad:  # a model's cost of another dtype: the torch ops
            costs = torch.nan_to_num_(costs, nan=float("inf"), posinf=float("inf"))
            sample_costs = costs[:k]
            w = torch.exp_((sample_costs.min() - sample_costs).div_(self.temperature))
        else:
            w = self._w
            _logits(costs.numpy(), k, c, w_np)
            torch.exp_(w)
        w.div_(w.sum())
        new = nominal + (w @ self._eps_flat).view_as(nominal)
        return new, costs, samples

    def _split_iterate(self, context: Any, guess: torch.Tensor, previous: torch.Tensor,
                       noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The first update of ``fallback="split"``: half the samples around ``guess``, half
        around ``previous``, each half's first row its centre; ``U <- sum_k w_k V_k``.

        Returns:
            ``(new_nominal[H, m], sample_costs[K], [guess weight, guess cost, previous
            cost])``.
        """
        k = noise.shape[0]
        half = (k + 1) // 2
        batch = self._batch[:k]
        torch.add(guess, noise[:half], out=batch[:half])
        torch.add(previous, noise[half:], out=batch[half:])
        batch[0] = guess
        batch[half] = previous
        torch.clamp(batch, self._neg_u_max, self._u_max, out=batch)
        costs = torch.nan_to_num_(self.evaluate(context, batch), nan=float("inf"),
                                  posinf=float("inf"))
        w = torch.exp_((costs.min() - costs).div_(self.temperature))
        w.div_(w.sum())
        new = (w @ batch.view(k, -1)).view_as(guess)
        return new, costs, torch.stack([w[:half].sum(), costs[0], costs[half]])

    def _plans(self, plans: np.ndarray) -> torch.Tensor:
        g = np.nan_to_num(np.asarray(plans, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        g = np.clip(g.reshape(-1, self.horizon, self.u_scale.shape[0]), self.u_low, self.u_high)
        return torch.as_tensor(g, device=self.device, dtype=self.dtype)

    @torch.no_grad()
    def evaluate_plans(self, query: Any, plans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Costs and qualities ``(N,)`` of ``plans`` (``(N, H, m)``): one batched rollout.

        Non-finite entries count as 0 and out-of-bound ones are clipped (as in :meth:`solve`,
        without its logged warning: judging a poor guess is what this is for).
        """
        u = self._plans(plans)
        ctx = self.prepare(query)
        cost, quality, _ = self.model.rollout_assess(ctx, u)
        out = torch.stack([cost, quality]).cpu().numpy().astype(np.float64)
        return out[0], out[1]

    def evaluate_plan(self, query: Any, plan: np.ndarray) -> tuple[float, float]:
        """``(cost, quality)`` of ``plan`` (``(H, m)``, physical units): one rollout, no search.

        ``quality`` is the model's plan-quality measure (for navigation the unweighted
        obstacle + border cost), as in :meth:`solve`.
        """
        cost, quality = self.evaluate_plans(query, plan)
        return float(cost[0]), float(quality[0])

    @torch.no_grad()
    def solve(self, query: Any, initial_guess: np.ndarray) -> SolveResult:
        """Runs ``iterations`` MPPI updates from ``initial_guess`` (``(H, m)``, physical units).

        The result's ``cost`` and ``quality`` are those of the returned plan (the final
        nominal sequence, rolled out once more), ``n_evals`` is ``num_samples *
        iterations`` (plus the fallback's row when one was scored), ``status`` is
        ``max_evals`` (the sample budget is always spent). With a fallback, ``info``
        gains ``start`` (``"guess"`` or ``"previous"``, the plan returned) and
        ``fallback_cost`` (the shifted previous plan's cost, once there is one).
        ``info`` holds the model's weighted cost terms of the plan (``cost_terms``), the
        best sampled trajectory's cost, the device and the model's ``describe`` entries
        (for navigation ``num_obstacles_local``).

        Raises:
            SolverDivergedError: if the model cannot prepare the query or every sampled
                trajectory's cost is non-finite.
        """
        t0 = time.perf_counter()
        self.sanitizer.normalized(initial_guess, self._unit_scale, self._guess64_np)
        ctx = self.prepare(query)
        nominal = self._guess.to(self.device, self.dtype, copy=True)
        extra = None
        shifted = None
        if self.fallback is not None and self._previous is not None:
            prev = self._previous
            shifted = shift_solution(prev)  # shifted by one step
            if self.fallback == PREVIOUS:
                extra = shifted[None]
            elif torch.equal(shifted, nominal):
                shifted = None  # the previous start: the plain solve
        best_sample = None
        split_mass = None
        for i in range(self.iterations):
            noise = self.sample_noise(out=self._noise)
            if i == 0 and self.fallback == "split" and shifted is not None:
                nominal, costs, split_mass = self._split_iterate(ctx, nominal, shifted, noise)
            else:
                nominal, costs, _ = self.iterate(ctx, nominal, noise, extra if i == 0 else None)
            low = (costs if costs.shape[0] == self.num_samples else costs[: self.num_samples]).min()
            best_sample = low if best_sample is None else torch.minimum(best_sample, low)
        nominal = torch.clamp(nominal, self._neg_u_max, self._u_max)
        cost, quality, terms = self.model.rollout_assess(ctx, nominal)
        parts = [cost, quality, best_sample, *terms.values()]
        if extra is not None:
            parts.append(costs[self.num_samples])  # the shifted previous plan's cost
        parts_np = torch.stack(parts).cpu().numpy().astype(np.float64)  # one device sync
        if not math.isfinite(parts_np[2]):
            raise SolverDivergedError(
                f"every MPPI sample from the {type(query).__name__} had a non-finite cost; the "
                "state is invalid or the model diverged (check for NaN in the state)")
        start = GUESS
        if split_mass is not None:
            parts_np_split = split_mass.cpu().numpy()
            start = GUESS if parts_np_split[0] >= 0.5 else PREVIOUS
        if extra is not None:
            fb_cost = parts_np[-1]
            guarded = self.fallback_guard is not None and parts_np[1] <= self.fallback_guard
            if not guarded and fb_cost < parts_np[0]:  # the previous plan is cheaper: keep it
                start = PREVIOUS
                nominal = extra[0]
                cost, quality, terms = self.model.rollout_assess(ctx, nominal)
                parts_np[0:2] = torch.stack([cost, quality]).cpu().numpy()
                if terms:
                    parts_np[3:3 + len(terms)] = torch.stack(list(terms.values())).cpu().numpy()
        if self.fallback is not None:
            self._previous = nominal
            self.start_counts[start] += 1
        solution = nominal.cpu().numpy().astype(np.float64)
        np.minimum(np.maximum(solution, -self.u_scale, out=solution), self.u_scale, out=solution)
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        elapsed = time.perf_counter() - t0
        status = SolveStatus.MAX_EVALS if math.isfinite(parts_np[0]) else SolveStatus.FAILED
        info = {"cost_terms": dict(zip(terms, parts_np[3:3 + len(terms)].tolist())),
                "best_sample_cost": float(parts_np[2]), **self.model.describe(ctx),
                "device": self._device_name}
        if self.fallback is not None:
            info["start"] = start
            if extra is not None:
                info["fallback_cost"] = float(parts_np[-1])
            if split_mass is not None:
                info["guess_weight"] = float(parts_np_split[0])
                info["guess_cost"], info["fallback_cost"] = (float(v) for v in parts_np_split[1:])
        n_evals = self.num_samples * self.iterations + (extra is not None)
        return SolveResult(solution=solution, cost=float(parts_np[0]), n_evals=n_evals,
                           solve_time=elapsed, early_stop=False, status=status,
                           quality=float(parts_np[1]), info=info)
