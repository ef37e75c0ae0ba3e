"""TorchRL environments: the plants of the problems and the MPC transform over them."""
from __future__ import annotations

from torchrl_warmstart.envs.mpc_transform import MPC_KEYS, REWARD_MODES, MPCTransform
from torchrl_warmstart.envs.navigation import (NAV_STATE_FEATURES, NavigationEnv,
                                               navigation_observation_size)
from torchrl_warmstart.envs.path_tracking import PathTrackingEnv, observation_size

__all__ = ["MPCTransform", "MPC_KEYS", "REWARD_MODES", "PathTrackingEnv", "observation_size",
           "NavigationEnv", "NAV_STATE_FEATURES", "navigation_observation_size"]
