"""Derivative-free MPC: COBYLA (and kin) on any objective ``z -> (cost, quality)``.

The solver sees an :class:`~torchrl_warmstart.mpc.objective.Objective` only (a problem
builds it); optionally it searches ``k`` move-blocking knots instead of every step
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
included) and the evaluation cap are enforced by the solver; the solver keeps the best
point it saw itself, so the result never depends on how a backend reports its end. The
per-solve work outside the evaluations is kept small (``benchmarks/bench_controller.py``):

- the cap is the backend's own limit (``maxfun`` / ``maxeval``): no exception;
- the first evaluation (the initial guess) is made before the backend is called; a guess
  that meets the stop rule (or a cap of 1) never starts the backend, otherwise the
  backend's first evaluation (at the same point) is served from it;
- a later stop tells ``nlopt`` to stop (``force_stop``); scipy's Fortran cannot be told,
  so it is interrupted by an exception, with fd 2 silenced only around those calls (f2py
  prints "capi_return is NULL" when a callback raises);
- buffers and the backend object are allocated once per solver; guess sanitation and
  scaling are one compiled call.
"""
from __future__ import annotations

import importlib.util
import math
import os
import threading
import time
from typing import Callable

import numba
import numpy as np
from numba.core.errors import TypingError

from torchrl_warmstart.mpc.blocking import MoveBlocking
from torchrl_warmstart.mpc.objective import Objective
from torchrl_warmstart.mpc.solver import (GuessSanitizer, SolveResult, SolverDivergedError,
                                          SolveStatus, SymmetricBounds)
from torchrl_warmstart.mpc.stop import NoStop, StopRule, make_stop_rule

__all__ = ["CobylaSolver", "COBYLA_BACKENDS", "available_backends"]

COBYLA_BACKENDS = ("scipy_fortran", "scipy", "nlopt", "nlopt_bobyqa", "nlopt_newuoa",
                   "nlopt_sbplx")


@numba.njit(cache=True)
def _clip_scale(plan, scale):
    """``plan[:] = clip(plan, -1, 1) * scale`` in place (``np.clip``'s values, NaN kept, then
    one multiply: the same bits as the two numpy calls, in one compiled pass)."""
    horizon, m = plan.shape
    for h in range(horizon):
        for j in range(m):
            v = plan[h, j]
            if v < -1.0:
                v = -1.0
            elif v > 1.0:
                v = 1.0
            plan[h, j] = v * scale[j]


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


def _run_scipy_fortran(fun: Callable, x0: np.ndarray, rhobeg: float, rhoend: float,
                       maxfun: int) -> None:
    """scipy's Fortran COBYLA on ``fun(z, con) -> float`` from ``x0``, at most ``maxfun``
    evaluations (fd 2 silenced: ``fun`` may raise to stop)."""
    from scipy.optimize import _cobyla

    with _quiet_fd2():
        _cobyla.minimize(fun, 0, np.array(x0, dtype=np.float64), float(rhobeg), float(rhoend),
                         np.zeros(4), id, 0, int(maxfun))


class _Backend:
    """One derivative-free method, set up once per solver (dimension, radii, cap).

    ``run(fun, x0)`` minimizes ``fun(z, extra) -> float`` from ``x0`` with at most ``maxfun``
    evaluations; ``stop()`` is called by ``fun`` when the stop rule fires and returns
    whether ``fun`` must raise :class:`_Stop` (the backend cannot be told). ``quiet``: an
    exception raised through the backend prints to fd 2 (f2py), which is silenced then.
    ``exact_cap``: the backend never evaluates past ``maxfun`` by itself (nlopt's BOBYQA
    does for a cap below its interpolation set: the solver stops it at the cap).
    """

    quiet = False
    exact_cap = True
    first_at_x0 = True  # its first evaluation is at x0 exactly (BOBYQA moves x0 off the bounds)
    check_first = False  # compare the first evaluated point with x0 (not guaranteed by the code)

    def __init__(self, n: int, rhobeg: float, rhoend: float, maxfun: int) -> None:
        self.n, self.rhobeg, self.rhoend, self.maxfun = int(n), float(rhobeg), float(rhoend), int(maxfun)

    def run(self, fun: Callable, x0: np.ndarray) -> None:
        raise NotImplementedError

    def stop(self) -> bool:
        return True


