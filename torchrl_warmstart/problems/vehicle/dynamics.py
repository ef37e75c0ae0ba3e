"""The kinematic bicycle of the paper, in numpy/numba (solver hot loop) and torch (batched).

State ``(x, y, yaw, v)``, control ``(steer, throttle)`` where throttle is the
longitudinal acceleration. One Euler step of length ``dt``::

    x'   = x + v cos(yaw) dt
    y'   = y + v sin(yaw) dt
    yaw' = yaw + v / L tan(steer) dt
    v'   = clip(v + throttle dt, v_min, v_max)

The simulated plant adds independent Gaussian noise (``noise_std``) to each of the
four updates; the MPC's internal model is noise-free.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import torch

__all__ = [
    "BicycleParams",
    "bicycle_step_np",
    "bicycle_rollout_np",
    "bicycle_step_torch",
    "bicycle_rollout_torch",
    "wrap_angle",
]


@dataclass(frozen=True)
class BicycleParams:
    """Parameters of the kinematic bicycle (defaults: the paper's values).

    Examples:
        >>> p = BicycleParams()
        >>> p.wheelbase, p.dt, p.v_max
        (2.89, 0.02, 10.0)
    """

    wheelbase: float = 2.89
    dt: float = 0.02
    v_max: float = 10.0
    v_min: float = 0.0
    noise_std: float = 0.01

    def as_array(self) -> np.ndarray:
        """``[wheelbase, dt, v_min, v_max]`` as float64 (the layout the kernels take)."""
        return np.array([self.wheelbase, self.dt, self.v_min, self.v_max], dtype=np.float64)


@numba.njit(cache=True, fastmath=False)
def wrap_angle(a: float) -> float:
    """Wraps an angle to ``[-pi, pi)``."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=True)
def _step_inplace(s: np.ndarray, steer: float, thr: float, wheelbase: float, dt: float,
                  v_min: float, v_max: float) -> None:
    x, y, yaw, v = s[0], s[1], s[2], s[3]
    s[0] = x + v * math.cos(yaw) * dt
    s[1] = y + v * math.sin(yaw) * dt
    s[2] = yaw + v / wheelbase * math.tan(steer) * dt
    vn = v + thr * dt
    s[3] = min(max(vn, v_min), v_max)


def bicycle_step_np(
    state: np.ndarray,
    control: np.ndarray,
    params: BicycleParams = BicycleParams(),
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """One step of the bicycle (float64); adds plant noise when ``rng`` is given.

    Args:
        state: ``(4,)`` array ``(x, y, yaw, v)``.
        control: ``(2,)`` array ``(steer, throttle)``.
        params: vehicle parameters.
        rng: if given, Gaussian noise with ``params.noise_std`` is added to each update.

    Examples:
        >>> s = bicycle_step_np(np.array([0., 0., 0., 10.]), np.array([0., 0.]))
        >>> float(s[0])
        0.2
    """
    s = np.array(state, dtype=np.float64, copy=True)
    _step_inplace(s, float(control[0]), float(control[1]), params.wheelbase, params.dt,
                  params.v_min, params.v_max)
    if rng is not None and params.noise_std > 0:
        s += rng.normal(0.0, params.noise_std, size=4)
        s[3] = min(max(s[3], params.v_min), params.v_max)
    return s


@numba.njit(cache=True)
def _rollout(state: np.ndarray, controls: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    s = state.copy()
    for k in range(controls.shape[0]):
        _step_inplace(s, controls[k, 0], controls[k, 1], p[0], p[1], p[2], p[3])
        out[k, :] = s


def bicycle_rollout_np(
    state: np.ndarray, controls: np.ndarray, params: BicycleParams = BicycleParams()
) -> np.ndarray:
    """Noise-free rollout; returns the ``(H, 4)`` states after each control.

    Examples:
        >>> traj = bicycle_rollout_np(np.zeros(4), np.tile([0.0, 1.0], (25, 1)))
        >>> traj.shape
        (25, 4)
    """
    controls = np.ascontiguousarray(controls, dtype=np.float64)
    out = np.empty((controls.shape[0], 4), dtype=np.float64)
    _rollout(np.asarray(state, dtype=np.float64), controls, params.as_array(), out)
    return out


def bicycle_step_torch(
    state: torch.Tensor,
    control: torch.Tensor,
    params: BicycleParams = BicycleParams(),
    generator: torch.Generator | None = None,
    noise: bool = False,
) -> torch.Tensor:
    """Batched torch step: ``state[..., 4]``, ``control[..., 2]`` -> ``state[..., 4]``.

    Examples:
        >>> s = bicycle_step_torch(torch.tensor([[0., 0., 0., 10.]]), torch.zeros(1, 2))
        >>> round(float(s[0, 0]), 6)
        0.2
    """
    x, y, yaw, v = state.unbind(-1)
    steer, thr = control.unbind(-1)
    dt = params.dt
    out = torch.stack(
        (
            x + v * torch.cos(yaw) * dt,
            y + v * torch.sin(yaw) * dt,
            yaw + v / params.wheelbase * torch.tan(steer) * dt,
            (v + thr * dt).clamp(params.v_min, params.v_max),
        ),
        -1,
    )
    if noise and params.noise_std > 0:
        eps = torch.randn(out.shape, generator=generator, dtype=out.dtype, device=out.device)
        out = out + params.noise_std * eps
        out[..., 3] = out[..., 3].clamp(params.v_min, params.v_max)
    return out


def bicycle_rollout_torch(
    state: torch.Tensor, controls: torch.Tensor, params: BicycleParams = BicycleParams()
) -> torch.Tensor:
    """Batched noise-free rollout: ``state[..., 4]``, ``controls[..., H, 2]`` -> ``[..., H, 4]``.

    Examples:
        >>> traj = bicycle_rollout_torch(torch.zeros(8, 4), torch.zeros(8, 25, 2))
        >>> traj.shape
        torch.Size([8, 25, 4])
    """
    states = []
    s = state.expand(*controls.shape[:-2], 4)
    for k in range(controls.shape[-2]):
        s = bicycle_step_torch(s, controls[..., k, :], params)
        states.append(s)
    return torch.stack(states, -2)
