"""Math for callables that run on torch tensors, numpy arrays and in numba alike.

A state-space problem's ``step``, ``running_cost``, ``terminal_cost`` and ``quality`` are
called with torch tensors by MPPI and the differentiable plan cost, with numpy arrays by
the plant, and compiled by numba into COBYLA's objective. Write them with arithmetic,
``x[..., i]`` indexing and these functions, and one definition serves all three: each
dispatches on its argument (``torch.*`` for a tensor, ``numpy.*`` otherwise) and has a
numba implementation.

Examples:
    >>> import numpy as np, torch
    >>> float(sin(np.float64(0.0))), sin(torch.zeros(2)).tolist()
    (0.0, [0.0, 0.0])
    >>> stack((torch.ones(3), torch.zeros(3))).shape
    torch.Size([3, 2])
    >>> stack((np.float64(1.0), np.float64(2.0))).tolist()
    [1.0, 2.0]
"""
from __future__ import annotations

import math

import numba
import numpy as np
import torch
from numba.extending import overload, register_jitable

__all__ = ["helper", "sin", "cos", "tan", "exp", "log", "sqrt", "tanh", "abs", "remainder", "atan2",
           "minimum", "maximum", "angle_error", "stack"]


def helper(fn):
    """Decorates a helper of the callables (``reference(t, p)``) so that the compiled
    objective can call it too (numba's ``register_jitable``); in Python it is unchanged.

    Examples:
        >>> @helper
        ... def double(x):
        ...     return 2.0 * x
        >>> numba.njit(lambda x: double(x))(1.5)
        3.0
    """
    return register_jitable(fn)


def _unary(name: str, np_fn):
    torch_fn = getattr(torch, name)

    def fn(x):
        return torch_fn(x) if torch.is_tensor(x) else np_fn(x)

    fn.__name__ = fn.__qualname__ = name
    fn.__doc__ = f"``{name}`` of a tensor (torch), an array or a scalar (numpy, numba)."
    overload(fn)(lambda x: (lambda x: np_fn(x)))
    return fn


def _binary(name: str, torch_fn, np_fn):
    def fn(a, b):
        if torch.is_tensor(a) or torch.is_tensor(b):
            ref = a if torch.is_tensor(a) else b
            a, b = (v if torch.is_tensor(v) else torch.as_tensor(v, dtype=ref.dtype,
                                                                  device=ref.device)
                    for v in (a, b))
            return torch_fn(a, b)
        return np_fn(a, b)

    fn.__name__ = fn.__qualname__ = name
    fn.__doc__ = f"``{name}`` of tensors (torch), arrays or scalars (numpy, numba)."
    overload(fn)(lambda a, b: (lambda a, b: np_fn(a, b)))
    return fn


sin = _unary("sin", np.sin)
cos = _unary("cos", np.cos)
tan = _unary("tan", np.tan)
exp = _unary("exp", np.exp)
log = _unary("log", np.log)
sqrt = _unary("sqrt", np.sqrt)
tanh = _unary("tanh", np.tanh)
abs = _unary("abs", np.abs)  # noqa: A001 - the name users expect
remainder = _binary("remainder", torch.remainder, np.remainder)
atan2 = _binary("atan2", torch.atan2, np.arctan2)
minimum = _binary("minimum", torch.minimum, np.minimum)
maximum = _binary("maximum", torch.maximum, np.maximum)


@helper
def angle_error(theta, target):
    """The signed angle from ``target`` to ``theta``, wrapped into ``[-pi, pi)``.

    Examples:
        >>> round(float(angle_error(math.pi + 0.2, math.pi)), 6), float(angle_error(0.0, math.pi))
        (0.2, -3.141592653589793)
    """
    return remainder(theta + (math.pi - target), 2.0 * math.pi) - math.pi


def stack(parts):
    """The components ``parts`` (each ``[...]``) as one ``[..., len(parts)]`` state.

    Broadcasts the parts (a constant component may be a scalar) and keeps torch's autograd.
    """
    if torch.is_tensor(parts[0]) and all(torch.is_tensor(p) and p.shape == parts[0].shape
                                         for p in parts):
        return torch.stack(parts, -1)
    if any(torch.is_tensor(p) for p in parts):
        ref = next(p for p in parts if torch.is_tensor(p))
        parts = [p if torch.is_tensor(p) else torch.as_tensor(p, dtype=ref.dtype, device=ref.device)
                 for p in parts]
        return torch.stack(torch.broadcast_tensors(*parts), -1)
    return np.stack(np.broadcast_arrays(*parts), -1)


@overload(stack)
def _stack(parts):  # the compiled objective's states are 1-D: scalars in, a vector out
    n = len(parts)

    def impl(parts):
        out = np.empty(n)
        i = 0
        for v in numba.literal_unroll(parts):
            out[i] = np.asarray(v).item()
            i += 1
        return out

    return impl
