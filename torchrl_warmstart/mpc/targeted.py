"""A solver whose every query carries a per-state stop target (for :class:`~torchrl_warmstart.mpc.stop.NearTarget`).

:class:`StopTargetSolver` wraps any :class:`~torchrl_warmstart.mpc.solver.Solver`: before
each solve it asks ``target_fn(query)`` for the cost attainable at the query's state
(e.g. a value head trained on the expert's costs), stores it as ``query.stop_target`` and
solves; the inner solver's stop rule reads it once per solve (``rule.reset(query)``), so
an evaluation costs no more than under any other rule. The prediction's wall time is
added to ``solve_time`` (it is part of the solve). The wrapper knows nothing of the
domain: ``target_fn`` does.
"""
from __future__ import annotations

import dataclasses
import time
from typing import Any, Callable

import numpy as np

from torchrl_warmstart.mpc.solver import SolveResult, Solver, SolverWrapper

__all__ = ["StopTargetSolver"]


class StopTargetSolver(SolverWrapper):
    """Sets ``query.stop_target = target_fn(query)`` and solves with the wrapped solver.

    Attributes it does not have are looked up on the wrapped solver (``horizon``,
    ``max_evals``, ``u_scale``, ``stop``, ...), so it is a drop-in
    :class:`~torchrl_warmstart.mpc.solver.Solver`.

    Args:
        solver: the solver to wrap (its stop rule reads ``query.stop_target``).
        target_fn: ``query -> float``, the cost attainable at the query's state.

    Examples:
        >>> from torchrl_warmstart.mpc import CobylaSolver
        >>> from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective
        >>> from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> track = generate_track(0)
        >>> q = PathTrackingQuery(track, np.r_[track.pose_at(0.0), 10.0], np.zeros(2))
        >>> inner = CobylaSolver(PathTrackingObjective(), max_evals=100, blocking=5,
        ...                      stop={"rule": "near_target", "rel_tol": 0.0, "abs_tol": 0.0})
        >>> res = StopTargetSolver(inner, lambda query: 1e9).solve(q, np.zeros((25, 2)))
        >>> res.n_evals, res.early_stop  # any plan beats a target of 1e9
        (1, True)
    """

    def __init__(self, solver: Solver, target_fn: Callable[[Any], float]) -> None:
        if not callable(target_fn):
            raise TypeError(f"target_fn must be callable (query -> float), got {type(target_fn).__name__}")
        super().__init__(solver)
        self.target_fn = target_fn

    def evaluate_plan(self, query: Any, plan: np.ndarray) -> tuple[float, float]:
        """The wrapped solver's ``(cost, quality)`` of ``plan``."""
        return self.solver.evaluate_plan(query, plan)

    def solve(self, query: Any, initial_guess: np.ndarray) -> SolveResult:
        """Predicts the state's target, stores it on the query and solves."""
        t0 = time.perf_counter()
        target = float(self.target_fn(query))
        query.stop_target = target
        t_target = time.perf_counter() - t0
        res = self.solver.solve(query, initial_guess)
        return dataclasses.replace(res, solve_time=res.solve_time + t_target,
                                   info={**res.info, "stop_target": target})
