"""Locating the config trees: the project's ``conf/`` and the user's own config dirs.

A problem that lives outside the library keeps its groups (``env/``, ``solver/``,
``expert/``, ``exp/``) in a directory of its own. Hydra finds them through its search path
(``hydra.searchpath=[file:///path/to/my_conf]`` on the command line, or in a config);
:func:`load_group` (builders, the report, ``calibrate``) looks in the directories of
``$TORCHRL_WARMSTART_CONFIG_PATH`` (``os.pathsep``-separated) and those added with
:func:`add_config_dir` before the project's ``conf/``.
"""
from __future__ import annotations

import os
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from torchrl_warmstart.infra.errors import ConfigError

__all__ = ["conf_dir", "config_dirs", "add_config_dir", "load_group", "group_declaration",
           "command_declaration", "command_defaults", "CONFIG_PATH_ENV"]

#: the environment variable listing the user's config dirs
CONFIG_PATH_ENV = "TORCHRL_WARMSTART_CONFIG_PATH"
_EXTRA_DIRS: list[Path] = []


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


def add_config_dir(path: str | os.PathLike) -> None:
    """Adds a user config dir (searched before ``conf/``, after ``$TORCHRL_WARMSTART_CONFIG_PATH``).

    Raises:
        ConfigError: ``path`` is not a directory.
    """
    p = Path(path).resolve()
    if not p.is_dir():
        raise ConfigError(f"config dir {path} is not a directory")
    if p not in _EXTRA_DIRS:
        _EXTRA_DIRS.append(p)


def config_dirs() -> list[Path]:
    """The config trees searched, first match wins: the user's dirs, then ``conf/``.

    Examples:
        >>> config_dirs()[-1] == conf_dir()
        True
    """
    env = [Path(p) for p in os.environ.get(CONFIG_PATH_ENV, "").split(os.pathsep) if p]
    return [*env, *_EXTRA_DIRS, conf_dir()]


def load_group(group: str, name: str, _dirs: list[Path] | None = None) -> DictConfig:
    """One config group option, e.g. ``load_group("env", "f1tenth")``, from any directory.

    The option is looked up in :func:`config_dirs` (the user's dirs first).

    Raises:
        ConfigError: naming the group's available options when ``name`` is not one.

    Examples:
        >>> load_group("solver", "cobyla").max_evals
        100
    """
    roots = config_dirs() if _dirs is None else _dirs
    dirs = [d / group for d in roots]
    f = next((d / f"{name}.yaml" for d in dirs if (d / f"{name}.yaml").is_file()), None)
    if f is None:
        options = sorted({p.stem for d in dirs if d.is_dir() for p in d.glob("*.yaml")})
        raise ConfigError(f"no config {group}/{name}.yaml in {[str(d) for d in dirs]}; "
                          f"available {group} options: {options}")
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
                node = load_group(f"{group}/{sub}", str(opt), _dirs)
                base = OmegaConf.merge(base, {sub: node})
        cfg = OmegaConf.merge(base, cfg)
    return cfg


_DECLARATIONS: dict[tuple[str, str], dict] = {}


def group_declaration(group: str, name: str) -> dict:
    """The project's own ``conf/<group>/<name>.yaml`` as a plain dict: a problem's declaration
    of its group, every key it takes and each key's default, written once in the file.

    Read from :func:`conf_dir` only (a user's config dir may hold an option of the same
    name, but it does not change what the problem accepts), sub-groups composed, the Hydra
    defaults list left out; cached, and a fresh copy returned on each call.

    Raises:
        ConfigError: the project has no such group file.

    Examples:
        >>> group_declaration("solver", "mppi")["num_samples"]
        200
        >>> "defaults" in group_declaration("env", "nav")
        False
    """
    import copy

    key = (group, name)
    if key not in _DECLARATIONS:
        cfg = load_group(group, name, [conf_dir()])
        _DECLARATIONS[key] = OmegaConf.to_container(cfg, resolve=True)  # type: ignore[assignment]
    return copy.deepcopy(_DECLARATIONS[key])



_COMMANDS: dict[str, tuple[tuple[str, ...], dict]] = {}


def _command(command: str) -> tuple[tuple[str, ...], dict]:
    """``(groups of its defaults list, top-level values as written)`` of ``conf/<command>.yaml``."""
    if command not in _COMMANDS:
        f = conf_dir() / f"{command}.yaml"
        if not f.is_file():
            raise ConfigError(f"no command config {f}; the commands' configs are "
                              f"{sorted(p.stem for p in conf_dir().glob('*.yaml'))}")
        raw: dict = OmegaConf.to_container(OmegaConf.load(f))  # type: ignore[assignment]
        groups = tuple(str(k).lstrip("/") for entry in raw.pop("defaults", [])
                       if isinstance(entry, dict) for k in entry
                       if not str(k).startswith("override "))
        raw.pop("hydra", None)
        _COMMANDS[command] = (groups, raw)
    return _COMMANDS[command]


def command_declaration(command: str) -> tuple[str, ...]:
    """The top-level keys of a command's ``conf/<command>.yaml``: the groups of its defaults
    list (``solver``, ``env``, ``warmstart``) and its own keys (``hydra`` left out).

    Raises:
        ConfigError: the project has no such command config.

    Examples:
        >>> keys = command_declaration("evaluate")
        >>> keys[:3], "n_jobs" in keys, "hydra" in keys
        (('solver', 'env', 'warmstart'), True, False)
    """
    groups, values = _command(command)
    return groups + tuple(values)


def _interpolates(value: object) -> bool:
    if isinstance(value, str):
        return "${" in value
    if isinstance(value, (dict, list)):
        return any(_interpolates(v) for v in (value.values() if isinstance(value, dict) else value))
    return False


def command_defaults(command: str) -> dict:
    """The values a config built in Python (``evaluate(cfg)``, ``run_frontier(cfg)``) takes
    from ``conf/<command>.yaml`` for the keys it leaves out: the top-level values written
    there, each default once, less what only Hydra resolves (interpolations) and the groups.

    Examples:
        >>> d = command_defaults("evaluate")
        >>> d["progress_bar"], d["max_steps"], "methods" in d, "env" in d
        (True, None, False, False)
    """
    import copy

    _, values = _command(command)
    return {k: copy.deepcopy(v) for k, v in values.items() if not _interpolates(v)}
