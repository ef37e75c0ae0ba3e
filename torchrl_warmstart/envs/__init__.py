"""Generic TorchRL pieces around a problem's plant: the MPC transform, the DAgger gate, the
batched plant env (B plants, one TorchRL step) and the resumable transformed env of
fine-tuning.

The plants themselves live in their problem's package
(:mod:`torchrl_warmstart.problems.path_tracking.env`, ...).
"""
from __future__ import annotations

from torchrl_warmstart.envs.batched_plant import BatchedPlantEnv, PlantCore
from torchrl_warmstart.envs.dagger_gate import DAggerGate
from torchrl_warmstart.envs.mpc_transform import MPC_KEYS, REWARD_MODES, MPCTransform
from torchrl_warmstart.envs.resumable import ResumableEnv

__all__ = ["MPCTransform", "MPC_KEYS", "REWARD_MODES", "BatchedPlantEnv", "PlantCore",
           "DAggerGate", "ResumableEnv"]
