"""Derivative-free MPC: COBYLA (and kin) on any objective ``z -> (cost, quality)``.

The solver sees an :class:`~torchrl_warmstart.mpc.objective.Objective` only (path
tracking is :class:`~torchrl_warmstart.mpc.costs.PathTrackingObjective`); optionally it
searches ``k`` move-blocking knots instead of every step
(:mod:`~torchrl_warmstart.mpc.blocking`).

Backends (``backend=`` / ``conf/solver/cobyla.yaml``):

- ``"scipy_fortran"`` (default): scipy's compiled COBYLA (``scipy.optimize._cobyla``,
  scipy <= 1.15), called directly. The fastest here (see ``benchmarks/bench_cobyla.py``).
- ``"scipy"``: ``scipy.optimize.minimize(method="COBYLA")`` of whatever scipy is
  installed (scipy >= 1.16 ships the pure-Python PRIMA port, ~10x slower).
- ``"nlopt"``: ``nlopt.LN_COBYLA``; ``"nlopt_bobyqa"``, ``"nlopt_newuoa"``
  (NEWUOA_BOUND), ``"nlopt_sbplx"``: other compiled derivative-free methods of the
  optional ``nlopt`` package, with the box ``[-1, 1]`` as bounds
  (``benchmarks/bench_warm.py`` compares them).

The stop rule (:mod:`~torchrl_warmstart.mpc.stop`, checked at every evaluation, the first
included) and the evaluation cap are enforced by raising from inside the objective, which
every backend propagates; the solver keeps the best point it saw itself, so the result
never depends on how a backend reports an interrupted run.
"""
from __future__ import annotations

import importlib.util
import os
import threading
import time
from typing import Callable

import numpy as np

from torchrl_warmstart.mpc.blocking import MoveBlocking
from torchrl_warmstart.mpc.objective import Objective
from torchrl_warmstart.mpc.solver import GuessSanitizer, SolveResult, SolveStatus, SymmetricBounds
from torchrl_warmstart.mpc.stop import NoStop, QualityBelow, StopRule, make_stop_rule

__all__ = ["CobylaSolver", "COBYLA_BACKENDS", "available_backends", "SolverDivergedError"]

COBYLA_BACKENDS = ("scipy_fortran", "scipy", "nlopt", "nlopt_bobyqa", "nlopt_newuoa",
                   "nlopt_sbplx")


class SolverDivergedError(RuntimeError):
    """The cost became non-finite for every evaluated plan (a state far off the model)."""


class _Stop(Exception):
    pass


def available_backends() -> list[str]:
    """The COBYLA backends that can run in this environment."""
    out = []
    if importlib.util.find_spec("scipy.optimize._cobyla") is not None:
        out.append("scipy_fortran")
    out.append("scipy")
    if importlib.util.find_spec("nlopt") is not None:
        out.extend(b for b in COBYLA_BACKENDS if b.startswith("nlopt"))
    return out


class _quiet_fd2:
    """Redirects file descriptor 2 to /dev/null inside a ``with`` block (thread-safe)."""

    _lock = threading.Lock()
    _devnull: int | None = None

    def __enter__(self):
        self._lock.acquire()
        if _quiet_fd2._devnull is None:
            _quiet_fd2._devnull = os.open(os.devnull, os.O_WRONLY)
        self._saved = os.dup(2)
        os.dup2(_quiet_fd2._devnull, 2)
        return self

    def __exit__(self, *exc):
        os.dup2(self._saved, 2)
        os.close(self._saved)
        self._lock.release()
        return False


def _noop(x):
    return None


def _run_scipy_fortran(fun: Callable, x0: np.ndarray, rhobeg: float, rhoend: float,
                       maxfun: int) -> None:
    from scipy.optimize import _cobyla

    def calcfc(x, con):
        return fun(x)

    info = np.zeros(4, np.float64)
    # f2py prints "capi_return is NULL" to fd 2 whenever the objective raises (our early
    # stop); silence fd 2 for the duration of the call only.
    with _quiet_fd2():
        _cobyla.minimize(calcfc, m=0, x=np.copy(x0), rhobeg=rhobeg, rhoend=rhoend, iprint=0,
                         maxfun=maxfun, dinfo=info, callback=_noop)


def _run_scipy(fun: Callable, x0: np.ndarray, rhobeg: float, rhoend: float, maxfun: int) -> None:
    from scipy.optimize import minimize

    with _quiet_fd2():  # scipy<=1.15 wraps the same Fortran code (see above)
        minimize(fun, x0, method="COBYLA", tol=rhoend,
                 options={"maxiter": maxfun, "rhobeg": rhobeg})


