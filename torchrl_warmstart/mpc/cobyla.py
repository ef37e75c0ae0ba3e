"""COBYLA path-tracking MPC: swappable backends, early stop inside the objective.

Backends (``backend=`` / ``conf/solver/cobyla.yaml``):

- ``"scipy_fortran"`` (default): scipy's compiled COBYLA (``scipy.optimize._cobyla``,
  scipy <= 1.15), called directly. The fastest here (see ``benchmarks/bench_cobyla.py``).
- ``"scipy"``: ``scipy.optimize.minimize(method="COBYLA")`` of whatever scipy is
  installed (scipy >= 1.16 ships the pure-Python PRIMA port, ~10x slower).
- ``"nlopt"``: ``nlopt.LN_COBYLA`` when the optional ``nlopt`` package is installed.

Early stop (the plan's accumulated |xte| below a threshold) and the evaluation cap are
enforced by raising from inside the objective, which every backend propagates; the
solver keeps the best point it saw itself, so the result never depends on how a
backend reports an interrupted run.
"""
from __future__ import annotations

import importlib.util
import os
import threading
import time
from typing import Callable

import numpy as np

from torchrl_warmstart.dynamics import BicycleParams
from torchrl_warmstart.mpc.costs import CostWeights, PathTrackingCost
from torchrl_warmstart.mpc.problem import PathTrackingQuery
from torchrl_warmstart.mpc.solver import GuessSanitizer, SolveResult, SolveStatus, SymmetricBounds
from torchrl_warmstart.tracks.track import Track

__all__ = ["CobylaSolver", "COBYLA_BACKENDS", "available_backends", "SolverDivergedError"]

COBYLA_BACKENDS = ("scipy_fortran", "scipy", "nlopt")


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
        out.append("nlopt")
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


def _run_nlopt(fun: Callable, x0: np.ndarray, rhobeg: float, rhoend: float, maxfun: int) -> None:
    import nlopt

    opt = nlopt.opt(nlopt.LN_COBYLA, x0.size)
    opt.set_min_objective(lambda x, grad: fun(x))
    opt.set_maxeval(maxfun)
    opt.set_initial_step(rhobeg)
    opt.set_xtol_abs(rhoend)
    try:
        opt.optimize(np.copy(x0))
    except nlopt.ForcedStop as err:  # nlopt wraps exceptions raised in the objective
        raise _Stop() from err


_RUNNERS = {"scipy_fortran": _run_scipy_fortran, "scipy": _run_scipy, "nlopt": _run_nlopt}


