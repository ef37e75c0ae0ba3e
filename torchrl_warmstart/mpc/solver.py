"""The solver interface shared by every MPC solver, and guess sanitation."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numba
import numpy as np

from torchrl_warmstart.infra.logging import get_logger

__all__ = ["SolveStatus", "SolveResult", "Solver", "SolverWrapper", "SymmetricBounds", "GuessSanitizer",
           "SolverDivergedError"]

log = get_logger(__name__)


class SolverDivergedError(RuntimeError):
    """The cost became non-finite for every evaluated plan (a state far off the model)."""


class SolveStatus:
    """Why a solve ended (string constants, so that results serialize as text)."""

    EARLY_STOP = "early_stop"  #: the plan met the early-stop criterion
    MAX_EVALS = "max_evals"  #: the evaluation cap was reached
    CONVERGED = "converged"  #: the optimizer's own tolerance was met
    FAILED = "failed"  #: the backend reported an error; the best point seen is returned

    ALL = (EARLY_STOP, MAX_EVALS, CONVERGED, FAILED)


@dataclass
class SolveResult:
    """What every solver returns.

    Attributes:
        solution: ``(H, m)`` controls, within the control bounds.
        cost: cost of ``solution``.
        n_evals: number of cost evaluations (COBYLA) or sampled trajectories (MPPI).
        solve_time: wall time of the solve in seconds (the solver only; the policy's
            inference time is added by whoever reports it).
        early_stop: whether the stop rule fired.
        status: one of :class:`SolveStatus`.
        quality: the problem's plan-quality measure of ``solution`` (lower is better, in
            the problem's own unit). Stop rules and the DAgger gate compare it with a
            threshold.
        info: backend-specific extras.
    """

    solution: np.ndarray
    cost: float
    n_evals: int
    solve_time: float
    early_stop: bool
    status: str
    quality: float = float("nan")
    info: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class Solver(Protocol):
    """An MPC solver: a problem instance plus an initial guess in, a :class:`SolveResult` out.

    Every solver also evaluates a single plan (``evaluate_plan``: one cost evaluation, no
    search), which is what the DAgger gate and the portfolio warm start use, and may
    define ``reset()`` (called by the MPC transform at the start of every episode) when
    it keeps state across solves.
    """

    horizon: int
    max_evals: int

    def solve(self, query: Any, initial_guess: np.ndarray) -> SolveResult:
        """Solves from ``initial_guess`` (``(H, m)``) for the problem instance ``query``."""
        ...

    def evaluate_plan(self, query: Any, plan: np.ndarray) -> tuple[float, float]:
        """``(cost, quality)`` of the plan ``(H, m)`` (physical units) on ``query``'s problem.

        Non-finite entries count as 0 and out-of-bound ones are clipped, as in ``solve``.
        """
        ...


class SolverWrapper:
    """Base of a solver that wraps another: public names it does not define are the inner
    solver's (``horizon``, ``max_evals``, ``u_scale``, ``evaluate_plan``, ...), and
    :meth:`reset` resets the inner solver when it can. Subclasses override what they change.

    Examples:
        >>> class Inner:
        ...     horizon, max_evals, u_scale = 25, 100, np.ones(2)
        >>> w = SolverWrapper(Inner())
        >>> w.horizon, w.max_evals, w.u_scale.shape
        (25, 100, (2,))
    """

    def __init__(self, solver: Any) -> None:
        self.solver = solver

    def __getattr__(self, name: str) -> Any:
        # only called when normal lookup fails: forward public names to the wrapped solver
        if name.startswith("_") or name == "solver":
            raise AttributeError(name)
        try:
            return getattr(self.__dict__["solver"], name)
        except (KeyError, AttributeError):
            raise AttributeError(f"{type(self).__name__} (and its solver) has no attribute "
                                 f"{name!r}") from None

    @property
    def horizon(self) -> int:
        return int(self.solver.horizon)

    @property
    def max_evals(self) -> int:
        return int(self.solver.max_evals)

    def reset(self) -> None:
        """Resets the wrapped solver when it can (the start of an episode)."""
        inner = getattr(self.solver, "reset", None)
        if callable(inner):
            inner()


class SymmetricBounds:
    """Mixin for solvers with symmetric box bounds ``[-u_scale, u_scale]`` per control.

    Examples:
        >>> class S(SymmetricBounds):
        ...     u_scale = np.array([1.2, 5.0])
        >>> S().u_low.tolist(), S().u_high.tolist()
        ([-1.2, -5.0], [1.2, 5.0])
    """

    u_scale: np.ndarray

    @property
    def u_low(self) -> np.ndarray:
        """Lower control bounds ``[m]``."""
        return -self.u_scale

    @property
    def u_high(self) -> np.ndarray:
        """Upper control bounds ``[m]``."""
        return self.u_scale


@numba.njit(cache=True)
def _sanitize_into(g, low, high, tol, scale, out):
    """Writes ``clip(nan_to_0(g), low, high) / scale`` into ``out`` (flat, row-major);
    returns the counts of non-finite and of out-of-bound (beyond ``tol``) entries."""
    rows, m = g.shape
    n_bad = 0
    n_out = 0
    for h in range(rows):
        for j in range(m):
            v = np.float64(g[h, j])
            if not np.isfinite(v):
                v = 0.0
                n_bad += 1
            if v < low[j] - tol[j] or v > high[j] + tol[j]:
                n_out += 1
            v = min(max(v, low[j]), high[j])
            out[h * m + j] = v / scale[j]
    return n_bad, n_out


class GuessSanitizer:
    """Replaces non-finite guess entries and clips out-of-bound ones, with a logged warning.

    A learned policy can emit NaN (a diverged network) or values outside the control
    bounds; neither may crash or silently bias a solver. NaN/inf entries are replaced by
    ``fill`` (zero by default); out-of-bound entries are clipped. The first occurrence of
    each kind is logged as a warning, later ones every ``log_every`` times.

    Examples:
        >>> s = GuessSanitizer(low=np.array([-1., -5.]), high=np.array([1., 5.]))
        >>> g = s(np.array([[np.nan, 9.0], [0.5, -1.0]]))
        >>> g.tolist()
        [[0.0, 5.0], [0.5, -1.0]]
        >>> s.counts
        {'nonfinite': 1, 'out_of_bounds': 1}
    """

    def __init__(self, low: np.ndarray, high: np.ndarray, horizon: int | None = None,
                 log_every: int = 1000) -> None:
        self.low = np.asarray(low, dtype=np.float64)
        self.high = np.asarray(high, dtype=np.float64)
        self.horizon = horizon
        self.log_every = log_every
        self.counts = {"nonfinite": 0, "out_of_bounds": 0}
        # float32 round-off of a solution at the bound is not worth a warning
        self._tol = 1e-5 * np.maximum(np.abs(self.high - self.low), 1.0)

    def _warn(self, kind: str, msg: str) -> None:
        self.counts[kind] += 1
        c = self.counts[kind]
        if c == 1 or c % self.log_every == 0:
            log.warning("%s (occurrence %d; further ones logged every %d)", msg, c, self.log_every)

    def __call__(self, guess: np.ndarray) -> np.ndarray:
        kind = np.asarray(guess).dtype.kind
        if kind not in "fiu":  # complex would lose its imaginary part, bool read as 0/1
            name = {"c": "complex", "b": "bool"}.get(kind, str(np.asarray(guess).dtype))
            raise TypeError(f"initial guess has dtype {np.asarray(guess).dtype} ({name}); a "
                            "guess is real controls in physical units (a float array of "
                            "shape (horizon, controls))")
        g = np.array(guess, dtype=np.float64, copy=True)
        if g.ndim == 1:
            g = g.reshape(-1, self.low.shape[0])
        if self.horizon is not None and g.shape != (self.horizon, self.low.shape[0]):
            raise ValueError(f"initial guess has shape {tuple(np.shape(guess))}, expected "
                             f"({self.horizon}, {self.low.shape[0]}) = (horizon, controls)")
        bad = ~np.isfinite(g)
        if bad.any():
            self._warn("nonfinite", f"initial guess has {int(bad.sum())} NaN/inf entries; "
                       "replaced by 0 (check the warm-start policy for divergence)")
            g[bad] = 0.0
        # float32 round-off of a solution at the bound is not worth a warning
        tol = 1e-5 * np.maximum(np.abs(self.high - self.low), 1.0)
        out = (g < self.low - tol) | (g > self.high + tol)
        if out.any():
            self._warn("out_of_bounds", f"initial guess has {int(out.sum())} entries outside the "
                       f"control bounds [{self.low.tolist()}, {self.high.tolist()}]; clipped")
        np.clip(g, self.low, self.high, out=g)
        return g

    def normalized(self, guess: np.ndarray, scale: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The sanitized guess divided by ``scale``, flattened into ``out`` (``(H m,)``).

        Same values and warnings as ``self(guess) / scale``, in one compiled pass without
        allocation (the solvers' per-solve path).
        """
        g = guess if isinstance(guess, np.ndarray) else np.asarray(guess, dtype=np.float64)
        m = self.low.shape[0]
        if g.ndim == 1 and g.shape[0] % m == 0:
            g = g.reshape(-1, m)
        if g.ndim != 2 or (self.horizon is not None and g.shape != (self.horizon, m)) \
                or g.dtype.kind != "f" or g.shape[0] * m != out.shape[0]:
            g = self(guess)  # the general path (and its errors)
            np.divide(g.reshape(-1), np.tile(scale, g.shape[0]), out=out)
            return out
        n_bad, n_out = _sanitize_into(g, self.low, self.high, self._tol, scale, out)
        if n_bad:
            self._warn("nonfinite", f"initial guess has {n_bad} NaN/inf entries; "
                       "replaced by 0 (check the warm-start policy for divergence)")
        if n_out:
            self._warn("out_of_bounds", f"initial guess has {n_out} entries outside the "
                       f"control bounds [{self.low.tolist()}, {self.high.tolist()}]; clipped")
        return out