def _nlopt_runner(algorithm: str, bounded: bool) -> Callable:
    def run(fun: Callable, x0: np.ndarray, rhobeg: float, rhoend: float, maxfun: int) -> None:
        import nlopt

        opt = nlopt.opt(getattr(nlopt, algorithm), x0.size)
        opt.set_min_objective(lambda x, grad: fun(x))
        opt.set_maxeval(maxfun + 1)  # the objective raises at the cap first
        if bounded:  # the kernels clip to [-1, 1]; bounds keep these methods inside the box
            opt.set_lower_bounds(-np.ones(x0.size))
            opt.set_upper_bounds(np.ones(x0.size))
        opt.set_initial_step(rhobeg)
        opt.set_xtol_abs(rhoend)
        try:
            opt.optimize(np.clip(x0, -1.0, 1.0) if bounded else np.copy(x0))
        except nlopt.ForcedStop as err:  # nlopt wraps exceptions raised in the objective
            raise _Stop() from err
        except SystemError as err:  # ... or, when it was about to return anyway, SWIG does
            if isinstance(err.__cause__ or err.__context__, _Stop):
                raise _Stop() from err
            raise

    return run


_RUNNERS = {"scipy_fortran": _run_scipy_fortran, "scipy": _run_scipy,
            "nlopt": _nlopt_runner("LN_COBYLA", bounded=False),
            "nlopt_bobyqa": _nlopt_runner("LN_BOBYQA", bounded=True),
            "nlopt_newuoa": _nlopt_runner("LN_NEWUOA_BOUND", bounded=True),
            "nlopt_sbplx": _nlopt_runner("LN_SBPLX", bounded=True)}


