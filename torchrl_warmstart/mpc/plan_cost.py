"""The solver's own plan cost as a differentiable training signal.

A plan cost maps a batch of queries (a TensorDict of the problem's ``"query"`` entries,
see :meth:`ProblemDefinition.encode_query
<torchrl_warmstart.problems.definition.ProblemDefinition.encode_query>`) and initial
guesses ``(B, H, m)`` to ``(cost, quality)``, each ``(B,)``: the value the solver computes
for that guess at its first evaluation. Problems return one from
:meth:`ProblemDefinition.plan_cost
<torchrl_warmstart.problems.definition.ProblemDefinition.plan_cost>`:

- a torch twin of the compiled kernel (path tracking:
  :class:`~torchrl_warmstart.problems.path_tracking.plan_cost.PathTrackingPlanCost`);
- :class:`MPPIPlanCost` for MPPI problems, whose model *is* torch code: the solver's own
  ``model.rollout`` and ``model.cost`` on the clipped guess, with gradients on
  (batched over the queries by the model's ``assess_batch``: navigation's, and the
  state-space base's for the pendulum and every problem on it);
- :class:`FiniteDifferencePlanCost`, the fallback for a problem without a twin: the
  solver's ``evaluate_plan`` forward, central finite differences backward (``2 n``
  evaluations per sample, ``n`` the solver's decision variables: the move-blocking knots
  when the solver blocks).
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np
import torch
from tensordict import TensorDictBase
from torch import nn

from torchrl_warmstart.infra.logging import get_logger

__all__ = ["FiniteDifferencePlanCost", "MPPIPlanCost", "query_rows", "slow_path_of"]

log = get_logger(__name__)

#: model types whose missing ``assess_batch`` was logged already (once per process)
_LOGGED_SLOW: set[str] = set()


def slow_path_of(plan_cost: nn.Module) -> str | None:
    """Why ``plan_cost`` is slow per replayed state (``None``: it is batched).

    Plan-cost modules say so in ``slow_path`` (:class:`MPPIPlanCost` without the model's
    ``assess_batch``, :class:`FiniteDifferencePlanCost` always); others are taken as batched.

    Examples:
        >>> slow_path_of(nn.Identity()) is None
        True
    """
    return getattr(plan_cost, "slow_path", None)


def query_rows(query: TensorDictBase) -> list[dict[str, np.ndarray]]:
    """The rows of a ``(B,)`` query TensorDict as dicts of float64 / int64 numpy arrays."""
    flat = {k: v.detach().cpu().numpy() for k, v in query.items()}
    n = query.batch_size[0]
    return [{k: v[i] for k, v in flat.items()} for i in range(n)]


class _FDCost(torch.autograd.Function):
    @staticmethod
    def forward(ctx, plan, evaluate, queries, grad_fn):
        p = plan.detach().cpu().double().numpy()
        vals = np.array([evaluate(q, p[i]) for i, q in enumerate(queries)], dtype=np.float64)
        ctx.saved = (p, queries, grad_fn)
        ctx.dtype, ctx.device = plan.dtype, plan.device
        cost = torch.as_tensor(vals[:, 0], dtype=plan.dtype, device=plan.device)
        quality = torch.as_tensor(vals[:, 1], dtype=plan.dtype, device=plan.device)
        ctx.mark_non_differentiable(quality)
        return cost, quality

    @staticmethod
    def backward(ctx, grad_cost, grad_quality):
        p, queries, grad_fn = ctx.saved
        g = np.stack([grad_fn(q, p[i]) for i, q in enumerate(queries)])
        g = torch.as_tensor(g, dtype=ctx.dtype, device=ctx.device)
        return g * grad_cost.reshape(-1, 1, 1), None, None, None


class FiniteDifferencePlanCost(nn.Module):
    """The solver's plan cost by its own evaluation, with a finite-difference gradient.

    Forward: ``solver.evaluate_plan(query, guess)`` for every sample (the solver's first
    evaluation of that guess, after the solver's own move-blocking projection when it has
    one). Backward: central differences of that value in the solver's decision variables
    (``solver.blocking`` knots, else every normalized control), mapped back to the guess by
    the chain rule through the projection.

    Args:
        solver: the problem's solver (``evaluate_plan``, ``u_scale``, ``horizon``,
            optionally ``blocking`` with ``project`` / ``expand`` / ``basis``).
        decode: ``decode(row) -> solver query`` for one row of :func:`query_rows`.
        step: the central-difference step, in normalized units.

    Examples:
        >>> from torchrl_warmstart.problems import make_problem  # doctest: +SKIP
        >>> fd = FiniteDifferencePlanCost(p.make_solver(), p.decode_query)  # doctest: +SKIP
    """

    def __init__(self, solver: Any, decode: Callable[[dict], Any], step: float = 1e-4) -> None:
        super().__init__()
        self.solver = solver
        self.decode = decode
        self.step = float(step)

    @property
    def slow_path(self) -> str:
        """What each replayed state costs: one evaluation forward, two per variable backward."""
        blocking = getattr(self.solver, "blocking", None)
        m = int(np.asarray(self.solver.u_scale).reshape(-1).shape[0])
        n = int(blocking.knots) * m if blocking is not None else int(self.solver.horizon) * m
        return (f"finite differences: per replayed state 1 evaluate_plan forward and {2 * n} "
                f"backward ({n} decision variables), one state after the other")

    def _evaluate(self, query: Any, plan: np.ndarray) -> tuple[float, float]:
        s = self.solver
        blocking = getattr(s, "blocking", None)
        if blocking is not None:  # what the solver evaluates first: the knots' expansion
            g = np.clip(plan, -s.u_scale, s.u_scale) / s.u_scale
            plan = blocking.expand(blocking.project(g)) * s.u_scale
        return s.evaluate_plan(query, plan)

    def _gradient(self, query: Any, plan: np.ndarray) -> np.ndarray:
        s = self.solver
        scale = np.asarray(s.u_scale, dtype=np.float64)
        inside = np.abs(plan) < scale  # the guess is clipped to the bounds first
        g = np.clip(plan, -scale, scale) / scale
        blocking = getattr(s, "blocking", None)
        h = self.step
        if blocking is not None:
            y = blocking.project(g)
            grad_y = np.empty_like(y)
            for i in range(y.size):
                e = np.zeros_like(y)
                e[i] = h
                up = s.evaluate_plan(query, blocking.expand(y + e) * scale)[0]
                dn = s.evaluate_plan(query, blocking.expand(y - e) * scale)[0]
                grad_y[i] = (up - dn) / (2 * h)
            # y = pinv(B) g: dJ/dg = pinv(B)^T dJ/dy
            grad_g = (blocking._pinv.T @ grad_y.reshape(blocking.knots, -1))
        else:
            flat = g.ravel()
            grad_g = np.empty_like(flat)
            for i in range(flat.size):
                e = np.zeros_like(flat)
                e[i] = h
                up = s.evaluate_plan(query, (flat + e).reshape(g.shape) * scale)[0]
                dn = s.evaluate_plan(query, (flat - e).reshape(g.shape) * scale)[0]
                grad_g[i] = (up - dn) / (2 * h)
            grad_g = grad_g.reshape(g.shape)
        return grad_g.reshape(plan.shape) / scale * inside

    def forward(self, query: TensorDictBase, plan: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(cost, quality)``, each ``(B,)``; the cost carries the finite-difference gradient."""
        queries = [self.decode(r) for r in query_rows(query)]
        return _FDCost.apply(plan, self._evaluate, queries, self._gradient)


