"""Locating the project's Hydra config tree (``conf/``) from the package."""
from __future__ import annotations

import os
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from torchrl_warmstart.infra.errors import ConfigError

__all__ = ["conf_dir", "load_group"]


def conf_dir() -> Path:
    """The ``conf/`` directory: ``$TORCHRL_WARMSTART_CONF``, the packaged copy, or the checkout's.

    Examples:
        >>> (conf_dir() / "train.yaml").is_file()
        True
    """
    env = os.environ.get("TORCHRL_WARMSTART_CONF")
    candidates = [Path(env)] if env else []
    here = Path(__file__).resolve().parent.parent  # torchrl_warmstart/
    candidates += [here / "conf", here.parent / "conf"]
    for c in candidates:
        if (c / "train.yaml").is_file():
            return c
    raise ConfigError(f"cannot find the config tree (train.yaml) in {[str(c) for c in candidates]}; "
                      "set TORCHRL_WARMSTART_CONF to the project's conf/ directory")


def load_group(group: str, name: str) -> DictConfig:
    """One config group option, e.g. ``load_group("env", "f1tenth")``, from any directory.

    Raises:
        ConfigError: naming the group's available options when ``name`` is not one.

    Examples:
        >>> load_group("solver", "cobyla").max_evals
        100
    """
    d = conf_dir() / group
    f = d / f"{name}.yaml"
    if not f.is_file():
        options = sorted(p.stem for p in d.glob("*.yaml")) if d.is_dir() else []
        raise ConfigError(f"no config {group}/{name}.yaml; available {group} options: {options}")
    cfg = OmegaConf.load(f)
    if "defaults" in cfg:  # group files may compose sub-groups (solver/stop, ...)
        defaults = cfg.pop("defaults")
        base = OmegaConf.create()
        for entry in defaults:
            if isinstance(entry, str) and entry == "_self_":
                continue
            if isinstance(entry, str):
                continue
            for sub, opt in dict(entry).items():
                sub = str(sub).lstrip("/")
                if sub.startswith("override "):
                    continue
                node = load_group(f"{group}/{sub}", str(opt))
                base = OmegaConf.merge(base, {sub: node})
        cfg = OmegaConf.merge(base, cfg)
    return cfg