class CobylaSolver(SymmetricBounds):
    """Path-tracking MPC solved by COBYLA from a given initial guess.

    Decision variables are the ``H x 2`` controls normalized by their bounds; the cost
    clips them to ``[-1, 1]`` (no explicit bound constraints).

    Args:
        horizon: number of control steps ``H``.
        max_evals: evaluation cap (the paper's 100 or 200).
        early_stop: whether to stop as soon as a plan's accumulated |xte| is below
            ``early_stop_xte`` (checked at every evaluation, the first included).
        early_stop_xte: the threshold (m).
        backend: one of :data:`COBYLA_BACKENDS`.
        rhobeg: initial trust-region radius in normalized units.
        rhoend: final trust-region radius.
        steer_max: steering bound (rad).
        throttle_max: acceleration bound (m/s^2).
        weights: cost weights.
        params: the MPC's internal (noise-free) vehicle model.
        v_ref: reference speed (m/s).

    Examples:
        >>> from torchrl_warmstart.tracks import generate_track
        >>> track = generate_track(0)
        >>> solver = CobylaSolver(max_evals=100)
        >>> q = PathTrackingQuery(track, np.r_[track.pose_at(0.0), 10.0], np.zeros(2))
        >>> res = solver.solve(q, np.zeros((25, 2)))
        >>> res.solution.shape, res.n_evals <= 100
        ((25, 2), True)
    """

    def __init__(self, horizon: int = 25, max_evals: int = 100, early_stop: bool = True,
                 early_stop_xte: float = 0.1, backend: str = "scipy_fortran",
                 rhobeg: float = 0.1, rhoend: float = 1e-4, steer_max: float = 1.2,
                 throttle_max: float = 5.0, weights: CostWeights | dict = CostWeights(),
                 params: BicycleParams = BicycleParams(), v_ref: float = 10.0) -> None:
        if backend not in _RUNNERS:
            raise ValueError(f"unknown COBYLA backend {backend!r}; choose one of {COBYLA_BACKENDS}")
        if backend not in available_backends():
            raise ImportError(
                f"COBYLA backend {backend!r} is not available here (available: "
                f"{available_backends()}); 'scipy_fortran' needs scipy<=1.15 (pinned in "
                "constraints.txt), 'nlopt' needs `pip install nlopt`")
        if max_evals < 1:
            raise ValueError(f"max_evals must be >= 1, got {max_evals}")
        if isinstance(weights, dict):
            weights = CostWeights(**weights)
        self.horizon = int(horizon)
        self.max_evals = int(max_evals)
        self.early_stop = bool(early_stop)
        self.early_stop_xte = float(early_stop_xte)
        self.backend = backend
        self.rhobeg = float(rhobeg)
        self.rhoend = float(rhoend)
        self.cost_kwargs = dict(horizon=self.horizon, steer_max=float(steer_max),
                                throttle_max=float(throttle_max), weights=weights,
                                params=params, v_ref=float(v_ref))
        self.u_scale = np.array([steer_max, throttle_max], dtype=np.float64)
        self._run = _RUNNERS[backend]
        self._costs: dict[int, PathTrackingCost] = {}
        self.sanitizer = GuessSanitizer(-self.u_scale, self.u_scale, horizon=self.horizon)

    def cost_for(self, track: Track) -> PathTrackingCost:
        """The (cached) cost object of ``track``."""
        cost = self._costs.get(id(track))
        if cost is None or cost.track is not track:
            cost = PathTrackingCost(track, **self.cost_kwargs)
            self._costs[id(track)] = cost
        return cost

    def evaluate_plan(self, query: PathTrackingQuery, plan: np.ndarray) -> tuple[float, float]:
        """``(cost, accumulated |xte|)`` of ``plan`` (``(H, 2)``, physical units): one evaluation.

        Non-finite entries count as 0 and out-of-bound ones are clipped (as in :meth:`solve`,
        without its logged warning: judging a poor guess is what this is for).
        """
        g = np.nan_to_num(np.asarray(plan, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        z = np.ascontiguousarray((g.reshape(self.horizon, 2) / self.u_scale).ravel())
        cq = self.cost_for(query.track).query(query.state, query.last_control, query.segment)
        cost, acc = cq(z)
        return float(cost), float(acc)

    def solve(self, query: PathTrackingQuery, initial_guess: np.ndarray) -> SolveResult:
        """Runs COBYLA from ``initial_guess`` (``(H, 2)``, physical units).

        Raises:
            SolverDivergedError: if every evaluated plan had a non-finite cost.
        """
        t0 = time.perf_counter()
        guess = self.sanitizer(initial_guess)
        cost = self.cost_for(query.track)
        cq = cost.query(query.state, query.last_control, query.segment)
        z0 = (guess / self.u_scale).ravel()
        best_z = z0.copy()
        n_evals = 0
        best = np.inf
        best_acc = np.inf
        stopped = False
        cap = self.max_evals
        early = self.early_stop
        thr = self.early_stop_xte
        kernel, args = cq.kernel_args()

        def fun(z):
            nonlocal n_evals, best, best_acc, stopped
            c, acc = kernel(z, *args)
            n_evals += 1
            if c < best:
                best = c
                best_acc = acc
                best_z[:] = z
            if early and acc < thr:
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
        state = {"n": n_evals, "best": best, "best_acc": best_acc}
        if not np.isfinite(state["best"]):
            raise SolverDivergedError(
                f"every plan evaluated from state {np.asarray(query.state).tolist()} had a non-finite "
                "cost; the vehicle state is invalid or the model diverged (check for NaN in "
                "the state or an unbounded control)")
        if status == SolveStatus.CONVERGED and state["n"] >= cap:
            status = SolveStatus.MAX_EVALS
        solution = np.clip(best_z, -1.0, 1.0).reshape(self.horizon, 2) * self.u_scale
        return SolveResult(solution=solution, cost=float(state["best"]), n_evals=state["n"],
                           solve_time=time.perf_counter() - t0,
                           early_stop=status == SolveStatus.EARLY_STOP, status=status,
                           quality=float(state["best_acc"]))
