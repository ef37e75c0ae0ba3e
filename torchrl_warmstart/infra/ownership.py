"""Which directories a command may write into, empty or replace: only its own.

Every command that writes a directory (``train``, ``evaluate``, ``frontier``, ``report``)
marks it with :data:`MARKER` (a small JSON naming the command) when it first takes it.
A directory is then one of:

- *new* or *empty* (nothing but the lock): taken and marked;
- *ours*: it holds the marker of a compatible command (or, made by a version before the
  marker, only files a command of this package writes: :func:`legacy_kind`); re-used,
  and ``overwrite=true`` may empty it;
- *another command's*: e.g. ``evaluate output_dir=<a training run>``; refused (its
  files would be replaced);
- *foreign*: anything else (``output_dir=.`` in a git repository, a folder of user
  files); refused, with or without ``overwrite=true``: nothing is deleted or mixed in.

:func:`check_dir_owned` decides (it writes nothing), :func:`take_output_dir` checks,
locks the directory for the process (:func:`~torchrl_warmstart.infra.locking.acquire_run_lock`),
empties it when asked and writes the marker. :func:`claim_scratch_dir` makes a replay
buffer's ``buffer.scratch_dir`` one run's at a time.

Example:
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> take_output_dir(d / "eval", "evaluate", "output_dir") is None  # a new directory
    True
    >>> read_marker(d / "eval")["made_by"]
    'evaluate'
    >>> (d / "mine").mkdir(); (d / "mine" / "notes.txt").write_text("x") and None
    >>> check_dir_owned(d / "mine", "evaluate", "output_dir")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    torchrl_warmstart.infra.errors.ConfigError: output_dir=... holds files no torchrl_warmstart command made (notes.txt) ...
"""
from __future__ import annotations

import fnmatch
import json
import os
import shutil
import time
from pathlib import Path
from typing import Iterable

from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger

__all__ = ["MARKER", "read_marker", "write_marker", "legacy_kind", "check_dir_owned",
           "take_output_dir", "claim_scratch_dir", "check_out_file", "KIND_WORDS",
           "start_over", "KEEP_ON_OVERWRITE"]

log = get_logger(__name__)

#: what ``overwrite=true`` keeps in a run directory (the lock and the owner's marker)
KEEP_ON_OVERWRITE = frozenset({".lock", ".torchrl_warmstart.json"})

#: the file that marks a directory as made by a command of this package
MARKER = ".torchrl_warmstart.json"
#: what a directory made by each command holds (for messages)
KIND_WORDS = {"train": "a training run", "evaluate": "an evaluation", "frontier": "a frontier",
              "report": "a report", "scratch": "a replay buffer's scratch files"}
#: entries that are never a reason to refuse: the lock, the marker, a killed atomic write
_ALWAYS_OURS = (".lock", MARKER, ".*.tmp")
#: what the commands of a version before the marker wrote (top-level names, fnmatch)
_LEGACY_ENTRIES = {
    "train": ("run_state.json", "config.yaml", "meta.json", "summary.json", "summary.md",
              "*.log", "*.pt", "*.png", ".hydra", "logs", "eval", "expert_data",
              "finetune_buffer", "table*"),
    "evaluate": ("summary.json", "summary.md", "*.log", "*.png", ".hydra", "laps", "episodes",
                 "table*"),
    "frontier": ("frontier.json", "frontier*.csv", "frontier.png", "*.log", ".hydra"),
    "report": ("report.md", "report.json", "*.csv", "figures"),
}
#: the file without which a directory is not a legacy one of that command
_LEGACY_SIGN = {"train": ("run_state.json",), "evaluate": ("summary.json", "laps", "episodes"),
                "frontier": ("frontier.json",), "report": ("report.md",)}


