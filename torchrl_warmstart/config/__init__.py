"""From configs to objects: the builders, and the config API library users call.

- :mod:`~torchrl_warmstart.config.builders`: problem, env and solver from config groups;
- :mod:`~torchrl_warmstart.config.finetune_builders`: the fine-tuning parts of a train config;
- :mod:`~torchrl_warmstart.config.warmstarts`: the warm starts ``evaluate`` compares.

The config files and schemas themselves sit in the bottom layer, so that every layer may
read them: :mod:`~torchrl_warmstart.infra.config_files` (where ``conf/`` is, loading one
group), :mod:`~torchrl_warmstart.infra.config_schema` (the structured configs) and
:mod:`~torchrl_warmstart.infra.config_checks` (the value checks). Their public names are
re-exported here. The Hydra entry points compose ``conf/`` themselves; library users load a
single group with :func:`load_group`, which works from any working directory (the configs
are resolved from the installed package, not the current directory).
"""
from __future__ import annotations

from torchrl_warmstart.infra.config_files import (add_config_dir, conf_dir, config_dirs,
                                                  load_group)
from torchrl_warmstart.infra.config_schema import (TrainConfig, register_configs,
                                                   validate_structure)

__all__ = ["conf_dir", "config_dirs", "add_config_dir", "load_group", "TrainConfig",
           "register_configs", "validate_structure"]

register_configs()  # the structured groups must be in Hydra's ConfigStore before composing
