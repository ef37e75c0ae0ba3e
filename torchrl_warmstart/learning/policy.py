"""The learned warm-start policy: observation -> normalizer -> MLP -> bounded ``(H, 2)`` guess.

The policy is the actor of TorchRL's DDPG (a :class:`~tensordict.nn.TensorDictModule`
reading ``"observation"`` and writing ``"action"``), and is first trained by behavior
cloning of an expert MPC (:mod:`torchrl_warmstart.learning.bc`). Its output is squashed
by ``tanh`` and scaled by the per-control bounds, so every guess it emits lies inside
the control box ``[-action_high, action_high]``.

The observation normalizer is a submodule with buffers, so its statistics travel with
the ``state_dict`` (and therefore with every checkpoint).
"""
from __future__ import annotations

from typing import Sequence

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.mpc.warmstart import reads_previous, shift_solution

__all__ = ["ObservationNormalizer", "WarmStartMLP", "make_policy", "ExportedWarmStart",
           "ExportedResidualWarmStart", "exported_module", "DEFAULT_HIDDEN"]

log = get_logger(__name__)

#: hidden layer sizes of the default MLP
DEFAULT_HIDDEN: tuple[int, ...] = (256, 256)


class ObservationNormalizer(nn.Module):
    """Per-feature standardization ``clamp((x - mean) / std, -clip, clip)``.

    ``mean`` and ``std`` are buffers (saved in the ``state_dict``, not trained). Until
    :meth:`fit` is called the normalizer is the identity (mean 0, std 1), up to the clip.

    Args:
        dim: number of features.
        min_std: floor applied to the fitted standard deviation, so that a feature that
            is constant in the fitting data (e.g. the last steer at rest) does not
            divide by zero.
        clip: normalized values are clamped to ``[-clip, clip]``, which keeps the
            network's input finite even for huge or infinite observations (NaN stays NaN).

    Examples:
        >>> norm = ObservationNormalizer(3)
        >>> norm.fit(torch.tensor([[0., 1., 5.], [2., 3., 5.]]))
        ObservationNormalizer(dim=3, min_std=0.001, clip=10.0)
        >>> norm(torch.tensor([[1., 2., 5.]])).tolist()
        [[0.0, 0.0, 0.0]]
    """

    def __init__(self, dim: int, min_std: float = 1e-3, clip: float = 10.0) -> None:
        super().__init__()
        if dim < 1:
            raise ValueError(f"ObservationNormalizer needs dim >= 1, got {dim}")
        if min_std <= 0:
            raise ValueError(f"min_std must be > 0, got {min_std}")
        self.dim = int(dim)
        self.min_std = float(min_std)
        self.clip = float(clip)
        self.register_buffer("mean", torch.zeros(self.dim))
        self.register_buffer("std", torch.ones(self.dim))

    def extra_repr(self) -> str:
        return f"dim={self.dim}, min_std={self.min_std}, clip={self.clip}"

    @torch.no_grad()
    def fit(self, obs: torch.Tensor) -> "ObservationNormalizer":
        """Sets ``mean``/``std`` from ``obs`` (``(..., dim)``; all leading dims are samples).

        Non-finite rows are ignored. Returns ``self``.

        Raises:
            ValueError: if ``obs`` has the wrong last dimension or no finite row.
        """
        obs = torch.as_tensor(obs)
        if obs.shape[-1] != self.dim:
            raise ValueError(f"ObservationNormalizer.fit: expected (..., {self.dim}) observations, "
                             f"got shape {tuple(obs.shape)}")
        x = obs.reshape(-1, self.dim).to(torch.float64)
        x = x[torch.isfinite(x).all(dim=-1)]
        if x.shape[0] == 0:
            raise ValueError("ObservationNormalizer.fit: no finite observation to fit on")
        mean = x.mean(dim=0)
        std = x.std(dim=0, unbiased=False) if x.shape[0] > 1 else torch.zeros_like(mean)
        self.mean.copy_(mean.to(self.mean))
        self.std.copy_(std.clamp_min(self.min_std).to(self.std))
        return self

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        z = (obs - self.mean) / self.std
        return z.clamp(-self.clip, self.clip)


