"""The pendulum swing-up as an MPPI model: parameters, query, batched rollout, cost, quality.

The pendulum (angle ``theta`` from hanging down, so the upright is ``theta = pi``)::

    theta'' = -g / l sin(theta) - b theta' + u / (m l^2),    |u| <= torque_max

is stepped with semi-implicit Euler at the control period ``dt`` (the plant,
:class:`~torchrl_warmstart.problems.pendulum.env.PendulumEnv`, uses the same step plus
noise). :class:`PendulumMPPIModel` is what the generic
:class:`~torchrl_warmstart.mpc.mppi.MPPISolver` solves: a :class:`PendulumQuery` (state
and the scene's :class:`PendulumParams`) is prepared into a context, ``K`` torque
sequences are rolled out at once, and each is scored by the running cost
``angle e^2 + velocity theta'^2 + torque u^2`` summed over the horizon (``e`` the
signed angle error to the upright). The plan quality is the plan's mean ``|e|`` (rad).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch

from torchrl_warmstart.mpc.mppi import MPPIModel
from torchrl_warmstart.mpc.solver import SolverDivergedError

__all__ = ["PendulumParams", "PendulumQuery", "PendulumCostWeights", "PendulumContext",
           "PendulumMPPIModel", "upright_error", "pendulum_step"]


@dataclass(frozen=True)
class PendulumParams:
    """One pendulum variant (a scene): a point mass on a massless rod with viscous damping.

    Attributes:
        name: the scene name (``default``, ``heavy``, ``long``, ...).
        mass: kg.
        length: m.
        damping: ``b`` in 1/s (``theta''`` gets ``-b theta'``).
        gravity: m/s^2.
        dt: control period and integration step (s).

    Examples:
        >>> PendulumParams("default").natural_frequency
        3.132091952673165
    """

    name: str = "default"
    mass: float = 1.0
    length: float = 1.0
    damping: float = 0.1
    gravity: float = 9.81
    dt: float = 0.05

    def __post_init__(self) -> None:
        for k in ("mass", "length", "gravity", "dt"):
            if not float(getattr(self, k)) > 0:
                raise ValueError(f"pendulum {self.name!r}: {k}={getattr(self, k)} must be > 0")
        if not float(self.damping) >= 0:
            raise ValueError(f"pendulum {self.name!r}: damping={self.damping} must be >= 0")

    @property
    def natural_frequency(self) -> float:
        """``sqrt(g / l)`` (rad/s)."""
        return math.sqrt(self.gravity / self.length)

    @property
    def inv_inertia(self) -> float:
        """``1 / (m l^2)``: the angular acceleration per unit torque."""
        return 1.0 / (self.mass * self.length ** 2)


class PendulumQuery(NamedTuple):
    """What the MPC solves at one step: the measured state and the scene's parameters.

    Attributes:
        state: ``(theta, theta_dot)`` float64.
        params: the pendulum's :class:`PendulumParams`.
    """

    state: np.ndarray
    params: PendulumParams


@dataclass(frozen=True)
class PendulumCostWeights:
    """Weights of the running cost ``angle e^2 + velocity theta'^2 + torque u^2`` per step.

    Examples:
        >>> PendulumCostWeights().torque
        0.001
    """

    angle: float = 1.0
    velocity: float = 0.1
    torque: float = 0.001


def upright_error(theta: torch.Tensor | np.ndarray | float):
    """Signed angle error to the upright, in ``[-pi, pi)`` (``theta = pi`` is upright).

    Examples:
        >>> round(float(upright_error(math.pi + 0.2)), 6), round(float(upright_error(0.0)), 6)
        (0.2, -3.141593)
    """
    if torch.is_tensor(theta):
        return torch.remainder(theta, 2.0 * math.pi) - math.pi
    return np.remainder(theta, 2.0 * math.pi) - math.pi


def pendulum_step(state: np.ndarray, u: float, p: PendulumParams) -> np.ndarray:
    """One semi-implicit Euler step of ``(theta, theta_dot)`` under torque ``u`` (no noise).

    Examples:
        >>> pendulum_step(np.zeros(2), 1.0, PendulumParams()).round(4).tolist()
        [0.0025, 0.05]
    """
    theta, omega = float(state[0]), float(state[1])
    omega = omega + p.dt * (-p.natural_frequency ** 2 * math.sin(theta) - p.damping * omega
                            + p.inv_inertia * float(u))
    return np.array([theta + p.dt * omega, omega])


class PendulumContext(NamedTuple):
    """A prepared solve: the initial state tensor and the scene's parameters."""

    state: torch.Tensor
    params: PendulumParams


class PendulumMPPIModel(MPPIModel):
    """Pendulum swing-up for :class:`~torchrl_warmstart.mpc.mppi.MPPISolver`.

    The rollout steps the ``K`` samples together (one vectorized update of ``[K]`` tensors
    per horizon step into a preallocated ``[K, H, 2]``): the swing is a nonlinear
    recursion, so unlike the bicycle it has no closed form as cumulative sums.

    Args:
        weights: the running cost's weights.

    Examples:
        >>> from torchrl_warmstart.mpc.mppi import MPPISolver
        >>> solver = MPPISolver(PendulumMPPIModel(), horizon=25, u_max=[4.0],
        ...                     noise_sigma=[2.0], num_samples=64, seed=0)
        >>> q = PendulumQuery(np.array([math.pi - 0.3, 0.0]), PendulumParams())
        >>> res = solver.solve(q, np.zeros((25, 1)))
        >>> res.solution.shape, res.quality < solver.evaluate_plan(q, np.zeros((25, 1)))[1]
        ((25, 1), True)
    """

    def __init__(self, weights: PendulumCostWeights | dict = PendulumCostWeights()) -> None:
        self.weights = PendulumCostWeights(**weights) if isinstance(weights, dict) else weights

    def prepare(self, query: PendulumQuery, horizon: int, device: torch.device,
                dtype: torch.dtype) -> PendulumContext:
        """The state tensor and parameters of a solve from ``query``.

        Raises:
            SolverDivergedError: if the state is not finite.
        """
        state = np.asarray(query.state, dtype=np.float64)
        if not np.all(np.isfinite(state)):
            raise SolverDivergedError(f"the pendulum state {state.tolist()} is non-finite; every "
                                      "plan from it would have a non-finite cost")
        return PendulumContext(torch.as_tensor(state, device=device, dtype=dtype), query.params)

    def rollout(self, context: PendulumContext, controls: torch.Tensor) -> torch.Tensor:
        p = context.params
        dt, a, b, c = p.dt, p.natural_frequency ** 2, p.damping, p.inv_inertia
        u = controls[..., 0]
        states = controls.new_empty(*u.shape, 2)
        theta = context.state[0].expand(u.shape[:-1])
        omega = context.state[1].expand(u.shape[:-1])
        for k in range(u.shape[-1]):
            omega = omega + dt * (c * u[..., k] - a * torch.sin(theta) - b * omega)
            theta = theta + dt * omega
            states[..., k, 0] = theta
            states[..., k, 1] = omega
        return states

    def cost(self, context: PendulumContext, states: torch.Tensor,
             controls: torch.Tensor) -> torch.Tensor:
        return self.assess(context, states, controls)[0]

    def quality(self, context: PendulumContext, states: torch.Tensor,
                controls: torch.Tensor) -> torch.Tensor:
        return upright_error(states[..., 0]).abs().mean(-1)

    def assess(self, context: PendulumContext, states: torch.Tensor, controls: torch.Tensor
               ) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """Cost, quality (mean ``|e|``, rad) and the weighted cost terms, in one pass."""
        w = self.weights
        e = upright_error(states[..., 0])
        terms = {"angle": w.angle * (e * e).sum(-1),
                 "velocity": w.velocity * (states[..., 1] ** 2).sum(-1),
                 "torque": w.torque * (controls[..., 0] ** 2).sum(-1)}
        cost = terms["angle"] + terms["velocity"] + terms["torque"]
        return cost, e.abs().mean(-1), terms
