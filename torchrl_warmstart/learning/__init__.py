"""Learning the warm start: expert data, behaviour cloning, DDPG + gated DAgger fine-tuning.

Nothing outside this package imports from it (except the entry points); it sees the
MPC only through TorchRL envs and tensordicts.
"""
from __future__ import annotations

from torchrl_warmstart.learning.bc import train_bc
from torchrl_warmstart.learning.checkpoint import load_checkpoint, load_policy, save_checkpoint
from torchrl_warmstart.learning.critic import GuessCritic, make_critic
from torchrl_warmstart.learning.dagger import (DAggerDDPGLoss, align_expert_labels,
                                               ensure_expert_keys, make_gated_replay_buffer)
from torchrl_warmstart.learning.expert import collect_expert_data, load_expert_data
from torchrl_warmstart.learning.fast_policy import NumpyWarmStart
from torchrl_warmstart.learning.finetune import (FinetuneOptimizers, FinetuneSettings, finetune,
                                                 step_metrics)
from torchrl_warmstart.learning.policy import ObservationNormalizer, WarmStartMLP, make_policy

__all__ = [
    "DAggerDDPGLoss",
    "FinetuneOptimizers",
    "FinetuneSettings",
    "GuessCritic",
    "NumpyWarmStart",
    "ObservationNormalizer",
    "WarmStartMLP",
    "align_expert_labels",
    "collect_expert_data",
    "ensure_expert_keys",
    "finetune",
    "load_checkpoint",
    "load_expert_data",
    "load_policy",
    "make_critic",
    "make_gated_replay_buffer",
    "make_policy",
    "save_checkpoint",
    "step_metrics",
    "train_bc",
]