class CobylaSolver(SymmetricBounds):
    """MPC solved by COBYLA (or another derivative-free backend) from an initial guess.

    Decision variables are the ``H x m`` controls normalized by their bounds (or, with
    ``blocking=k``, ``k`` interpolation knots per control); the objective's kernel clips
    them to ``[-1, 1]`` (no explicit bound constraints).

    Args:
        objective: the problem (:class:`~torchrl_warmstart.mpc.objective.Objective`).
            ``None`` builds the path-tracking objective from the legacy keyword arguments
            (``horizon``, ``steer_max``, ``throttle_max``, ``weights``, ``params``, ``v_ref``).
        max_evals: evaluation cap (the paper's 100 or 200).
        stop: the stop rule (:mod:`~torchrl_warmstart.mpc.stop`; a rule or its config
            dict); ``None``: the legacy ``early_stop`` / ``early_stop_xte`` pair.
        early_stop: ``False`` disables every stop rule (the expert); ``True`` with
            ``stop=None`` is the paper's rule ``QualityBelow(early_stop_xte)``.
        early_stop_xte: the paper rule's threshold (m), used only when ``stop`` is ``None``.
        blocking: number of move-blocking knots ``k`` (``None``: every step is a variable,
            the paper's formulation).
        backend: one of :data:`COBYLA_BACKENDS`.
        rhobeg: initial trust-region radius (initial step) in normalized units.
        rhoend: final trust-region radius.
        horizon, steer_max, throttle_max, weights, params, v_ref: the path-tracking
            objective's arguments when ``objective`` is ``None``.

    Examples:
        >>> from torchrl_warmstart.mpc.problem import PathTrackingQuery
        >>> from torchrl_warmstart.tracks import generate_track
        >>> track = generate_track(0)
        >>> solver = CobylaSolver(max_evals=100, blocking=5)
        >>> q = PathTrackingQuery(track, np.r_[track.pose_at(0.0), 10.0], np.zeros(2))
        >>> res = solver.solve(q, np.zeros((25, 2)))
        >>> res.solution.shape, res.n_evals <= 100
        ((25, 2), True)
    """

    def __init__(self, objective: Objective | None = None, max_evals: int = 100,
                 stop: StopRule | dict | None = None, early_stop: bool = True,
                 early_stop_xte: float = 0.1, blocking: int | None = None,
                 backend: str = "scipy_fortran", rhobeg: float = 0.1, rhoend: float = 1e-4,
                 horizon: int = 25, steer_max: float = 1.2, throttle_max: float = 5.0,
                 weights=None, params=None, v_ref: float = 10.0) -> None:
        if backend not in _RUNNERS:
            raise ValueError(f"unknown COBYLA backend {backend!r}; choose one of {COBYLA_BACKENDS}")
        if backend not in available_backends():
            raise ImportError(
                f"COBYLA backend {backend!r} is not available here (available: "
                f"{available_backends()}); 'scipy_fortran' needs scipy<=1.15 (pinned in "
                "constraints.txt), the nlopt backends need `pip install nlopt` (extra 'nlopt')")
        if max_evals < 1:
            raise ValueError(f"max_evals must be >= 1, got {max_evals}")
        if objective is None:
            # Legacy shim: builds the path-tracking objective from the old keyword
            # arguments; it goes once the problems/ layer builds the objective.
            from torchrl_warmstart.dynamics import BicycleParams
            from torchrl_warmstart.mpc.costs import CostWeights, PathTrackingObjective

            objective = PathTrackingObjective(
                horizon=horizon, steer_max=steer_max, throttle_max=throttle_max,
                weights=CostWeights() if weights is None else weights,
                params=BicycleParams() if params is None else params, v_ref=v_ref)
        self.objective = objective
        self.horizon = int(objective.horizon)
        self.control_dim = int(objective.control_dim)
        self.u_scale = np.asarray(objective.u_scale, dtype=np.float64)
        self.max_evals = int(max_evals)
        if not early_stop:
            self.stop: StopRule = NoStop()
        elif stop is None:
            self.stop = QualityBelow(float(early_stop_xte))
        else:
            self.stop = make_stop_rule(stop)
        self.blocking = None if blocking is None else MoveBlocking(self.horizon, int(blocking),
                                                                   self.control_dim)
        self.backend = backend
        self.rhobeg = float(rhobeg)
        self.rhoend = float(rhoend)
        self._run = _RUNNERS[backend]
        self.sanitizer = GuessSanitizer(-self.u_scale, self.u_scale, horizon=self.horizon)

    @property
    def early_stop(self) -> bool:
        """Whether a stop rule can end a solve before the cap."""
        return not isinstance(self.stop, NoStop)

    def cost_for(self, track):
        """The (cached) path-tracking cost of ``track`` (path-tracking objectives only)."""
        return self.objective.cost_for(track)

    def evaluate_plan(self, query, plan: np.ndarray) -> tuple[float, float]:
        """``(cost, quality)`` of ``plan`` (``(H, m)``, physical units): one evaluation.

        Non-finite entries count as 0 and out-of-bound ones are clipped (as in :meth:`solve`,
        without its logged warning: judging a poor guess is what this is for).
        """
        g = np.nan_to_num(np.asarray(plan, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        z = np.ascontiguousarray((g.reshape(self.horizon, self.control_dim) / self.u_scale).ravel())
        kernel, args = self.objective.bind(query)
        cost, quality = kernel(z, *args)
        return float(cost), float(quality)

    def first_evaluation_plan(self, plan: np.ndarray) -> np.ndarray:
        """The ``(H, m)`` plan (physical units) that :meth:`solve` evaluates first when started
        from ``plan``: non-finite entries zeroed, clipped to the bounds and, with move
        blocking, projected onto the knots and expanded back. ``evaluate_plan`` of it is
        the value of that first evaluation (what a portfolio compares, and what the
        problem's plan cost computes).

        Examples:
            >>> s = CobylaSolver(blocking=5)
            >>> p = s.first_evaluation_plan(np.full((25, 2), 9.0))
            >>> bool(np.allclose(p, s.u_scale))
            True
        """
        g = np.nan_to_num(np.asarray(plan, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        g = np.clip(g.reshape(self.horizon, self.control_dim), -self.u_scale, self.u_scale)
        if self.blocking is None:
            return g
        z = self.blocking.expand(self.blocking.project((g / self.u_scale).ravel()))
        return np.clip(z, -1.0, 1.0) * self.u_scale

    def solve(self, query, initial_guess: np.ndarray) -> SolveResult:
        """Runs the backend from ``initial_guess`` (``(H, m)``, physical units).

        Raises:
            SolverDivergedError: if every evaluated plan had a non-finite cost.
        """
        t0 = time.perf_counter()
        guess = self.sanitizer(initial_guess)
        kernel, args = self.objective.bind(query)
        z0 = (guess / self.u_scale).ravel()
        if self.blocking is not None:
            kernel, args = self.blocking.bind(kernel, args)
            z0 = self.blocking.project(z0)
        best_z = z0.copy()
        n_evals = 0
        best = np.inf
        best_q = np.inf
        stopped = False
        cap = self.max_evals
        rule = None if isinstance(self.stop, NoStop) else self.stop

        def fun(z):
            nonlocal n_evals, best, best_q, stopped
            c, q = kernel(z, *args)
            n_evals += 1
            if c < best:
                best = c
                best_q = q
                best_z[:] = z
            if rule is not None and rule(c, q, n_evals):
                stopped = True
                raise _Stop()
            if n_evals >= cap:
                raise _Stop()
            return c if c < 1e20 else 1e20  # also maps NaN to a large finite value

        status = SolveStatus.CONVERGED
        try:
            self._run(fun, z0, self.rhobeg, self.rhoend, cap)
        except _Stop:
            status = SolveStatus.EARLY_STOP if stopped else SolveStatus.MAX_EVALS
        if not np.isfinite(best):
            raise SolverDivergedError(
                f"every plan evaluated from state {np.asarray(getattr(query, 'state', query)).tolist()} "
                "had a non-finite cost; the state is invalid or the model diverged (check for "
                "NaN in the state or an unbounded control)")
        if status == SolveStatus.CONVERGED and n_evals >= cap:
            status = SolveStatus.MAX_EVALS
        plan = best_z if self.blocking is None else self.blocking.expand(best_z)
        solution = np.clip(plan, -1.0, 1.0).reshape(self.horizon, self.control_dim) * self.u_scale
        return SolveResult(solution=solution, cost=float(best), n_evals=n_evals,
                           solve_time=time.perf_counter() - t0,
                           early_stop=status == SolveStatus.EARLY_STOP, status=status,
                           quality=float(best_q))