class _ScipyFortranBackend(_Backend):
    # f2py: positional arguments (keyword parsing costs more than the call), the builtin
    # ``id`` as the per-iteration callback (the cheapest callable f2py accepts), the
    # decision vector and info buffers allocated once. The cap is Fortran's own MAXFUN;
    # an early stop raises (f2py has no other way out).
    quiet = True

    def __init__(self, n: int, rhobeg: float, rhoend: float, maxfun: int) -> None:
        super().__init__(n, rhobeg, rhoend, maxfun)
        from scipy.optimize import _cobyla

        self._minimize = _cobyla.minimize
        self._x = np.zeros(self.n)
        self._dinfo = np.zeros(4)

    def run(self, fun: Callable, x0: np.ndarray) -> None:
        x = self._x
        x[:] = x0
        self._minimize(fun, 0, x, self.rhobeg, self.rhoend, self._dinfo, id, 0, self.maxfun)


class _ScipyBackend(_Backend):
    quiet = True  # scipy<=1.15 wraps the same Fortran code (see above)

    def run(self, fun: Callable, x0: np.ndarray) -> None:
        from scipy.optimize import minimize

        minimize(lambda z: fun(z, None), x0, method="COBYLA", tol=self.rhoend,
                 options={"maxiter": self.maxfun, "rhobeg": self.rhobeg})


class _NloptBackend(_Backend):
    # One nlopt.opt per solver; the cap and an early stop are nlopt's force_stop (its
    # ForcedStop is raised by optimize, after the fact, not through the objective).
    exact_cap = False
    def __init__(self, n: int, rhobeg: float, rhoend: float, maxfun: int, algorithm: str,
                 bounded: bool) -> None:
        super().__init__(n, rhobeg, rhoend, maxfun)
        import nlopt

        self.first_at_x0 = algorithm == "LN_COBYLA"
        self.check_first = True

        self._forced = nlopt.ForcedStop
        self.bounded = bounded
        opt = nlopt.opt(getattr(nlopt, algorithm), self.n)
        opt.set_min_objective(self._objective)
        # the solver stops it at the cap (force_stop); maxeval one beyond it keeps nlopt's
        # own choices (BOBYQA's start depends on it) those of a run interrupted at the cap
        opt.set_maxeval(self.maxfun + 1)
        if bounded:  # the kernels clip to [-1, 1]; bounds keep these methods inside the box
            opt.set_lower_bounds(-np.ones(self.n))
            opt.set_upper_bounds(np.ones(self.n))
        opt.set_initial_step(self.rhobeg)
        opt.set_xtol_abs(self.rhoend)
        self.opt = opt
        self._fun: Callable | None = None

    def _objective(self, x, grad):
        return self._fun(x, grad)

    def run(self, fun: Callable, x0: np.ndarray) -> None:
        self._fun = fun
        try:
            self.opt.optimize(np.clip(x0, -1.0, 1.0) if self.bounded else np.array(x0))
        except self._forced:
            pass
        except SystemError as err:  # SWIG, when the objective raised as nlopt returned
            if isinstance(err.__cause__ or err.__context__, _Stop):
                raise _Stop() from err
            raise
        finally:
            self._fun = None

    def stop(self) -> bool:
        self.opt.force_stop()
        return False


def _nlopt(algorithm: str, bounded: bool) -> Callable[..., _Backend]:
    def make(n: int, rhobeg: float, rhoend: float, maxfun: int) -> _Backend:
        return _NloptBackend(n, rhobeg, rhoend, maxfun, algorithm, bounded)

    return make


_RUNNERS = {"scipy_fortran": _ScipyFortranBackend, "scipy": _ScipyBackend,
            "nlopt": _nlopt("LN_COBYLA", bounded=False),
            "nlopt_bobyqa": _nlopt("LN_BOBYQA", bounded=True),
            "nlopt_newuoa": _nlopt("LN_NEWUOA_BOUND", bounded=True),
            "nlopt_sbplx": _nlopt("LN_SBPLX", bounded=True)}


