"""Classical warm starts as TorchRL policies: all zeros, and the previous solution shifted.

Every warm start, the learned one included, is a TensorDict module that writes an
initial guess ``(..., H, 2)`` under ``"action"``, which the
:class:`~torchrl_warmstart.envs.mpc_transform.MPCTransform` consumes.
"""
from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey

__all__ = ["ZerosWarmStart", "PreviousSolutionWarmStart", "shift_solution"]


def shift_solution(solution: torch.Tensor) -> torch.Tensor:
    """Drops the first step of ``solution[..., H, 2]`` and repeats the last one.

    Examples:
        >>> shift_solution(torch.arange(6.).view(3, 2)).tolist()
        [[2.0, 3.0], [4.0, 5.0], [4.0, 5.0]]
    """
    return torch.cat([solution[..., 1:, :], solution[..., -1:, :]], dim=-2)


class ZerosWarmStart(TensorDictModuleBase):
    """Initial guess of all zeros (the paper's "all zeros" baseline).

    Args:
        horizon: ``H``.
        control_dim: controls per step ``m``.
        out_key: where the guess is written.

    Examples:
        >>> from tensordict import TensorDict
        >>> ZerosWarmStart(25)(TensorDict({}, []))["action"].shape
        torch.Size([25, 2])
    """

    def __init__(self, horizon: int = 25, control_dim: int = 2, out_key: NestedKey = "action"):
        super().__init__()
        self.horizon = horizon
        self.control_dim = control_dim
        self.in_keys = []
        self.out_keys = [out_key]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        guess = torch.zeros(*tensordict.batch_size, self.horizon, self.control_dim,
                            device=tensordict.device)
        tensordict.set(self.out_keys[0], guess)
        return tensordict

    @staticmethod
    def controller_warm_start() -> str:
        """This warm start as a :class:`~torchrl_warmstart.mpc.controller.WarmStartedMPC` one."""
        return "zeros"


class PreviousSolutionWarmStart(TensorDictModuleBase):
    """Initial guess = the previous MPC solution shifted by one step, last step repeated.

    On the first step of an episode the stored solution is all zeros, so this reduces
    to :class:`ZerosWarmStart` there.

    Args:
        in_key: the previous solution written by the MPC transform.
        out_key: where the guess is written.

    Examples:
        >>> from tensordict import TensorDict
        >>> td = TensorDict({("mpc", "solution"): torch.ones(25, 2)}, [])
        >>> PreviousSolutionWarmStart()(td)["action"].sum().item()
        50.0
    """

    def __init__(self, in_key: NestedKey = ("mpc", "solution"), out_key: NestedKey = "action"):
        super().__init__()
        self.in_keys = [in_key]
        self.out_keys = [out_key]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        tensordict.set(self.out_keys[0], shift_solution(tensordict.get(self.in_keys[0])))
        return tensordict

    @staticmethod
    def controller_warm_start() -> str:
        """This warm start as a :class:`~torchrl_warmstart.mpc.controller.WarmStartedMPC` one."""
        return "previous"
