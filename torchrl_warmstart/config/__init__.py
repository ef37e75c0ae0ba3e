"""Config files and schemas: where ``conf/`` is, loading one group from anywhere.

The Hydra entry points compose ``conf/`` themselves; library users load a single group
with :func:`load_group`, which works from any working directory (the configs are
resolved from the installed package, not the current directory).
"""
from __future__ import annotations

from torchrl_warmstart.config.paths import add_config_dir, conf_dir, config_dirs, load_group
from torchrl_warmstart.config.schema import TrainConfig, register_configs, validate_structure

__all__ = ["conf_dir", "config_dirs", "add_config_dir", "load_group", "TrainConfig",
           "register_configs", "validate_structure"]

register_configs()  # the structured groups must be in Hydra's ConfigStore before composing