class WarmStartMLP(nn.Module):
    """Observation -> normalizer -> MLP (ReLU) -> ``tanh`` x bounds, reshaped to ``(..., H, 2)``.

    With ``residual=True`` the policy also sees the previous MPC solution (the MPC
    transform's ``("mpc", "solution")``, zeros at an episode's start), shifted by one step
    as the ``previous`` warm start shifts it, and outputs a correction to it:
    ``clip(prev + 2 tanh(mlp([x, prev / bounds])) * bounds, -bounds, bounds)``. Its last
    layer starts at zero, so an untrained residual policy *is* the shifted previous plan.

    Args:
        obs_dim: length of the observation vector.
        horizon: ``H``, the number of control steps of the guess.
        action_high: per-control bound ``(control_dim,)`` (the plant's action bounds); the
            guess is ``tanh(mlp(x)) * action_high``.
        hidden: hidden layer sizes.
        residual: see above (``forward(obs, previous)``).

    Examples:
        >>> net = WarmStartMLP(25, 25, torch.tensor([1.2, 5.0]), hidden=(32, 32))
        >>> out = net(torch.randn(7, 25) * 1e6)
        >>> out.shape, bool((out.abs() <= torch.tensor([1.2, 5.0])).all())
        (torch.Size([7, 25, 2]), True)
    """

    def __init__(self, obs_dim: int, horizon: int, action_high: torch.Tensor | Sequence[float],
                 hidden: Sequence[int] = DEFAULT_HIDDEN, residual: bool = False) -> None:
        super().__init__()
        high = torch.as_tensor(action_high, dtype=torch.float32).reshape(-1).clone()
        if high.numel() < 1 or not bool(torch.isfinite(high).all()) or bool((high <= 0).any()):
            raise ValueError(f"action_high must be finite and > 0, got {high.tolist()}")
        if obs_dim < 1 or horizon < 1:
            raise ValueError(f"obs_dim and horizon must be >= 1, got {obs_dim}, {horizon}")
        hidden = tuple(int(h) for h in hidden)
        if any(h < 1 for h in hidden):
            raise ValueError(f"hidden sizes must be >= 1, got {hidden}")
        self.obs_dim = int(obs_dim)
        self.horizon = int(horizon)
        self.control_dim = int(high.numel())
        self.hidden = hidden
        self.residual = bool(residual)
        self.normalizer = ObservationNormalizer(self.obs_dim)
        layers: list[nn.Module] = []
        d = self.obs_dim + (self.horizon * self.control_dim if self.residual else 0)
        for h in hidden:
            layers += [nn.Linear(d, h), nn.ReLU()]
            d = h
        layers.append(nn.Linear(d, self.horizon * self.control_dim))
        if self.residual:  # an untrained residual policy is the shifted previous plan
            nn.init.zeros_(layers[-1].weight)
            nn.init.zeros_(layers[-1].bias)
        self.mlp = nn.Sequential(*layers)
        self.register_buffer("action_high", high)

    def architecture(self) -> dict:
        """The constructor arguments, as plain Python values (stored in checkpoints)."""
        arch = {"obs_dim": self.obs_dim, "horizon": self.horizon,
                "action_high": [float(v) for v in self.action_high.tolist()],
                "hidden": list(self.hidden)}
        if self.residual:
            arch["residual"] = True
        return arch

    def forward(self, obs: torch.Tensor, previous: torch.Tensor | None = None) -> torch.Tensor:
        x = self.normalizer(obs)
        if not self.residual:
            y = torch.tanh(self.mlp(x))
            y = y.reshape(*y.shape[:-1], self.horizon, self.control_dim)
            return y * self.action_high
        if previous is None:
            raise ValueError("a residual WarmStartMLP needs the previous solution "
                             "(forward(obs, previous), previous = ('mpc', 'solution'))")
        prev = shift_solution(previous).to(x.dtype)
        prev = torch.maximum(torch.minimum(prev, self.action_high), -self.action_high)
        feat = torch.cat([x, (prev / self.action_high).flatten(-2)], dim=-1)
        y = torch.tanh(self.mlp(feat)).reshape(*prev.shape)
        out = prev + 2.0 * y * self.action_high
        return torch.maximum(torch.minimum(out, self.action_high), -self.action_high)


def make_policy(obs_dim: int, horizon: int, action_high: torch.Tensor | Sequence[float],
                hidden: Sequence[int] = DEFAULT_HIDDEN, residual: bool = False) -> TensorDictModule:
    """The warm-start policy as a TensorDict module (``"observation"`` -> ``"action"``;
    with ``residual``, ``["observation", ("mpc", "solution")]`` -> ``"action"``).

    This is the actor used for behavior cloning and for TorchRL's DDPG; the MLP is
    ``policy.module`` (a :class:`WarmStartMLP`).

    Args:
        obs_dim: observation length (``env.observation_spec["observation"].shape[-1]``).
        horizon: ``H`` (``env.action_spec.shape[-2]``).
        action_high: ``(2,)`` control bounds (``env.action_spec.space.high[0]``).
        hidden: hidden layer sizes.

    Examples:
        >>> from tensordict import TensorDict
        >>> policy = make_policy(25, 25, torch.tensor([1.2, 5.0]), hidden=(64, 64))
        >>> policy(TensorDict({"observation": torch.zeros(3, 25)}, [3]))["action"].shape
        torch.Size([3, 25, 2])
    """
    high = torch.as_tensor(action_high, dtype=torch.float32)
    if high.dim() > 1:  # a full (H, 2) bound (e.g. env.action_spec.space.high) was passed
        if not bool((high == high.reshape(-1, high.shape[-1])[0]).all()):
            raise ValueError("action_high must be the same for every horizon step; pass a (2,) "
                             "tensor")
        high = high.reshape(-1, high.shape[-1])[0]
    net = WarmStartMLP(obs_dim, horizon, high, hidden, residual=residual)
    in_keys = ["observation", ("mpc", "solution")] if residual else ["observation"]
    return TensorDictModule(net, in_keys=in_keys, out_keys=["action"])


