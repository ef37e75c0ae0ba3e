"""pytorch_mppi's per-step functions as an :class:`~torchrl_warmstart.mpc.mppi.MPPIModel`.

``pytorch_mppi.MPPI(dynamics, running_cost)`` takes ``dynamics(x[K, n], u[K, m]) ->
x_next[K, n]`` and ``running_cost(x[K, n], u[K, m]) -> [K]``, called once per horizon
step, the cost at the state the control led to, and ``terminal_state_cost(states[K, H, n],
actions[K, H, m]) -> [K]``. :class:`StepwiseMPPIModel` runs them exactly so
(``MPPISolver(dynamics=f, running_cost=c)`` builds one); the whole-horizon form is
``MPPISolver(rollout=F, running_cost=C)``.
"""
from __future__ import annotations

from typing import Any, Callable

import torch

from torchrl_warmstart.mpc.mppi import MPPIModel

__all__ = ["StepwiseMPPIModel"]


class StepwiseMPPIModel(MPPIModel):
    """An MPPI model from pytorch_mppi-style per-step functions.

    Args:
        dynamics: ``(x[B, n], u[B, m]) -> x_next[B, n]``.
        running_cost: ``(x_next[B, n], u[B, m]) -> [B]``.
        terminal_cost: ``(states[B, H, n], controls[B, H, m]) -> [B]``.
        prepare: ``query -> x0`` (default: the query is the state).
        quality: ``(states, controls) -> [B]`` (default: the cost).

    Raises:
        ValueError: (at the first rollout) ``dynamics`` does not map ``[B, n]`` states to
            ``[B, n]`` (e.g. a whole-horizon function: give it as ``rollout=``).

    Examples:
        >>> model = StepwiseMPPIModel(lambda x, u: x + u, lambda x, u: (x ** 2).sum(-1))
        >>> x0 = model.prepare([1.0], 3, torch.device("cpu"), torch.float32)
        >>> u = -torch.ones(3, 1)
        >>> model.cost(x0, model.rollout(x0, u), u).item()  # 0^2 + (-1)^2 + (-2)^2
        5.0
    """

    def __init__(self, dynamics: Callable, running_cost: Callable,
                 terminal_cost: Callable | None = None, prepare: Callable | None = None,
                 quality: Callable | None = None) -> None:
        self.dynamics, self.running_cost, self.terminal_cost = dynamics, running_cost, terminal_cost
        self._prepare, self._quality = prepare, quality

    def prepare(self, query: Any, horizon: int, device: torch.device, dtype: torch.dtype) -> Any:
        return super().prepare(query if self._prepare is None else self._prepare(query),
                               horizon, device, dtype)

    def rollout(self, context: torch.Tensor, controls: torch.Tensor) -> torch.Tensor:
        lead, n = controls.shape[:-2], context.shape[-1]
        u_all = controls.reshape(-1, *controls.shape[-2:])
        x = context.expand(u_all.shape[0], n)
        hint = (f"the dynamics= of MPPISolver is pytorch_mppi's per-step x_next = f(x[K, n], "
                f"u[K, m]); give a whole-horizon f(x0[n], U[..., H, m]) -> X[..., H, n] as rollout=")
        try:
            x = self.dynamics(x, u_all[:, 0])
        except RuntimeError as err:
            raise ValueError(f"dynamics(x[B, {n}], u[B, {u_all.shape[-1]}]) failed ({err}); "
                             + hint) from err
        if tuple(x.shape) != (u_all.shape[0], n):
            raise ValueError(f"dynamics(x[{u_all.shape[0]}, {n}], u[{u_all.shape[0]}, "
                             f"{u_all.shape[-1]}]) returned shape {tuple(x.shape)}; " + hint)
        xs = [x]
        for t in range(1, u_all.shape[1]):
            x = self.dynamics(x, u_all[:, t])
            xs.append(x)
        return torch.stack(xs, -2).reshape(*lead, u_all.shape[1], n)

    def cost(self, context: torch.Tensor, states: torch.Tensor,
             controls: torch.Tensor) -> torch.Tensor:
        x = states.reshape(-1, *states.shape[-2:])
        u = controls.reshape(-1, *controls.shape[-2:])
        c = sum(self.running_cost(x[:, t], u[:, t]).reshape(-1) for t in range(x.shape[1]))
        if self.terminal_cost is not None:
            c = c + self.terminal_cost(x, u).reshape(-1)
        return c.reshape(states.shape[:-2])

    def quality(self, context: torch.Tensor, states: torch.Tensor,
                controls: torch.Tensor) -> torch.Tensor:
        if self._quality is None:
            return self.cost(context, states, controls)
        return self._quality(states, controls)
