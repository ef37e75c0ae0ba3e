"""Linear move blocking: ``k`` control knots over the horizon, interpolated to every step.

COBYLA (and BOBYQA, NEWUOA) spend their first ``n + 1`` (``2n + 1``) evaluations on the
initial interpolation set whatever the start, and their per-iteration linear algebra grows
with ``n``. With the ``H x m`` plan written as ``U = B Y`` (``B``: the ``(H, k)`` linear
interpolation basis of ``k`` evenly spaced knots, ``Y``: ``(k, m)`` knot values) the solver
searches ``n = k m`` variables instead of ``H m``: a near-answer start is then cheap.

An initial guess is projected onto the knots by least squares (exact for a plan that is
already piecewise linear on the knots); the solution is expanded back.
"""
from __future__ import annotations

from typing import Callable

import numba
import numpy as np
from numba.core.registry import CPUDispatcher

from torchrl_warmstart.infra.logging import get_logger

__all__ = ["MoveBlocking", "interpolation_basis", "blocked_kernel", "compiled"]

log = get_logger(__name__)


def interpolation_basis(horizon: int, knots: int) -> np.ndarray:
    """``(horizon, knots)`` linear interpolation weights of ``knots`` evenly spaced knots.

    Knot ``i`` sits at step ``i (H - 1) / (k - 1)``; one knot is a constant plan.

    Examples:
        >>> interpolation_basis(5, 3).tolist()
        [[1.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]]
    """
    if not 1 <= knots <= horizon:
        raise ValueError(f"blocking needs 1 <= knots <= horizon ({horizon}), got {knots}")
    if knots == 1:
        return np.ones((horizon, 1))
    pos = np.linspace(0.0, knots - 1.0, horizon)  # step h in knot coordinates
    basis = np.zeros((horizon, knots))
    lo = np.minimum(np.floor(pos).astype(int), knots - 2)
    frac = pos - lo
    basis[np.arange(horizon), lo] = 1.0 - frac
    basis[np.arange(horizon), lo + 1] = frac
    return basis


_BLOCKED: dict[Callable, Callable] = {}
_COMPILED: dict[Callable, Callable] = {}


def compiled(kernel: Callable) -> Callable:
    """``kernel`` as a numba function: as is when it is one, else compiled with ``numba.njit``.

    Compiled code (the move-blocking wrapper) can only call compiled kernels; a plain
    Python kernel is compiled for the user (once, logged). Whether numba can type it shows
    at its first call: :class:`~torchrl_warmstart.mpc.cobyla.CobylaSolver` then raises a
    ``TypeError`` saying so.

    Examples:
        >>> def k(z):
        ...     return z.sum(), 0.0
        >>> compiled(k)(np.ones(3))
        (3.0, 0.0)
    """
    if isinstance(kernel, CPUDispatcher):
        return kernel
    fn = _COMPILED.get(kernel)
    if fn is None:
        log.info("compiling the plain-Python kernel %s with numba.njit (decorate it with "
                 "@numba.njit to do this yourself)", getattr(kernel, "__qualname__", kernel))
        fn = _COMPILED[kernel] = numba.njit(kernel)
    return fn


def blocked_kernel(kernel: Callable) -> Callable:
    """A compiled ``blocked(y, basis, zbuf, *args)``: expands the knots, then ``kernel(zbuf, *args)``.

    ``y`` holds ``k x m`` knot values (knot-major), ``zbuf`` is the preallocated ``H x m``
    plan it writes (no allocation per call). One compiled function per ``kernel`` (cached).
    """
    fn = _BLOCKED.get(kernel)
    if fn is None:
        inner = compiled(kernel)

        @numba.njit
        def blocked(y, basis, zbuf, *args):
            horizon, k = basis.shape
            m = zbuf.shape[0] // horizon
            for h in range(horizon):
                for j in range(m):
                    acc = 0.0
                    for i in range(k):
                        acc += basis[h, i] * y[i * m + j]
                    zbuf[h * m + j] = acc
            return inner(zbuf, *args)

        fn = _BLOCKED[kernel] = blocked
    return fn


class MoveBlocking:
    """Maps an ``(H, m)`` plan to ``k`` knots and back (normalized units).

    Args:
        horizon: ``H``.
        knots: ``k``.
        control_dim: ``m``.

    Examples:
        >>> mb = MoveBlocking(25, 3, 2)
        >>> y = np.array([[0.1, 1.0], [0.3, 0.0], [-0.2, -0.5]])
        >>> plan = mb.expand(y.ravel())
        >>> plan.shape, bool(np.allclose(mb.project(plan), y.ravel()))
        ((25, 2), True)
    """

    def __init__(self, horizon: int, knots: int, control_dim: int) -> None:
        self.horizon = int(horizon)
        self.knots = int(knots)
        self.control_dim = int(control_dim)
        self.basis = np.ascontiguousarray(interpolation_basis(self.horizon, self.knots))
        self._pinv = np.linalg.pinv(self.basis)

    @property
    def n_vars(self) -> int:
        """Number of decision variables ``k m``."""
        return self.knots * self.control_dim

    def project(self, plan: np.ndarray) -> np.ndarray:
        """Least-squares knots ``(k m,)`` of the ``(H, m)`` plan."""
        return (self._pinv @ np.asarray(plan, dtype=np.float64).reshape(
            self.horizon, self.control_dim)).ravel()

    def project_into(self, plan: np.ndarray, out: np.ndarray) -> np.ndarray:
        """:meth:`project` of a float64 ``(H m,)`` plan into ``out`` (``(k m,)``, no
        allocation; the same product)."""
        np.matmul(self._pinv, plan.reshape(self.horizon, self.control_dim),
                  out=out.reshape(self.knots, self.control_dim))
        return out

    def expand(self, y: np.ndarray) -> np.ndarray:
        """The ``(H, m)`` plan of the knots ``y`` (``(k m,)``)."""
        return self.basis @ np.asarray(y, dtype=np.float64).reshape(self.knots, self.control_dim)

    def bind(self, kernel: Callable, args: tuple) -> tuple[Callable, tuple]:
        """``(kernel', args')`` evaluating ``kernel`` on the expansion of the knots.

        The plan buffer is allocated once per :class:`MoveBlocking` (a solver binds one
        problem at a time); each call of ``kernel'`` allocates nothing.
        """
        zbuf = self.__dict__.get("_zbuf")
        if zbuf is None:
            zbuf = self._zbuf = np.zeros(self.horizon * self.control_dim)
        return blocked_kernel(kernel), (self.basis, zbuf, *args)
