"""The horizon rollouts of a state-space problem, for MPPI (torch) and COBYLA (compiled).

From the problem's callables (``step(x, u, p) -> x_next``, ``running_cost(x, u, p)``,
optional ``terminal_cost(x, p)`` and ``quality(x, u, p)``, all elementwise over leading
dimensions, see :mod:`~torchrl_warmstart.problems.state_space.ops`):

- :class:`StateSpaceMPPIModel`: the :class:`~torchrl_warmstart.mpc.mppi.MPPIModel` of
  :class:`~torchrl_warmstart.mpc.mppi.MPPISolver`: ``K`` plans stepped together, the costs
  of the whole horizon in one call, and ``assess_batch`` (a batch of queries, each with its
  scene's parameters) for the differentiable plan cost;
- :class:`StateSpaceObjective`: the :class:`~torchrl_warmstart.mpc.objective.Objective` of
  :class:`~torchrl_warmstart.mpc.cobyla.CobylaSolver`: one numba kernel ``z -> (cost,
  quality)`` compiled from the same callables (a numpy loop when numba cannot type them).

Conventions (those of ``pytorch_mppi``): the running cost of step ``t`` is taken at the
state the control ``u_t`` leads to, ``x_{t+1} = step(x_t, u_t)``; the terminal cost at the
last state; the plan quality is the mean over the horizon of ``quality`` (default: the
total cost). A running cost may return a tuple of named terms (the problem's
``cost_terms``), each summed over the horizon and weighted by ``solver.weights``.
"""
from __future__ import annotations

import collections
import functools
import logging
from typing import Any, Callable, NamedTuple, Sequence

import numba
import numpy as np
import torch

from torchrl_warmstart.mpc.mppi import MPPIModel
from torchrl_warmstart.mpc.solver import SolverDivergedError

__all__ = ["Scene", "StateSpaceQuery", "params_type", "StateSpaceMPPIModel",
           "StateSpaceObjective", "Callables"]

logger = logging.getLogger(__name__)


class Scene(NamedTuple):
    """A scene: a name and its parameters (a namedtuple of floats, ``p.mass``...)."""

    name: str
    params: Any


class StateSpaceQuery(NamedTuple):
    """What the MPC solves at one step: the measured state (float64) and the scene."""

    state: np.ndarray
    scene: Scene


def params_type(owner: type, names: Sequence[str]) -> type:
    """The namedtuple of a problem's parameters (importable, so its scenes pickle)."""
    import sys

    cls = collections.namedtuple(f"{owner.__name__}Params", list(names), module=owner.__module__)
    setattr(sys.modules[owner.__module__], cls.__name__, cls)
    return cls


class Callables(NamedTuple):
    """A problem's callables and cost weights (the ``cost_terms``'s, in order; ``()``: the
    running cost returns the total)."""

    step: Callable
    running_cost: Callable
    terminal_cost: Callable | None = None
    quality: Callable | None = None
    weights: tuple[float, ...] = ()


def _total(c: Any, weights: Sequence[float], reduce: Callable) -> tuple[Any, dict]:
    """``(total, {term index: weighted term})`` of a running cost's value(s)."""
    if not isinstance(c, tuple):
        return reduce(c), {}
    if len(c) != len(weights):
        raise ValueError(f"running_cost returned {len(c)} terms for {len(weights)} cost_terms")
    terms = {i: w * reduce(v) for i, (w, v) in enumerate(zip(weights, c))}
    total = terms[0]
    for i in range(1, len(c)):
        total = total + terms[i]
    return total, terms


