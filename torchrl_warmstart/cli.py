"""The command line: every command, a fast ``--help`` and the deprecated key names.

``python -m torchrl_warmstart`` prints :data:`COMMANDS`; ``python -m torchrl_warmstart
COMMAND ARGS...`` runs one. ``--help`` answers without importing torch, TorchRL, tensordict,
matplotlib or the numba kernels (about 1 s): the Hydra entry points call :func:`exit_if_help`
before their heavy imports (it composes the config and prints Hydra's help), and the
argparse commands build their parser (``build_parser()``) from light imports and import
the rest after ``parse_args``. Scene lists are named
``scenes`` everywhere; the older ``tracks`` keys still work through
:func:`resolve_scene_alias`, with a one-line deprecation message.

Examples:
    >>> [name for name, _, _ in COMMANDS][:3]
    ['train', 'evaluate', 'frontier']
    >>> c = {"scenes": None, "tracks": ["Zandvoort"]}
    >>> resolve_scene_alias(c, "scenes", "tracks", warn=False)
    ['Zandvoort']
    >>> c["scenes"], "tracks" in c
    (['Zandvoort'], False)
"""
from __future__ import annotations

import contextlib
import sys
from typing import Any, Iterator, MutableMapping, Sequence

from torchrl_warmstart.infra.logging import get_logger

__all__ = ["COMMANDS", "HYDRA_COMMANDS", "wants_help", "exit_if_help", "resolve_scene_alias",
           "commands_text", "main"]

log = get_logger(__name__)

#: (name, module, what it does): every command, in the order a newcomer needs them
COMMANDS: tuple[tuple[str, str, str], ...] = (
    ("train", "torchrl_warmstart.train",
     "expert data, behaviour cloning, fine-tuning, evaluation and verdict (+exp=f1_cobyla)"),
    ("evaluate", "torchrl_warmstart.evaluate",
     "episodes of each warm start at each budget and seed, and a verdict"),
    ("frontier", "torchrl_warmstart.frontier", "effort against quality at caps 1-200"),
    ("reproduce", "torchrl_warmstart.reproduce", "the whole experiment grid and its report"),
    ("report", "torchrl_warmstart.report", "tables, paired tests and figures from finished runs"),
    ("export", "torchrl_warmstart.export", "a policy as ONNX / TorchScript for deployment"),
    ("calibrate", "torchrl_warmstart.calibrate", "the stop rule's thresholds from the expert"),
    ("tracks", "torchrl_warmstart.tracks", "download, list or generate race tracks"),
    ("maps", "torchrl_warmstart.maps", "generate, list or show navigation maps"),
    ("pretrained", "torchrl_warmstart.learning.pretrained", "list or publish shipped policies"),
)

#: Hydra entry point -> its primary config (``conf/<name>.yaml``)
HYDRA_COMMANDS = {"train": "train", "evaluate": "evaluate", "frontier": "frontier",
                  "reproduce": "reproduce"}

_HELP_FLAGS = ("--help", "-h")

#: deprecated keys already warned about in this process (one line each)
_WARNED: set[str] = set()


def wants_help(argv: Sequence[str]) -> bool:
    """Whether ``argv`` asks for the application's help (``--help`` / ``-h``).

    Examples:
        >>> wants_help(["+exp=smoke", "--help"]), wants_help(["--hydra-help"])
        (True, False)
    """
    return any(a in _HELP_FLAGS for a in argv)


def exit_if_help(name: str, argv: Sequence[str] | None = None) -> None:
    """Prints ``name``'s Hydra help and exits, if ``argv`` asks for it; else returns.

    The help is Hydra's own (``conf/hydra/help/<name>.yaml`` with the composed config,
    overrides such as ``+exp=f1_cobyla`` applied), composed by a stand-in task function
    so that the entry point's torch imports never run.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if name not in HYDRA_COMMANDS or not wants_help(argv):
        return
    import hydra

    if name == "train":
        from torchrl_warmstart.infra.config_schema import register_configs

        register_configs()

    from pathlib import Path

    conf = str(Path(__file__).resolve().parents[1] / "conf")  # the entry points' ../conf

    @hydra.main(config_path=conf, config_name=HYDRA_COMMANDS[name], version_base="1.3")
    def _help(cfg: Any) -> None:  # pragma: no cover - Hydra prints the help and never calls it
        raise SystemExit(0)

    saved = sys.argv
    sys.argv = [f"torchrl_warmstart.{name}", *argv]
    try:
        with _no_unused_group_listing():
            _help()
    finally:
        sys.argv = saved
    raise SystemExit(0)


@contextlib.contextmanager
def _no_unused_group_listing() -> Iterator[None]:
    """Hydra's help formats every config group (for ``$APP_CONFIG_GROUPS`` and
    ``$HYDRA_CONFIG_GROUPS``) before it fills the template, even when the template shows
    neither: for ``train`` (its structured configs in the ConfigStore) that is 131 copies of
    the config repository, about 4 s of its 5. Our templates (``conf/hydra/help/``) list the
    groups that apply by hand, so the listing is skipped for a template that does not use
    it; any other template gets Hydra's own."""
    try:
        from hydra._internal.hydra import Hydra
    except ImportError:  # pragma: no cover - another Hydra layout: its help as it is
        yield
        return
    original = Hydra.get_help

    def get_help(self: Any, help_cfg: Any, *args: Any, **kwargs: Any) -> str:
        if "CONFIG_GROUPS" not in str(help_cfg.template):
            self.format_config_groups = lambda *a, **k: ""  # this instance, this call
        try:
            return original(self, help_cfg, *args, **kwargs)
        finally:
            self.__dict__.pop("format_config_groups", None)

    Hydra.get_help = get_help
    try:
        yield
    finally:
        Hydra.get_help = original


