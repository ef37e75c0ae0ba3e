"""A numpy copy of a trained warm-start MLP for single-state inference in the MPC loop.

Reported solve time includes the policy's inference time. Through a ``TensorDictModule``
on CPU, one forward of the 25 -> 256 -> 256 -> 50 MLP costs ~0.3 ms (framework overhead,
not arithmetic), about as much as the solver evaluations a good guess saves. This module
runs the same network as three numpy matmuls on a float32 copy of the weights (tens of
microseconds), with the same inputs and outputs as the torch policy.
"""
from __future__ import annotations

import numba
import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from torch import nn

from torchrl_warmstart.learning.policy import WarmStartMLP
from torchrl_warmstart.mpc.warmstart import reads_previous, shift_plan

__all__ = ["NumpyWarmStart"]


@numba.njit(cache=True)
def _normalize(obs, mean, inv_std, clip, out):
    """``clip((obs - mean) * inv_std, -clip, clip)`` in float32 (numpy's order of operations;
    NaN passes through as in ``np.clip``)."""
    lo = -clip
    for i in range(out.shape[0]):
        v = (obs[i] - mean[i]) * inv_std[i]
        if v < lo:
            v = lo
        elif v > clip:
            v = clip
        out[i] = v


@numba.njit(cache=True)
def _bias_relu(y, b, relu):
    """``y += b`` and, with ``relu``, ``np.maximum(y, 0)`` in place (float32)."""
    for i in range(y.shape[0]):
        v = y[i] + b[i]
        if relu and v < 0:
            v = 0.0
        y[i] = v


class _ResidualGuess:
    """``guess(obs, previous)`` of a residual :class:`NumpyWarmStart` (``previous``: the
    last solution, unshifted, as the TorchRL env keeps it)."""

    needs_previous = True

    def __init__(self, policy: "NumpyWarmStart") -> None:
        self.policy = policy

    def __call__(self, obs: np.ndarray, previous: np.ndarray) -> np.ndarray:
        return self.policy.forward_numpy(obs, previous)


class NumpyWarmStart(TensorDictModuleBase):
    """Inference-only numpy twin of a :class:`WarmStartMLP` policy (``"observation"`` -> ``"action"``).

    Args:
        policy: the trained policy (the module from ``make_policy`` / ``load_policy``, or its
            :class:`WarmStartMLP`). Its weights are copied: later training does not show here.

    Examples:
        >>> from tensordict import TensorDict
        >>> from torchrl_warmstart.learning.policy import make_policy
        >>> pol = make_policy(25, 25, torch.tensor([1.2, 5.0]), hidden=(32, 32))
        >>> fast = NumpyWarmStart(pol)
        >>> td = TensorDict({"observation": torch.randn(25)}, [])
        >>> torch.allclose(fast(td.clone())["action"], pol(td.clone())["action"], atol=1e-5)
        True
    """

    def __init__(self, policy: TensorDictModule | WarmStartMLP) -> None:
        super().__init__()
        net = policy.module if isinstance(policy, TensorDictModule) else policy
        if not isinstance(net, WarmStartMLP):
            raise TypeError(f"NumpyWarmStart needs a WarmStartMLP policy, got {type(net).__name__}")
        self.in_keys = ["observation"]
        self.out_keys = ["action"]
        f32 = np.float32
        self._mean = net.normalizer.mean.detach().cpu().numpy().astype(f32)
        self._inv_std = (1.0 / net.normalizer.std.detach().cpu().numpy()).astype(f32)
        self._clip = f32(net.normalizer.clip)
        linears = [m for m in net.mlp if isinstance(m, nn.Linear)]
        acts = [m for m in net.mlp if not isinstance(m, nn.Linear)]
        if any(not isinstance(a, nn.ReLU) for a in acts) or len(acts) != len(linears) - 1:
            raise TypeError("NumpyWarmStart supports Linear/ReLU stacks only")
        self._layers = [(m.weight.detach().cpu().numpy().T.astype(f32).copy(),
                         m.bias.detach().cpu().numpy().astype(f32).copy()) for m in linears]
        self._high = np.tile(net.action_high.detach().cpu().numpy().astype(f32), net.horizon)
        self._shape = (net.horizon, net.control_dim)
        self._bufs = [np.empty(w.shape[1], dtype=f32) for w, _ in self._layers]
        self._x0 = np.empty(self._mean.shape[0], dtype=f32)
        self.residual = reads_previous(net)
        if self.residual:
            self.in_keys = ["observation", ("mpc", "solution")]

    def forward_numpy(self, obs: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
        """``(..., obs_dim)`` float32 (and, residual, the previous ``(..., H, 2)`` solution)
        -> ``(..., H, 2)`` guesses."""
        x = np.clip((obs - self._mean) * self._inv_std, -self._clip, self._clip)
        if self.residual:
            if previous is None:
                raise ValueError("a residual policy corrects the previous plan: pass "
                                 "previous= (the last solution, (..., H, 2); zeros at the start "
                                 "of an episode), or use it through WarmStartedMPC, which keeps it")
            prev = shift_plan(previous)
            prev = np.clip(prev.reshape(*prev.shape[:-2], -1).astype(np.float32), -self._high,
                           self._high)
            x = np.concatenate([x, prev / self._high], axis=-1)
        last = len(self._layers) - 1
        for i, (w, b) in enumerate(self._layers):
            x = x @ w + b
            if i < last:
                np.maximum(x, 0.0, out=x)
        if self.residual:
            y = np.clip(prev + 2.0 * np.tanh(x) * self._high, -self._high, self._high)
        else:
            y = np.tanh(x) * self._high
        return y.reshape(*x.shape[:-1], *self._shape)

    def guess(self, obs: np.ndarray) -> np.ndarray:
        """One observation ``(obs_dim,)`` -> ``(H, 2)``: :meth:`forward_numpy`'s values
        (the same float32 operations, bit for bit) with the matrix products as numpy's and
        the element-wise steps fused into compiled calls on buffers allocated once."""
        x = self._x0
        _normalize(obs, self._mean, self._inv_std, self._clip, x)
        last = len(self._layers) - 1
        for i, (w, b) in enumerate(self._layers):
            y = self._bufs[i]
            np.matmul(x, w, out=y)
            _bias_relu(y, b, i < last)
            x = y
        out = np.tanh(x)
        np.multiply(out, self._high, out=out)
        return out.reshape(self._shape)

    def controller_warm_start(self):
        """This policy as a :class:`~torchrl_warmstart.mpc.controller.WarmStartedMPC` warm
        start: :meth:`guess`, or (residual) a function of the observation and the previous
        solution (``needs_previous``)."""
        if not self.residual:
            return self.guess
        return _ResidualGuess(self)

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in ("_bufs", "_x0")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bufs = [np.empty(w.shape[1], dtype=np.float32) for w, _ in self._layers]
        self._x0 = np.empty(self._mean.shape[0], dtype=np.float32)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        o = tensordict.get("observation").detach()
        obs = (o.numpy() if o.device.type == "cpu" else o.cpu().numpy()).astype(np.float32, copy=False)
        if self.residual:
            prev = tensordict.get(("mpc", "solution")).detach().cpu().numpy()
            guess = torch.from_numpy(self.forward_numpy(obs, prev))
        else:
            guess = torch.from_numpy(self.guess(obs) if obs.ndim == 1 else self.forward_numpy(obs))
        tensordict.set("action", guess.to(tensordict.device) if tensordict.device else guess)
        return tensordict
