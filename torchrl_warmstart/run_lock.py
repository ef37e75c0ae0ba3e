"""One process per run directory: an exclusive lock on ``run_dir/.lock``.

Two processes training into one run directory would interleave checkpoints and dashboard
rows. :func:`acquire_run_lock` takes an ``fcntl.flock`` on ``run_dir/.lock`` that the
process keeps until it exits (the kernel releases it even on ``kill -9``); a second process
gets a :class:`RunLockedError` naming the holder's pid and host.
"""
from __future__ import annotations

import fcntl
import json
import os
import socket
import time
from pathlib import Path

from torchrl_warmstart._logging import get_logger

__all__ = ["LOCK_FILE", "RunLockedError", "RunLock", "acquire_run_lock"]

log = get_logger(__name__)

LOCK_FILE = ".lock"
#: locks held by this process, by resolved run directory (held for the process lifetime)
_HELD: dict[Path, "RunLock"] = {}


class RunLockedError(RuntimeError):
    """Another process holds the run directory's lock."""


class RunLock:
    """An exclusive, non-blocking ``flock`` on ``run_dir/.lock``.

    The lock file holds the holder's pid, host and start time (JSON) for the error message
    of a second process. :meth:`release` (or leaving a ``with`` block) unlocks; otherwise the
    lock lasts until the process exits.

    Args:
        run_dir: the run directory (created if missing).

    Raises:
        RunLockedError: another process holds the lock (the message names its pid).

    Examples:
        >>> import tempfile
        >>> with RunLock(tempfile.mkdtemp()) as lock:
        ...     lock.held
        True
    """

    def __init__(self, run_dir: str | os.PathLike) -> None:
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.path = self.run_dir / LOCK_FILE
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_holder(fd)
            os.close(fd)
            raise RunLockedError(
                f"run directory {self.run_dir} is in use by another process "
                f"({holder}; lock {self.path}); wait for it to finish or stop it, or choose "
                "another run directory") from None
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                 "since": time.strftime("%Y-%m-%dT%H:%M:%S%z")}).encode())
        os.fsync(fd)
        self._fd: int | None = fd

    @property
    def held(self) -> bool:
        """Whether this object still holds the lock."""
        return self._fd is not None

    def release(self) -> None:
        """Unlocks (idempotent)."""
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None
            _HELD.pop(self.run_dir.resolve(), None)

    def __enter__(self) -> "RunLock":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def _read_holder(fd: int) -> str:
    try:
        info = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
    except (OSError, ValueError):
        info = {}
    if not info.get("pid"):
        return "pid unknown"
    return f"pid {info['pid']} on {info.get('host', '?')}, since {info.get('since', '?')}"


def acquire_run_lock(run_dir: str | os.PathLike) -> RunLock:
    """Locks ``run_dir`` for the rest of this process's life (re-entrant within a process).

    Call it once at the start of a run, before anything is written to ``run_dir``.

    Raises:
        RunLockedError: another process holds the lock; the message names its pid.

    Examples:
        >>> import tempfile
        >>> d = tempfile.mkdtemp()
        >>> acquire_run_lock(d) is acquire_run_lock(d)
        True
    """
    key = Path(run_dir).resolve()
    lock = _HELD.get(key)
    if lock is None or not lock.held:
        lock = _HELD[key] = RunLock(run_dir)
        log.debug("locked run directory %s", key)
    return lock