class MPPIPlanCost(nn.Module):
    """The plan cost of an MPPI problem: the solver's own torch model on the guess.

    The guess is clipped to the bounds first (as ``solver.evaluate_plans`` does; no
    gradient through a clipped entry). Then, when the model has an
    ``assess_batch(queries, controls) -> (cost, quality)`` (navigation:
    :meth:`NavigationMPPIModel.assess_batch
    <torchrl_warmstart.problems.navigation.model.NavigationMPPIModel.assess_batch>`, one
    rollout and cost per map for the whole batch), that; otherwise, row by row,
    ``ctx = solver.prepare(query)`` and ``model.assess(ctx, model.rollout(ctx, u), u)``.
    Both give the value the solver computes for the guess, with gradients enabled. The
    solver's ``dtype`` and ``device`` are used.

    Args:
        solver: an :class:`~torchrl_warmstart.mpc.mppi.MPPISolver` (or a portfolio of one).
        decode: ``decode(row) -> solver query``.
        batched: use the model's ``assess_batch`` when it has one (``False``: always the
            per-row loop, the reference the batched path is tested against).

    Examples:
        >>> from torchrl_warmstart.problems import make_problem  # doctest: +SKIP
        >>> cost = MPPIPlanCost(p.make_solver(), p.decode_query)  # doctest: +SKIP
        >>> c, quality = cost(td["query"], guesses)  # doctest: +SKIP
    """

    def __init__(self, solver: Any, decode: Callable[[dict], Any], batched: bool = True) -> None:
        super().__init__()
        self.solver = getattr(solver, "solver", solver)  # unwrap a portfolio
        self.decode = decode
        self.batched = bool(batched)
        why = self.slow_path
        model = type(self.solver.model).__name__
        if self.batched and why is not None and model not in _LOGGED_SLOW:
            _LOGGED_SLOW.add(model)
            log.warning("plan cost: %s; define %s.assess_batch(queries, controls) -> (cost, "
                        "quality) for one batched rollout per batch", why, model)

    @property
    def slow_path(self) -> str | None:
        """``None`` on the batched path; else what each replayed state costs."""
        if self.is_batched:
            return None
        return (f"{type(self.solver.model).__name__} has no assess_batch, so the plan cost runs "
                "the per-row path: per replayed state one solver.prepare(query) and one "
                "rollout, one state after the other (a batch of B states: B sequential "
                "rollouts instead of one batched rollout)")

    @property
    def is_batched(self) -> bool:
        """Whether :meth:`forward` takes the model's batched path."""
        return self.batched and callable(getattr(self.solver.model, "assess_batch", None))

    def forward(self, query: TensorDictBase, plan: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(cost, quality)``, each ``(B,)`` in ``plan``'s dtype; both differentiable (the
        torch model's own graph: ``PlanCostLoss(quality_weight=...)`` descends the quality)."""
        s = self.solver
        u_max = torch.as_tensor(s.u_scale, dtype=s.dtype, device=s.device)
        rows = query_rows(query)
        u_all = plan.to(s.device, s.dtype)
        u_all = torch.maximum(torch.minimum(u_all, u_max), -u_max)
        if self.is_batched:
            c, q = s.model.assess_batch([self.decode(r) for r in rows], u_all)
            return c.to(plan.dtype), q.to(plan.dtype)
        costs, quals = [], []
        for i, r in enumerate(rows):
            ctx = s.prepare(self.decode(r))
            u = u_all[i:i + 1]
            c, q, _ = s.model.assess(ctx, s.model.rollout(ctx, u), u)
            costs.append(c.reshape(()))
            quals.append(q.reshape(()))
        return (torch.stack(costs).to(plan.dtype), torch.stack(quals).to(plan.dtype))


def stack_queries(entries: Sequence[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """Stacks per-step query entries (tests and offline use)."""
    return {k: torch.stack([e[k] for e in entries]) for k in entries[0]}
