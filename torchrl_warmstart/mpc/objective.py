"""The objective protocol of the derivative-free solvers: ``z -> (cost, quality)``.

A solver such as :class:`~torchrl_warmstart.mpc.CobylaSolver` optimizes normalized
controls ``z = u / u_scale`` (``horizon x control_dim`` values, flattened step-major),
and knows nothing else about the problem. An objective binds one problem instance
(``query``) to a compiled kernel and its arguments; the solver's hot loop is then one
``kernel(z, *args)`` call per evaluation, which must allocate nothing and clip ``z`` to
``[-1, 1]`` itself (the clip replaces bound constraints).

``quality`` is the problem's own plan-quality measure (lower is better): accumulated
|xte| for path tracking. Stop rules (:mod:`~torchrl_warmstart.mpc.stop`) compare it, and
the cost, with thresholds.
"""
from __future__ import annotations

from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

__all__ = ["Objective"]


@runtime_checkable
class Objective(Protocol):
    """What a derivative-free MPC solver needs from a problem.

    Attributes:
        horizon: number of control steps ``H``.
        control_dim: controls per step ``m``.
        u_scale: ``(m,)`` control bounds; the controls are ``[-u_scale, u_scale]`` and the
            solver's variables are ``z = u / u_scale``.

    Examples:
        A quadratic with its minimum at ``z = 0.3`` (quality: the largest deviation):

        >>> import numba
        >>> @numba.njit
        ... def quad(z, target):
        ...     c = 0.0
        ...     q = 0.0
        ...     for i in range(z.shape[0]):
        ...         d = min(max(z[i], -1.0), 1.0) - target
        ...         c += d * d
        ...         q = max(q, abs(d))
        ...     return c, q
        >>> class Quadratic:
        ...     horizon, control_dim, u_scale = 4, 1, np.ones(1)
        ...     def bind(self, query):
        ...         return quad, (float(query),)
        >>> isinstance(Quadratic(), Objective)
        True
    """

    horizon: int
    control_dim: int
    u_scale: np.ndarray

    def bind(self, query: Any) -> tuple[Callable, tuple]:
        """``(kernel, args)`` with ``kernel(z, *args) -> (cost, quality)`` for ``query``."""
        ...