def resolve_scene_alias(cfg: MutableMapping, key: str = "scenes", old: str = "tracks",
                        where: str = "", warn: bool = True) -> Any:
    """Moves the deprecated ``old`` key's value into ``key`` and returns ``cfg[key]``.

    ``old`` set alone: its value is used, with a one-line deprecation warning; both set
    to different lists: :class:`~torchrl_warmstart.infra.errors.ConfigError`.

    Examples:
        >>> resolve_scene_alias({"scenes": ["a"], "tracks": None}, warn=False)
        ['a']
        >>> resolve_scene_alias({"scenes": ["a"], "tracks": ["b"]}, warn=False)
        Traceback (most recent call last):
        ...
        torchrl_warmstart.infra.errors.ConfigError: scenes=['a'] and tracks=['b'] (deprecated: use scenes) differ; set scenes only
    """
    from torchrl_warmstart.infra.errors import ConfigError

    new_name, old_name = f"{where}{key}", f"{where}{old}"
    value, legacy = cfg.get(key), cfg.get(old)
    if legacy is not None:
        legacy_list = list(legacy) if not isinstance(legacy, str) else legacy
        if value is not None and (list(value) if not isinstance(value, str) else value) \
                != legacy_list:
            raise ConfigError(f"{new_name}={_show(value)} and {old_name}={_show(legacy)} "
                              f"(deprecated: use {new_name}) differ; set {new_name} only")
        if warn and old_name not in _WARNED:
            _WARNED.add(old_name)
            log.warning("%s= is deprecated: use %s= (same values)", old_name, new_name)
        cfg[key] = legacy
    if old in cfg:
        del cfg[old]
    return cfg.get(key)


def _show(v: Any) -> str:
    return repr(v) if isinstance(v, str) else str(list(v))


def commands_text() -> str:
    """What ``python -m torchrl_warmstart`` prints: every command and what it does.

    Examples:
        >>> "python -m torchrl_warmstart.train" in commands_text()
        True
    """
    width = max(len(m) for _, m, _ in COMMANDS) + len("python -m ")
    lines = ["torchrl_warmstart: learned warm starts for MPC solvers. Commands "
             "(each explains itself with --help):", ""]
    lines += [f"  {'python -m ' + m:<{width}}  {what}" for _, m, what in COMMANDS]
    lines += ["", "Or by name: python -m torchrl_warmstart NAME ARGS... (train, evaluate, ..., "
              "pretrained).",
              "Start here: python -m torchrl_warmstart.train +exp=smoke "
              "(the whole pipeline on generated tracks); README.md: \"Quick start\"."]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m torchrl_warmstart [COMMAND [ARGS...]]``: the commands, or one of them.

    Without a command (or with ``--help``) it prints :func:`commands_text` (exit status 0);
    ``python -m torchrl_warmstart export --help`` is ``python -m torchrl_warmstart.export
    --help``; an unknown command is one ``error:`` line and the list (exit status 2).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in _HELP_FLAGS:
        print(commands_text())
        return 0
    names = [n for n, _, _ in COMMANDS]
    if argv[0] not in names:
        import difflib

        close = difflib.get_close_matches(argv[0], names, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        sys.stderr.write(f"error: unknown command {argv[0]!r}{hint}\n\n{commands_text()}\n")
        return 2
    sys.argv = [sys.argv[0], *argv[1:]]
    try:
        _run(argv[0])
    except SystemExit as done:  # the command's own exit status
        code = done.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    return 0


def _run(name: str) -> Any:
    """Console-script body: runs the command's module as ``python -m`` would (Hydra finds
    its ``conf/`` beside the module file only then; the fast ``--help`` comes with it)."""
    import runpy

    module = dict((n, m) for n, m, _ in COMMANDS)[name]
    sys.argv[0] = module
    return runpy.run_module(module, run_name="__main__", alter_sys=True)


def train_script() -> Any:
    """Console script ``torchrl-warmstart-train``."""
    return _run("train")


def evaluate_script() -> Any:
    """Console script ``torchrl-warmstart-evaluate``."""
    return _run("evaluate")


def frontier_script() -> Any:
    """Console script ``torchrl-warmstart-frontier``."""
    return _run("frontier")


def reproduce_script() -> Any:
    """Console script ``torchrl-warmstart-reproduce``."""
    return _run("reproduce")


def report_script() -> Any:
    """Console script ``torchrl-warmstart-report``."""
    return _run("report")


def export_script() -> Any:
    """Console script ``torchrl-warmstart-export``."""
    return _run("export")


def calibrate_script() -> Any:
    """Console script ``torchrl-warmstart-calibrate``."""
    return _run("calibrate")


def tracks_script() -> Any:
    """Console script ``torchrl-warmstart-tracks``."""
    return _run("tracks")


def maps_script() -> Any:
    """Console script ``torchrl-warmstart-maps``."""
    return _run("maps")


def pretrained_script() -> Any:
    """Console script ``torchrl-warmstart-pretrained``."""
    return _run("pretrained")


def commands_script() -> int:
    """Console script ``torchrl-warmstart [COMMAND [ARGS...]]``: the commands, or one of them."""
    return main()