def read_marker(path: str | os.PathLike) -> dict:
    """The marker of directory ``path`` (``{}``: none, or unreadable).

    Examples:
        >>> import tempfile
        >>> read_marker(tempfile.mkdtemp())
        {}
    """
    f = Path(path) / MARKER
    try:
        data = json.loads(f.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return {}
    return data if isinstance(data, dict) and isinstance(data.get("made_by"), str) else {}


def write_marker(path: str | os.PathLike, kind: str, **extra) -> Path:
    """Marks directory ``path`` as made by command ``kind`` (atomic; kept when present).

    Examples:
        >>> import tempfile
        >>> write_marker(tempfile.mkdtemp(), "report").name
        '.torchrl_warmstart.json'
    """
    path = Path(path)
    f = path / MARKER
    if read_marker(path).get("made_by") == kind:
        return f
    rec = {"made_by": kind, "package": "torchrl_warmstart",
           "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **extra}
    return atomic_write(f, lambda p: p.write_text(json.dumps(rec, indent=1) + "\n"))


def _matches(name: str, patterns: Iterable[str]) -> bool:
    return any(fnmatch.fnmatchcase(name, p) for p in patterns)


def _entries(path: Path) -> list[str]:
    return sorted(p.name for p in path.iterdir() if not _matches(p.name, _ALWAYS_OURS))


def legacy_kind(path: str | os.PathLike) -> str | None:
    """The command that made ``path`` before commands wrote the marker, judged by its files.

    A directory qualifies only when it holds that command's sign (``run_state.json`` of a
    training run, ``summary.json`` or records of an evaluation, ...) and nothing but the
    files the command writes; anything else (``.git``, sources, notes) makes it foreign.

    Examples:
        >>> import tempfile, pathlib
        >>> d = pathlib.Path(tempfile.mkdtemp())
        >>> (d / "run_state.json").write_text("{}") and None
        >>> legacy_kind(d)
        'train'
        >>> (d / "notes.txt").write_text("mine") and None
        >>> legacy_kind(d) is None
        True
    """
    path = Path(path)
    if not path.is_dir():
        return None
    names = _entries(path)
    for kind, sign in _LEGACY_SIGN.items():
        if any(n in names for n in sign) and all(_matches(n, _LEGACY_ENTRIES[kind]) for n in names):
            return kind
    return None


def check_dir_owned(path: str | os.PathLike, kind: str | None, key: str, overwrite: bool = False,
                    fix: str | None = None) -> str | None:
    """Whether command ``kind`` may write into (and with ``overwrite`` empty) ``path``.

    Nothing is written. A missing or empty directory is free; a directory marked by
    ``kind`` (or a legacy one of it) is ``kind``'s.

    Args:
        path: the directory.
        kind: the command (``train``, ``evaluate``, ``frontier``, ``report``); None: any
            command of this package.
        key: the setting that named it, for the message (``output_dir``, ``--out``).
        overwrite: the command was asked to empty it first.
        fix: the advice the message ends with (default: choose another directory).

    Returns:
        The command that made it (``kind``), or None for a new or empty directory.

    Raises:
        ConfigError: one line naming the directory and the fix: ``path`` is a git work
            tree, holds files no command of this package made (no marker), or holds
            another command's output.
    """
    path = Path(path).expanduser()
    if not path.is_dir():
        return None
    fix = fix or f"choose a new or empty directory for {key}"
    where = f"{key}={path}" if key else str(path)
    if (path / ".git").exists():
        raise ConfigError(f"{where} is a git work tree (it holds .git): "
                          f"{'overwrite=true would delete it; ' if overwrite else ''}"
                          f"nothing was written; {fix}")
    names = _entries(path)
    if not names:
        return None
    made_by = read_marker(path).get("made_by") or legacy_kind(path)
    if made_by is None:
        shown = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
        doing = ("overwrite=true deletes only a directory a torchrl_warmstart command made, so "
                 "nothing was deleted" if overwrite else f"{kind or 'a command'} would mix its files "
                 "with them")
        raise ConfigError(f"{where} holds files no torchrl_warmstart command made "
                          f"({shown}) and no {MARKER} marker: {doing}; {fix}")
    if kind is not None and made_by != kind:
        raise ConfigError(f"{where} holds {KIND_WORDS.get(made_by, made_by)} (made by "
                          f"{made_by}), not {KIND_WORDS.get(kind, kind)}: {kind} would replace "
                          f"its files{' (overwrite=true would delete it)' if overwrite else ''}; "
                          f"{fix}")
    return made_by


def take_output_dir(path: str | os.PathLike, kind: str, key: str, overwrite: bool = False,
                    fix: str | None = None, force: bool = False) -> str | None:
    """Checks (:func:`check_dir_owned`), locks, empties when asked, and marks ``path``.

    The lock (``path/.lock``) is held for the rest of the process (a second process
    writing into the same directory is refused, naming the holder).

    Args:
        path, kind, key, overwrite, fix: as for :func:`check_dir_owned`.
        force: write into a directory that is not ``kind``'s anyway (``--force``): it is
            locked but neither emptied nor marked (so it never becomes deletable).

    Returns:
        What :func:`check_dir_owned` returned (the directory as it was found), or
        ``"foreign"`` for a directory taken with ``force``.

    Raises:
        ConfigError: see :func:`check_dir_owned`; or another process holds the directory.
    """
    from torchrl_warmstart.infra.locking import RunLockedError, acquire_run_lock

    path = Path(path).expanduser()
    try:
        found = check_dir_owned(path, kind, key, overwrite, fix)
    except ConfigError:
        if not force:
            raise
        found = "foreign"
    try:
        acquire_run_lock(path)
    except RunLockedError as err:
        raise ConfigError(f"{key}={path}: {err}") from None
    if found == "foreign":
        return found
    if overwrite and found is not None:
        start_over(path)
    write_marker(path, kind)
    return found


def check_out_file(path: str | os.PathLike, key: str, force: bool, made_by: str,
                   is_ours: bool = False) -> None:
    """Refuses to replace an existing file ``path`` (``--out``) that is not ``made_by``'s.

    Args:
        path: the output file.
        key: the option (``--out``).
        force: replace it anyway (``--force``).
        made_by: the command, for the message.
        is_ours: the existing file was written by this command before (it may be replaced).

    Raises:
        ConfigError: ``path`` exists, is not ``made_by``'s, and ``force`` is false.

    Examples:
        >>> import tempfile, pathlib
        >>> f = pathlib.Path(tempfile.mkdtemp()) / "policy.pt"
        >>> check_out_file(f, "--out", False, "calibrate")  # a new file
    """
    path = Path(path).expanduser()
    if force or is_ours or not (path.exists() or path.is_symlink()):
        return
    raise ConfigError(f"{key} {path} already exists and was not written by {made_by}; "
                      f"nothing was replaced: choose another {key}, or pass --force to "
                      "replace it")


#: scratch directories this process holds (one run's replay buffer each)
_SCRATCH: dict[Path, object] = {}


def claim_scratch_dir(scratch_dir: str | os.PathLike, owner: str = "") -> Path:
    """Makes ``scratch_dir`` this process's and returns the (empty) folder for the buffer.

    The replay buffer's memory-mapped files live in ``scratch_dir/replay_buffer``; they are
    scratch: a resumed run refills its buffer from ``finetune_state.pt``. So the folder is
    emptied for each new buffer (what a killed run left included), and ``scratch_dir`` is
    locked for the rest of the process (re-entrant here): a second run on it is refused
    at start-up.

    Args:
        scratch_dir: ``buffer.scratch_dir``.
        owner: who holds it, for the other run's message (the run directory).

    Raises:
        ConfigError: another process holds ``scratch_dir``, or it holds foreign files.

    Examples:
        >>> import tempfile
        >>> claim_scratch_dir(tempfile.mkdtemp()).name
        'replay_buffer'
    """
    import shutil

    from torchrl_warmstart.infra.locking import RunLockedError, acquire_run_lock

    root = Path(scratch_dir).expanduser()
    key = root.resolve() if root.exists() else root.absolute()
    sub = root / "replay_buffer"
    fix = "give each run its own buffer.scratch_dir"
    mine = ("replay_buffer", "owner.json")
    if key not in _SCRATCH and root.is_dir() and any(n not in mine for n in _entries(root)):
        check_dir_owned(root, "scratch", "buffer.scratch_dir", fix=fix)
    try:
        _SCRATCH[key] = acquire_run_lock(root)
    except RunLockedError:
        holder = ""
        try:
            holder = json.loads((root / "owner.json").read_text()).get("owner", "")
        except (OSError, ValueError, AttributeError):
            pass
        raise ConfigError(f"buffer.scratch_dir={root} is in use by another run"
                          f"{f' ({holder})' if holder else ''}: two runs would overwrite each "
                          f"other's replay buffer; {fix}, or wait for that run to "
                          "finish") from None
    write_marker(root, "scratch")
    if owner or not (root / "owner.json").is_file():
        atomic_write(root / "owner.json", lambda p: p.write_text(json.dumps(
            {"owner": str(owner), "pid": os.getpid()}) + "\n"))
    if sub.exists():
        log.info("removing the replay buffer files a stopped run left in %s (a resumed run "
                 "refills its buffer from its finetune_state.pt)", sub)
        shutil.rmtree(sub)
    sub.mkdir(parents=True)
    return sub


def start_over(run_dir: str | Path) -> None:
    """Deletes everything in ``run_dir`` but :data:`KEEP_ON_OVERWRITE` (``overwrite=true``).

    Symbolic links (the ``expert_data`` link to the shared dataset) are removed, never
    followed: the shared expert data stays.

    Raises:
        ConfigError: ``run_dir`` was not made by a command of this package (no marker, not
            a legacy run or evaluation: e.g. a git work tree or a folder of user files);
            nothing is deleted.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        return
    check_dir_owned(run_dir, None, "", overwrite=True,
                    fix="choose a new or empty directory, or delete it yourself")
    for p in run_dir.iterdir():
        if p.name in KEEP_ON_OVERWRITE:
            continue
        if p.is_symlink() or not p.is_dir():
            p.unlink(missing_ok=True)
        else:
            shutil.rmtree(p)
    log.info("overwrite=true: emptied %s", run_dir)