class StateSpaceMPPIModel(MPPIModel):
    """The MPPI model of a state-space problem (context: the state tensor and the params).

    Args:
        fns: the problem's :class:`Callables`.
        term_names: names of the cost terms (``SolveResult.info["cost_terms"]``).

    Examples:
        >>> from collections import namedtuple
        >>> from torchrl_warmstart.mpc.mppi import MPPISolver
        >>> P = namedtuple("P", "dt")
        >>> fns = Callables(lambda x, u, p: x + p.dt * u, lambda x, u, p: (x ** 2).sum(-1))
        >>> solver = MPPISolver(StateSpaceMPPIModel(fns), horizon=5, u_max=[1.0],
        ...                     noise_sigma=[0.5], seed=0)
        >>> q = StateSpaceQuery(np.ones(1), Scene("a", P(0.1)))
        >>> solver.evaluate_plan(q, np.zeros((5, 1)))[0]  # five steps at x = 1
        5.0
    """

    def __init__(self, fns: Callables, term_names: Sequence[str] = ()) -> None:
        self.fns = fns
        self.term_names = tuple(term_names)

    def prepare(self, query: StateSpaceQuery, horizon: int, device: torch.device,
                dtype: torch.dtype) -> tuple[torch.Tensor, Any]:
        x0 = super().prepare(np.asarray(query.state, dtype=np.float64), horizon, device, dtype)
        return x0, query.scene.params

    def rollout(self, context: tuple[torch.Tensor, Any], controls: torch.Tensor) -> torch.Tensor:
        x0, p = context
        step, x = self.fns.step, x0.expand(*controls.shape[:-2], x0.shape[-1])
        xs = []
        for u in controls.unbind(-2):
            x = step(x, u, p)
            xs.append(x)
        return torch.stack(xs, -2)

    def _cost(self, states, p, costs):
        f = self.fns
        cost, terms = _total(costs, f.weights, lambda v: v.sum(-1))
        if f.terminal_cost is not None:
            cost = cost + f.terminal_cost(states[..., -1, :], p)
        return cost, terms

    def _assess(self, states, controls, p, costs, qualities):
        cost, terms = self._cost(states, p, costs)
        quality = cost if qualities is None else qualities.mean(-1)
        return cost, quality, {self.term_names[i]: v for i, v in terms.items()}

    def assess(self, context, states, controls):
        p = context[1]
        q = None if self.fns.quality is None else self.fns.quality(states, controls, p)
        return self._assess(states, controls, p, self.fns.running_cost(states, controls, p), q)

    def cost(self, context, states, controls):  # the hot path: no quality
        p = context[1]
        return self._cost(states, p, self.fns.running_cost(states, controls, p))[0]

    def quality(self, context, states, controls):
        return self.assess(context, states, controls)[1]

    def assess_batch(self, queries: Sequence[StateSpaceQuery], controls: torch.Tensor
                     ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(cost, quality)`` ``(B,)`` of plans ``(B, H, m)``, one query (state, scene) per
        row, in one batched rollout with gradients (the plan cost of ``ablation=cost``)."""
        kw = dict(dtype=controls.dtype, device=controls.device)
        x = torch.as_tensor(np.stack([np.asarray(q.state, dtype=np.float64) for q in queries]), **kw)
        p = type(queries[0].scene.params)(*(torch.as_tensor(np.array(v, dtype=np.float64), **kw)
                                            for v in zip(*(q.scene.params for q in queries))))
        f = self.fns
        xs, cs, qs = [], [], []
        for t in range(controls.shape[-2]):  # per step: the params are (B,), the states (B, n)
            u = controls[:, t, :]
            x = f.step(x, u, p)
            xs.append(x)
            cs.append(f.running_cost(x, u, p))
            if f.quality is not None:
                qs.append(f.quality(x, u, p))
        costs = tuple(torch.stack(c, -1) for c in zip(*cs)) if isinstance(cs[0], tuple) \
            else torch.stack(cs, -1)
        cost, quality, _ = self._assess(torch.stack(xs, -2), controls, p, costs,
                                        torch.stack(qs, -1) if qs else None)
        return cost, quality.detach()


def _zero_quality(x, u, p):
    return 0.0


def _zero_terminal(x, p):
    return 0.0


@functools.lru_cache(maxsize=None)
def _compiled_kernel(fns: Callables, m: int) -> Callable:
    step, cost = numba.njit(fns.step), numba.njit(fns.running_cost)
    own_quality = fns.quality is not None
    quality = numba.njit(fns.quality if own_quality else _zero_quality)
    terminal = numba.njit(fns.terminal_cost or _zero_terminal)
    n_terms = len(fns.weights)

    @numba.njit
    def combine(c, weights):
        if n_terms == 0:
            return np.asarray(c).item()
        total = 0.0
        i = 0
        for v in numba.literal_unroll(c):
            total += weights[i] * np.asarray(v).item()
            i += 1
        return total

    @numba.njit
    def kernel(z, x0, p, u_scale, weights):
        horizon = z.shape[0] // m
        x = x0.copy()
        u = np.empty(m)
        c_total = 0.0
        q_total = 0.0
        for h in range(horizon):
            for j in range(m):
                u[j] = u_scale[j] * min(max(z[h * m + j], -1.0), 1.0)
            x = step(x, u, p)
            c = combine(cost(x, u, p), weights)
            c_total += c
            if own_quality:
                q_total += np.asarray(quality(x, u, p)).item()
        c_total += np.asarray(terminal(x, p)).item()
        return c_total, (q_total / horizon if own_quality else c_total)

    return kernel


def _numpy_kernel(fns: Callables, m: int) -> Callable:
    def kernel(z, x0, p, u_scale, weights):
        u_all = u_scale * np.clip(z.reshape(-1, m), -1.0, 1.0)
        x, c_total, q_total = x0.copy(), 0.0, 0.0
        for u in u_all:
            x = np.asarray(fns.step(x, u, p), dtype=np.float64)
            c_total += float(_total(fns.running_cost(x, u, p), weights, float)[0])
            if fns.quality is not None:
                q_total += float(fns.quality(x, u, p))
        if fns.terminal_cost is not None:
            c_total += float(fns.terminal_cost(x, p))
        return c_total, (q_total / len(u_all) if fns.quality is not None else c_total)

    return kernel


class StateSpaceObjective:
    """The COBYLA objective of a state-space problem: ``kernel(z, x0, params, u_scale,
    weights) -> (cost, quality)`` compiled by numba from the callables.

    Args:
        fns: the problem's :class:`Callables` (plain functions: numba compiles them).
        horizon: ``H``.
        u_max: the symmetric control bounds ``(m,)``.
        compiled: compile with numba (``False``: the numpy loop, the reference).

    Examples:
        >>> from collections import namedtuple
        >>> P = namedtuple("P", "dt")
        >>> fns = Callables(lambda x, u, p: x + p.dt * u, lambda x, u, p: x[..., 0] ** 2)
        >>> obj = StateSpaceObjective(fns, horizon=5, u_max=[1.0])
        >>> kernel, args = obj.bind(StateSpaceQuery(np.ones(1), Scene("a", P(0.1))))
        >>> kernel(np.zeros(5), *args)  # cost; quality (no quality callable: the cost)
        (5.0, 5.0)
    """

    def __init__(self, fns: Callables, horizon: int, u_max: Sequence[float],
                 compiled: bool = True) -> None:
        self.fns = fns
        self.horizon = int(horizon)
        self.u_scale = np.asarray(u_max, dtype=np.float64).reshape(-1)
        self.control_dim = int(self.u_scale.shape[0])
        self.weights = np.asarray(fns.weights or (0.0,), dtype=np.float64)
        self.compiled = bool(compiled)
        self.kernel = _compiled_kernel(fns, self.control_dim) if compiled else \
            _numpy_kernel(fns, self.control_dim)
        self._checked = not compiled

    def _check(self, args: tuple) -> None:
        """Compiles the kernel on its first query; falls back to numpy (said once) when numba
        cannot type the callables."""
        self._checked = True
        try:
            self.kernel(np.zeros(self.horizon * self.control_dim), *args)
        except numba.core.errors.TypingError as err:
            logger.warning("numba cannot compile %s (%s); COBYLA evaluates the callables in "
                           "numpy, far slower (write them with "
                           "torchrl_warmstart.problems.state_space.ops)",
                           getattr(self.fns.step, "__qualname__", "the callables"),
                           str(err).splitlines()[0])
            self.compiled = False
            self.kernel = _numpy_kernel(self.fns, self.control_dim)

    def bind(self, query: StateSpaceQuery) -> tuple[Callable, tuple]:
        x0 = np.ascontiguousarray(query.state, dtype=np.float64)
        if not np.all(np.isfinite(x0)):
            raise SolverDivergedError(f"the state {x0.tolist()} is non-finite")
        args = (x0, query.scene.params, self.u_scale, self.weights)
        if not self._checked:
            self._check(args)
        return self.kernel, args