class CobylaSolver(SymmetricBounds):
    """MPC solved by COBYLA (or another derivative-free backend) from an initial guess.

    Decision variables are the ``H x m`` controls normalized by their bounds (or, with
    ``blocking=k``, ``k`` interpolation knots per control); the objective's kernel clips
    them to ``[-1, 1]`` (no explicit bound constraints).

    Args:
        objective: the problem (:class:`~torchrl_warmstart.mpc.objective.Objective`):
            its ``bind(query)`` gives a compiled kernel ``z -> (cost, quality)``.
        max_evals: evaluation cap (the paper's 100 or 200).
        stop: the stop rule (:mod:`~torchrl_warmstart.mpc.stop`; a rule or its config
            dict); ``None``: none, every solve runs to the cap or to convergence (the
            expert).
        blocking: number of move-blocking knots ``k`` (``None``: every step is a variable,
            the paper's formulation).
        backend: one of :data:`COBYLA_BACKENDS`.
        rhobeg: initial trust-region radius (initial step) in normalized units.
        rhoend: final trust-region radius.

    Examples:
        >>> import numba
        >>> @numba.njit
        ... def kernel(z, target):  # drive every control to `target`
        ...     c = 0.0
        ...     for i in range(z.shape[0]):
        ...         c += (z[i] - target) ** 2
        ...     return c, c
        >>> class ToTarget:
        ...     horizon, control_dim, u_scale = 10, 1, np.array([2.0])
        ...     def bind(self, query):
        ...         return kernel, (float(query),)
        >>> solver = CobylaSolver(ToTarget(), max_evals=200, blocking=2)
        >>> res = solver.solve(0.5, np.zeros((10, 1)))
        >>> res.solution.shape, bool(abs(res.solution[0, 0] - 1.0) < 1e-2)
        ((10, 1), True)
    """

    def __init__(self, objective: Objective, max_evals: int = 100,
                 stop: StopRule | dict | None = None, blocking: int | None = None,
                 backend: str = "scipy_fortran", rhobeg: float = 0.1,
                 rhoend: float = 1e-4) -> None:
        if backend not in _RUNNERS:
            raise ValueError(f"unknown COBYLA backend {backend!r}; choose one of {COBYLA_BACKENDS}")
        if backend not in available_backends():
            raise ImportError(
                f"COBYLA backend {backend!r} is not available here (available: "
                f"{available_backends()}); 'scipy_fortran' needs scipy<=1.15 (pinned in "
                "constraints.txt), the nlopt backends need `pip install nlopt` (extra 'nlopt')")
        if max_evals < 1:
            raise ValueError(f"max_evals must be >= 1, got {max_evals}")
        if not all(hasattr(objective, a) for a in ("bind", "horizon", "control_dim", "u_scale")):
            raise TypeError(f"CobylaSolver needs an Objective (bind, horizon, control_dim, "
                            f"u_scale), got {type(objective).__name__}; see "
                            "torchrl_warmstart.mpc.objective.Objective")
        self.objective = objective
        self.horizon = int(objective.horizon)
        self.control_dim = int(objective.control_dim)
        self.u_scale = np.asarray(objective.u_scale, dtype=np.float64)
        self.max_evals = int(max_evals)
        self.stop: StopRule = NoStop() if stop is None else make_stop_rule(stop)
        self.blocking = None if blocking is None else MoveBlocking(self.horizon, int(blocking),
                                                                   self.control_dim)
        self.backend = backend
        self.rhobeg = float(rhobeg)
        self.rhoend = float(rhoend)
        # a rule may set the trust radii (Converge) and read per-solve settings (reset(query))
        self.rhobeg = float(getattr(self.stop, "rhobeg", self.rhobeg))
        self.rhoend = float(getattr(self.stop, "rhoend", self.rhoend))
        self._rule_reset = getattr(self.stop, "reset", None)
        self.sanitizer = GuessSanitizer(-self.u_scale, self.u_scale, horizon=self.horizon)
        # built on first use and rebuilt when the settings change (nlopt objects do not pickle)
        self._backend: _Backend | None = None
        self._backend_key: tuple = ()
        self._best_z = np.zeros(0)
        self._z_full = np.zeros(self.horizon * self.control_dim)
        self._z_knots = np.zeros(0 if self.blocking is None else self.blocking.n_vars)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_backend"] = None
        state["_backend_key"] = ()
        return state

    @staticmethod
    def _diverged(query) -> None:
        raise SolverDivergedError(
            f"every plan evaluated from state {np.asarray(getattr(query, 'state', query)).tolist()} "
            "had a non-finite cost; the state is invalid or the model diverged (check for "
            "NaN in the state or an unbounded control)")

    def _backend_traits(self) -> tuple[bool, bool]:
        """``(first_at_x0, bounded_start)`` of the configured backend (cached per backend):
        whether its first evaluation is at the start exactly (served from the evaluation made
        before it runs), and whether it starts from the guess clipped to the box."""
        traits = self.__dict__.get("_traits")
        if traits is None or traits[0] != self.backend:
            b = self._get_backend(self.horizon * self.control_dim if self.blocking is None
                                  else self.blocking.n_vars)
            traits = self._traits = (self.backend, (bool(b.first_at_x0), isinstance(
                b, _NloptBackend) and bool(b.bounded)))
        return traits[1]

    @property
    def _rule(self) -> StopRule | None:
        return None if isinstance(self.stop, NoStop) else self.stop

    def _get_backend(self, n: int) -> _Backend:
        key = (self.backend, n, self.rhobeg, self.rhoend, self.max_evals)
        if self._backend is None or key != self._backend_key:
            self._backend = _RUNNERS[self.backend](n, self.rhobeg, self.rhoend, self.max_evals)
            self._backend_key = key
            self._best_z = np.zeros(n)
        return self._backend

    @property
    def early_stop(self) -> bool:
        """Whether a stop rule can end a solve before the cap."""
        return not isinstance(self.stop, NoStop)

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

    def first_evaluations(self, query, plans, rule=None
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, bool]:
        """The first evaluation of a solve from each of ``plans``, in order, with one bind.

        For each plan: ``(cost, quality)`` of the point :meth:`solve` evaluates first from it,
        exactly as :meth:`solve` computes it (the plan sanitized and, with move blocking,
        projected onto the knots). With ``rule`` (``rule(cost, quality, 1) -> bool``) the
        evaluation stops after the first plan that meets it, so the arrays may be shorter
        than ``plans``, and that plan's solution is returned: what a solve capped at one
        evaluation returns from it (expanded and clipped). What a portfolio of starts costs
        per candidate: one kernel call, no per-candidate setup.

        Returns:
            ``(costs, qualities, solution, met)``: a non-finite cost is returned as ``inf``;
            ``met`` tells whether the last evaluated plan met ``rule``; ``solution`` is the
            ``(H, m)`` solution from that plan when ``met``, else ``None``.
        """
        kernel, args = self.objective.bind(query)
        blocking = self.blocking
        if blocking is not None:
            kernel, args = blocking.bind(kernel, args)
        costs, quals = [], []
        z_full = np.empty_like(self._z_full)
        for plan in plans:
            z0 = self.sanitizer.normalized(plan, self.u_scale, z_full)
            if blocking is not None:
                z0 = blocking.project(z0)
            c, q = kernel(z0, *args)
            c = float(c) if math.isfinite(c) else math.inf
            q = float(q) if math.isfinite(q) else math.inf
            costs.append(c)
            quals.append(q)
            if rule is not None and c < math.inf and rule(c, q, 1):
                return np.asarray(costs), np.asarray(quals), self._solution(z0), True
        return np.asarray(costs), np.asarray(quals), None, False

    def _solution(self, z: np.ndarray) -> np.ndarray:
        """The ``(H, m)`` plan (physical units) of the solver's variables ``z``: the same
        operations as ``clip(expand(z), -1, 1) * u_scale``, into one new array."""
        if self.blocking is None:
            plan = z.reshape(self.horizon, self.control_dim).copy()
        else:
            b = self.blocking
            plan = np.matmul(b.basis, z.reshape(b.knots, b.control_dim))
        _clip_scale(plan, self.u_scale)
        return plan

    def first_evaluation_plan(self, plan: np.ndarray) -> np.ndarray:
        """The ``(H, m)`` plan (physical units) that :meth:`solve` evaluates first when started
        from ``plan``: non-finite entries zeroed, clipped to the bounds and, with move
        blocking, projected onto the knots and expanded back. ``evaluate_plan`` of it is
        the value of that first evaluation (what a portfolio compares, and what the
        problem's plan cost computes).

        Examples:
            >>> class Box:  # any objective: only its shape and bounds matter here
            ...     horizon, control_dim, u_scale = 25, 2, np.array([1.4, 5.0])
            ...     def bind(self, query):
            ...         raise NotImplementedError
            >>> s = CobylaSolver(Box(), blocking=5)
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
            TypeError: if numba cannot compile the objective's kernel (move blocking calls
                it from compiled code).
        """
        try:
            return self._solve(query, initial_guess)
        except TypingError as err:
            name = getattr(self.objective.bind(query)[0], "__qualname__", "the kernel")
            raise TypeError(
                f"numba could not compile the objective's kernel {name} (move blocking calls it "
                "from compiled code): write it with numpy arrays and scalars only (no Python "
                "objects, no globals other than numba functions) and decorate it with "
                f"@numba.njit; numba said: {str(err).splitlines()[0]}") from err

    def _solve(self, query, initial_guess: np.ndarray) -> SolveResult:
        t0 = time.perf_counter()
        z0 = self.sanitizer.normalized(initial_guess, self.u_scale, self._z_full)
        kernel, args = self.objective.bind(query)
        blocking = self.blocking
        if blocking is not None:
            kernel, args = blocking.bind(kernel, args)
            z0 = blocking.project_into(z0, self._z_knots)
        first_at_x0, bounded_start = self._backend_traits()
        if bounded_start:
            z0 = np.clip(z0, -1.0, 1.0)  # where these backends evaluate first
        best_z = self._best_z
        if best_z.shape[0] != z0.shape[0]:
            best_z = self._best_z = np.zeros(z0.shape[0])
        best_z[:] = z0
        cap = self.max_evals
        rule = self._rule
        if self._rule_reset is not None:
            self._rule_reset(query)
        n_evals = 0
        best = best_q = np.inf
        stopped = False
        first: list[float] = []
        if first_at_x0:
            # the first evaluation before the backend: a guess that meets the rule ends here;
            # otherwise the backend's first evaluation (at z0) is served from it
            c0, q0 = kernel(z0, *args)
            n_evals = 1
            if c0 < best:
                best, best_q = c0, q0
            stopped = rule is not None and rule(c0, q0, 1)
            if stopped or cap == 1:
                if not best < np.inf:
                    self._diverged(query)
                return SolveResult(self._solution(best_z), float(best), 1,
                                   time.perf_counter() - t0, stopped,
                                   SolveStatus.EARLY_STOP if stopped else SolveStatus.MAX_EVALS,
                                   float(best_q))
            first.append(c0 if c0 < 1e20 else 1e20)
        backend = self._get_backend(z0.shape[0])
        status = SolveStatus.EARLY_STOP if stopped else SolveStatus.MAX_EVALS
        if not stopped and n_evals < cap:
            request_stop = backend.stop
            exact_cap = backend.exact_cap
            check_first = backend.check_first

            def fun(z, _extra=None):
                nonlocal n_evals, best, best_q, stopped
                if first:
                    if not check_first or np.array_equal(z, z0):
                        return first.pop()
                    first.clear()
                c, q = kernel(z, *args)
                n_evals += 1
                if c < best:
                    best = c
                    best_q = q
                    best_z[:] = z
                if rule is not None and not stopped and rule(c, q, n_evals):
                    stopped = True
                    if request_stop():
                        raise _Stop()
                elif n_evals >= cap and not exact_cap:
                    request_stop()
                return c if c < 1e20 else 1e20  # also maps NaN to a large finite value

            try:
                if rule is not None and backend.quiet:
                    with _quiet_fd2():
                        backend.run(fun, z0)
                else:
                    backend.run(fun, z0)
            except _Stop:
                pass
            if stopped:
                status = SolveStatus.EARLY_STOP
            elif n_evals < cap:
                status = SolveStatus.CONVERGED
        if not best < np.inf:
            self._diverged(query)
        return SolveResult(solution=self._solution(best_z), cost=float(best), n_evals=n_evals,
                           solve_time=time.perf_counter() - t0,
                           early_stop=stopped, status=status, quality=float(best_q))
