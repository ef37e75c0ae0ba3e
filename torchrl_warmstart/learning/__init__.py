"""Learning the warm start: expert data, behaviour cloning, DDPG + gated DAgger fine-tuning.

Nothing outside this package imports from it (except the entry points); it sees the
MPC only through TorchRL envs and tensordicts.
"""
from __future__ import annotations

from torchrl_warmstart.infra.lazy import lazy_package

#: public name -> its module, imported on first use (torch, TorchRL and the numba
#: kernels load only when a name of theirs is used)
_PUBLIC = {
    "train_bc": "torchrl_warmstart.learning.bc",
    "load_checkpoint": "torchrl_warmstart.learning.checkpoint",
    "load_policy": "torchrl_warmstart.learning.checkpoint",
    "save_checkpoint": "torchrl_warmstart.learning.checkpoint",
    "GuessCritic": "torchrl_warmstart.learning.critic",
    "make_critic": "torchrl_warmstart.learning.critic",
    "DAggerDDPGLoss": "torchrl_warmstart.learning.dagger",
    "align_expert_labels": "torchrl_warmstart.learning.dagger",
    "ensure_expert_keys": "torchrl_warmstart.learning.dagger",
    "make_gated_replay_buffer": "torchrl_warmstart.learning.dagger",
    "collect_expert_data": "torchrl_warmstart.learning.expert",
    "load_expert_data": "torchrl_warmstart.learning.expert",
    "NumpyWarmStart": "torchrl_warmstart.learning.fast_policy",
    "FinetuneOptimizers": "torchrl_warmstart.learning.finetune",
    "FinetuneSettings": "torchrl_warmstart.learning.finetune",
    "finetune": "torchrl_warmstart.learning.finetune",
    "step_metrics": "torchrl_warmstart.learning.finetune",
    "ObservationNormalizer": "torchrl_warmstart.learning.policy",
    "WarmStartMLP": "torchrl_warmstart.learning.policy",
    "make_policy": "torchrl_warmstart.learning.policy",
}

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

lazy_package(__name__, _PUBLIC)