class ExportedWarmStart(nn.Module):
    """A :class:`WarmStartMLP` as one tensor function ``(B, obs_dim) -> (B, H, 2)``.

    Same arithmetic as the policy (normalizer, MLP, ``tanh``, bounds), on a frozen copy of
    its weights, with no TensorDict and no Python-side shape logic, so it scripts, traces
    and exports (what :mod:`torchrl_warmstart.export` writes as ONNX / TorchScript). A
    residual policy is :class:`ExportedResidualWarmStart` (two inputs); :func:`exported_module`
    picks the one that fits.

    Args:
        policy: the policy from ``make_policy`` / ``load_policy`` (or its ``WarmStartMLP``).

    Examples:
        >>> net = ExportedWarmStart(make_policy(24, 25, torch.tensor([0.6, 5.0]), hidden=(8,)))
        >>> net(torch.zeros(3, 24)).shape
        torch.Size([3, 25, 2])
    """

    residual = False

    def __init__(self, policy: TensorDictModule | WarmStartMLP) -> None:
        super().__init__()
        net = getattr(policy, "module", policy)
        if not isinstance(net, WarmStartMLP):
            raise TypeError(f"export needs a policy from make_policy()/load_policy() (a "
                            f"WarmStartMLP), got {type(net).__name__}")
        if net.residual != self.residual:
            raise TypeError("a residual policy (policy.residual=true) reads the previous solution "
                            "too: export it with ExportedResidualWarmStart (exported_module picks "
                            "it)" if net.residual else "ExportedResidualWarmStart needs a residual "
                            "policy (policy.residual=true); use ExportedWarmStart")
        import copy

        self.obs_dim, self.horizon, self.control_dim = net.obs_dim, net.horizon, net.control_dim
        self.clip = float(net.normalizer.clip)
        self.register_buffer("mean", net.normalizer.mean.detach().clone().float())
        self.register_buffer("std", net.normalizer.std.detach().clone().float())
        self.register_buffer("action_high", net.action_high.detach().clone().float())
        self.mlp = copy.deepcopy(net.mlp).float().eval()
        for p in self.parameters():
            p.requires_grad_(False)
        self.eval()

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        x = ((observation - self.mean) / self.std).clamp(-self.clip, self.clip)
        y = torch.tanh(self.mlp(x)).reshape(-1, self.horizon, self.control_dim)
        return y * self.action_high


class ExportedResidualWarmStart(ExportedWarmStart):
    """A residual :class:`WarmStartMLP` as one tensor function
    ``(observation (B, obs_dim), previous_solution (B, H, 2)) -> (B, H, 2)``.

    ``previous_solution`` is the MPC's last solution in physical units, as the solver
    returned it (zeros at an episode's start); the function shifts it by one step, as the
    ``previous`` warm start does, and adds the policy's bounded correction (the arithmetic of
    :meth:`WarmStartMLP.forward`).

    Examples:
        >>> policy = make_policy(24, 25, torch.tensor([0.6, 5.0]), hidden=(8,), residual=True)
        >>> net = ExportedResidualWarmStart(policy)
        >>> prev = torch.rand(3, 25, 2) - 0.5
        >>> bool((net(torch.zeros(3, 24), prev)[:, :-1] == prev[:, 1:]).all())  # untrained
        True
    """

    residual = True

    def forward(self, observation: torch.Tensor, previous_solution: torch.Tensor
                ) -> torch.Tensor:
        x = ((observation - self.mean) / self.std).clamp(-self.clip, self.clip)
        prev = shift_solution(previous_solution)
        prev = torch.maximum(torch.minimum(prev, self.action_high), -self.action_high)
        feat = torch.cat([x, (prev / self.action_high).reshape(-1, self.horizon * self.control_dim)],
                         dim=1)
        y = torch.tanh(self.mlp(feat)).reshape(-1, self.horizon, self.control_dim)
        out = prev + 2.0 * y * self.action_high
        return torch.maximum(torch.minimum(out, self.action_high), -self.action_high)


def exported_module(policy: TensorDictModule | WarmStartMLP) -> ExportedWarmStart:
    """The export face of ``policy``: :class:`ExportedResidualWarmStart` for a residual
    policy, else :class:`ExportedWarmStart`.

    Examples:
        >>> type(exported_module(make_policy(24, 25, [0.6, 5.0], hidden=(8,)))).__name__
        'ExportedWarmStart'
    """
    net = getattr(policy, "module", policy)
    if isinstance(net, WarmStartMLP) and net.residual:
        return ExportedResidualWarmStart(policy)
    return ExportedWarmStart(policy)
