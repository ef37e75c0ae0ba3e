"""Portfolio warm start: evaluate a few candidate starts once each, solve from the best.

MISO (Sharony et al., 2024) guards a learned initial guess this way: the candidates
(the given guess, the previous solution shifted by one step, all zeros) are each
evaluated once with the solver's own cost (``solver.evaluate_plan``) and the solve
starts from the cheapest, so that a learned start is never worse than the classical
ones at the start of the search. :class:`PortfolioSolver` wraps any
:class:`~torchrl_warmstart.mpc.solver.Solver` (COBYLA and MPPI alike) and is one
itself.

Accounting, so that a portfolio is compared honestly with a plain solver:

- ``n_evals`` is the inner solver's count plus one per candidate evaluated. For COBYLA
  the chosen candidate is evaluated again as the optimizer's first point (that
  evaluation really runs twice), so a solve that early-stops at once reports
  ``n_candidates + 1``. For MPPI each candidate is one rollout, counted like a sample.
- ``solve_time`` is the inner solve's time plus the wall time of the candidate
  evaluations and the choice.
- ``max_evals`` is the inner cap plus the number of candidates (the most a solve reports).
- With a solver that evaluates starts in order under its stop rule
  (``first_evaluations``: COBYLA), the first candidate that meets the rule is the answer
  at once: the solve from it would stop at its
  first evaluation and return it. A guess that meets the rule therefore costs one
  evaluation, as without a portfolio; the inner solver runs only when none does.

A *guarded* portfolio (``guard`` set: ``solver.portfolio_guard``) keeps the first
candidate (the guess) whenever its plan quality is at most ``guard`` and falls back to
the cheapest candidate only when it is not: a learned guess is used as it is unless its
plan is unsafe or poor in the problem's own quality unit (navigation: obstacle and border
contact), so the portfolio changes only the solves it must.

What "never worse" means. Each candidate is judged by the value of the solver's first
evaluation from it (for COBYLA with move blocking: the candidate projected onto the knots,
``CobylaSolver.first_evaluation_plan``), and the solver keeps the best point it evaluates,
so with ``previous`` among the candidates a solve's cost is never above the shifted
previous plan's first-evaluation cost, at every budget from one evaluation on: a learned
guess can only replace ``previous`` where it is better, by construction. The price is one
evaluation per extra candidate.

Candidates whose plans are identical (e.g. the first step of an episode, where the
guess of a zeros policy is the zeros plan) are evaluated once, under the first name.
"""
from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np

from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.mpc.solver import SolveResult, SolveStatus, Solver, SolverWrapper
from torchrl_warmstart.mpc.stop import NoStop
from torchrl_warmstart.mpc.warmstart import (GUESS, PORTFOLIO_CANDIDATES, PREVIOUS, ZEROS,
                                             shift_plan)

__all__ = ["PORTFOLIO_CANDIDATES", "PortfolioSolver", "with_portfolio"]

log = get_logger(__name__)


