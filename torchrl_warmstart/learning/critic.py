"""The DDPG critic Q(s, U) on the observation and the flattened initial guess."""
from __future__ import annotations

from typing import Sequence

import torch
from torch import nn
from torchrl.modules import MLP, ValueOperator

__all__ = ["GuessCritic", "make_critic"]


class GuessCritic(nn.Module):
    """``Q(observation, guess)``: an MLP on ``[normalize(obs), guess.flatten() / bounds]``.

    The observation normalizer is a copy of the actor's (fitted on the expert data), so
    that both networks see inputs of unit scale from the first update.

    Args:
        obs_dim: observation length.
        horizon: ``H``.
        action_high: ``(2,)`` control bounds used to scale the guess.
        hidden: hidden layer sizes.
        obs_mean: observation mean (defaults to zeros).
        obs_std: observation std (defaults to ones).

    Examples:
        >>> q = GuessCritic(25, 25, torch.tensor([1.2, 5.0]))
        >>> q(torch.zeros(8, 25), torch.zeros(8, 25, 2)).shape
        torch.Size([8, 1])
    """

    def __init__(self, obs_dim: int, horizon: int, action_high: torch.Tensor,
                 hidden: Sequence[int] = (256, 256), obs_mean: torch.Tensor | None = None,
                 obs_std: torch.Tensor | None = None) -> None:
        super().__init__()
        self.register_buffer("obs_mean", torch.zeros(obs_dim) if obs_mean is None
                             else obs_mean.detach().clone().float())
        self.register_buffer("obs_std", torch.ones(obs_dim) if obs_std is None
                             else obs_std.detach().clone().float().clamp_min(1e-6))
        self.register_buffer("action_high", torch.as_tensor(action_high, dtype=torch.float32))
        self.net = MLP(in_features=obs_dim + horizon * self.action_high.numel(), out_features=1,
                       num_cells=list(hidden), activation_class=nn.ReLU)

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        obs = (observation - self.obs_mean) / self.obs_std
        u = (action / self.action_high).flatten(-2)
        return self.net(torch.cat([obs, u], -1))


def make_critic(obs_dim: int, horizon: int, action_high: torch.Tensor,
                hidden: Sequence[int] = (256, 256), obs_mean: torch.Tensor | None = None,
                obs_std: torch.Tensor | None = None) -> ValueOperator:
    """The critic as a TorchRL :class:`~torchrl.modules.ValueOperator` (writes ``state_action_value``)."""
    return ValueOperator(GuessCritic(obs_dim, horizon, action_high, hidden, obs_mean, obs_std),
                         in_keys=["observation", "action"])