class PortfolioSolver(SolverWrapper):
    """A :class:`~torchrl_warmstart.mpc.solver.Solver` that starts from the best of a few starts.

    Each solve evaluates the candidate starts once (``solver.evaluate_plan``, or
    ``solver.evaluate_plans`` in one batch when the solver has it, as
    :class:`~torchrl_warmstart.mpc.mppi.MPPISolver` does), picks the lowest cost (ties:
    the earlier candidate) and runs ``solver.solve`` from it. The wrapper keeps the last
    solution for the ``"previous"`` candidate; :meth:`reset` forgets it (call it at the
    start of every episode; until a first solve there is no previous candidate).
    Attributes it does not have are looked up on the wrapped solver.

    Args:
        solver: the solver to wrap.
        candidates: a non-empty subset of :data:`PORTFOLIO_CANDIDATES`, in tie-break order.
        guard: ``None``: always start from the cheapest candidate. A number: keep the first
            candidate while its plan quality is ``<= guard``, else the cheapest.

    Examples:
        >>> import torch
        >>> from torchrl_warmstart.mpc.mppi import MPPISolver
        >>> mppi = MPPISolver(rollout=lambda x0, u: x0 + torch.cumsum(u, -2),  # hold x at 0
        ...                   running_cost=lambda x, u: (x ** 2).sum(-1), horizon=5,
        ...                   u_max=[1.0], noise_sigma=[0.1], num_samples=16, seed=0)
        >>> solver = PortfolioSolver(mppi)
        >>> res = solver.solve(np.zeros(1), np.full((5, 1), 0.9))  # a poor guess
        >>> res.info["portfolio_choice"], res.n_evals <= solver.max_evals
        ('zeros', True)
    """

    def __init__(self, solver: Solver, candidates: Sequence[str] = PORTFOLIO_CANDIDATES,
                 guard: float | None = None) -> None:
        candidates = tuple(candidates)
        if guard is not None and not float(guard) >= 0:
            raise ValueError(f"portfolio guard must be a quality >= 0 (or None), got {guard!r}")
        self.guard = None if guard is None else float(guard)
        bad = [c for c in candidates if c not in PORTFOLIO_CANDIDATES]
        if not candidates or bad or len(set(candidates)) != len(candidates):
            raise ValueError(f"portfolio candidates must be distinct names from "
                             f"{list(PORTFOLIO_CANDIDATES)}, at least one; got {list(candidates)}")
        for attr in ("solve", "evaluate_plan", "horizon", "max_evals", "u_scale"):
            if not hasattr(solver, attr):
                raise TypeError(f"PortfolioSolver needs a solver with {attr!r} (the Solver "
                                f"protocol and u_scale); got {type(solver).__name__}")
        super().__init__(solver)
        self.candidates = candidates
        self.counts = {c: 0 for c in candidates}
        self._previous: np.ndarray | None = None
        self._shape = (int(solver.horizon), int(np.asarray(solver.u_scale).shape[0]))

    @property
    def max_evals(self) -> int:
        """The wrapped cap plus one evaluation per candidate."""
        return int(self.solver.max_evals) + len(self.candidates)

    @property
    def u_scale(self) -> np.ndarray:
        return self.solver.u_scale

    def reset(self) -> None:
        """Forgets the previous solution (and resets the wrapped solver when it can)."""
        self._previous = None
        super().reset()

    def evaluate_plan(self, query: Any, plan: np.ndarray) -> tuple[float, float]:
        """The wrapped solver's ``(cost, quality)`` of ``plan``."""
        return self.solver.evaluate_plan(query, plan)

    def candidate_plans(self, initial_guess: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """The ``(name, plan)`` pairs a solve from ``initial_guess`` evaluates, duplicates dropped."""
        shape = self._shape
        guess = np.asarray(initial_guess, dtype=np.float64)
        if guess.size != shape[0] * shape[1]:
            raise ValueError(f"initial guess has shape {guess.shape}, expected {shape} "
                             "(horizon, controls)")
        out: list[tuple[str, np.ndarray]] = []
        for name in self.candidates:
            if name == GUESS:
                plan = guess.reshape(shape)
            elif name == ZEROS:
                plan = np.zeros(shape)
            elif self._previous is not None:  # PREVIOUS
                plan = shift_plan(self._previous)
            else:
                continue
            # np.array_equal's values (NaN never equal), with a one-entry test first
            if not any(p[0, 0] == plan[0, 0] and (p == plan).all() for _, p in out):
                out.append((name, plan))
        return out

    def _assess(self, query: Any, plans: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        # judge each candidate by what the solver would evaluate first from it (COBYLA with
        # move blocking projects a start onto its knots), so that the chosen start's first
        # evaluation is exactly the smallest candidate cost
        first = getattr(self.solver, "first_evaluation_plan", None)
        if callable(first):
            plans = [first(p) for p in plans]
        batched = getattr(self.solver, "evaluate_plans", None)
        if callable(batched):
            cost, quality = batched(query, np.stack(plans))
            costs, quality = np.asarray(cost, np.float64), np.asarray(quality, np.float64)
        else:
            cq = np.array([self.solver.evaluate_plan(query, p) for p in plans], dtype=np.float64)
            costs, quality = cq[:, 0], cq[:, 1]
        return (np.where(np.isfinite(costs), costs, np.inf),
                np.where(np.isfinite(quality), quality, np.inf))

    def _stop_rule(self, query: Any) -> Any:
        """The wrapped solver's stop rule, ready for this query, or ``None`` (no rule, or a
        rule that cannot judge a plan here, e.g. a per-state target the query lacks)."""
        rule = getattr(self.solver, "stop", None)
        if rule is None or isinstance(rule, NoStop) or not callable(rule):
            return None
        reset = getattr(rule, "reset", None)
        if callable(reset):
            try:
                reset(query)
            except ValueError:
                return None
        return rule

    def _accepted(self, named: list[tuple[str, np.ndarray]], costs: np.ndarray,
                  quality: np.ndarray, plan: np.ndarray, t0: float) -> SolveResult:
        """The result of a solve whose last evaluated candidate met the stop rule at once
        (``plan``: what a solve from it returns after its first evaluation)."""
        name = named[-1][0]
        self._previous = np.array(plan, dtype=np.float64, copy=True)
        self.counts[name] += 1
        n = len(named)
        return SolveResult(solution=plan, cost=float(costs[n - 1]), n_evals=n,
                           solve_time=time.perf_counter() - t0, early_stop=True,
                           status=SolveStatus.EARLY_STOP, quality=float(quality[n - 1]),
                           info={"portfolio_choice": name, "portfolio_evals": n,
                                 "portfolio_costs": {m: float(c) for (m, _), c in zip(named, costs)}})

    def solve(self, query: Any, initial_guess: np.ndarray) -> SolveResult:
        """Evaluates the candidates, solves from the cheapest and remembers the solution.

        ``info`` gains ``portfolio_choice`` (the chosen candidate's name),
        ``portfolio_costs`` (each evaluated candidate's cost) and ``portfolio_evals``.
        """
        t0 = time.perf_counter()
        named = self.candidate_plans(initial_guess)
        lean = getattr(self.solver, "first_evaluations", None)
        if callable(lean):
            # in order, one bind; the first candidate that meets the stop rule is the answer
            # (the solve from it would stop at its first evaluation and return it)
            costs, quality, first, met = lean(query, [p for _, p in named], self._stop_rule(query))
            if met:
                return self._accepted(named[: len(costs)], costs, quality, first, t0)
        else:
            costs, quality = self._assess(query, [p for _, p in named])
        if self.guard is not None and quality[0] <= self.guard:
            best = 0  # the first candidate's plan is good enough: keep it
        else:
            best = int(np.argmin(costs))  # the first of equal costs
        choice, start = named[best]
        t_choice = time.perf_counter() - t0
        result = self.solver.solve(query, start)
        self._previous = np.array(result.solution, dtype=np.float64, copy=True)
        self.counts[choice] += 1
        info = dict(result.info)
        info.update(portfolio_choice=choice, portfolio_evals=len(named),
                    portfolio_costs={n: float(c) for (n, _), c in zip(named, costs)})
        # a new result (the wrapped solver's is left as it returned it), without the cost
        # of dataclasses.replace on the per-step path
        return SolveResult(result.solution, result.cost, result.n_evals + len(named),
                           result.solve_time + t_choice, result.early_stop, result.status,
                           result.quality, info)


def with_portfolio(solver: Solver, candidates: Sequence[str] | None,
                   guard: float | None = None) -> Solver:
    """``solver`` wrapped in a :class:`PortfolioSolver`, or unchanged for ``None`` / ``[]``.

    The config hook: ``solver.portfolio: [guess, previous, zeros]`` (or ``null``, the
    default: no portfolio) and ``solver.portfolio_guard`` (``null``: the cheapest start).

    Examples:
        >>> from torchrl_warmstart.mpc.mppi import MPPISolver
        >>> mppi = MPPISolver(rollout=lambda x0, u: x0 + u.cumsum(-2),
        ...                   running_cost=lambda x, u: (x ** 2).sum(-1), u_max=[1.0],
        ...                   noise_sigma=[0.1])
        >>> type(with_portfolio(mppi, ["guess", "zeros"])).__name__
        'PortfolioSolver'
        >>> type(with_portfolio(mppi, None)).__name__
        'MPPISolver'
        >>> with_portfolio(mppi, None, guard=0.1)
        Traceback (most recent call last):
        ...
        ValueError: solver.portfolio_guard=0.1 is set but solver.portfolio is None: ...
    """
    if candidates is None or (not isinstance(candidates, str) and len(candidates) == 0):
        if guard is not None:
            raise ValueError(f"solver.portfolio_guard={guard!r} is set but solver.portfolio is "
                             f"{candidates!r}: the guard only chooses among a portfolio's "
                             "candidates, so it would change nothing; set solver.portfolio="
                             "[guess, previous, zeros] too, or drop solver.portfolio_guard")
        return solver
    if isinstance(candidates, str):
        raise ValueError(f"solver.portfolio={candidates!r} must be a list of candidate names "
                         f"from {list(PORTFOLIO_CANDIDATES)} (or null), e.g. [guess, previous, zeros]")
    try:
        return PortfolioSolver(solver, [str(c) for c in candidates], guard=guard)
    except ValueError as err:
        raise ValueError(f"solver.portfolio={list(candidates)}: {err}") from err
