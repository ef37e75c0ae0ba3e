"""An exclusive, advisory lock on a directory, so that one process at a time writes into it.

:class:`DirectoryLock` holds ``fcntl.flock`` on a lock file inside the directory. The
kernel releases it when the holder exits, however it exits (``kill -9`` included), so a
stale lock never blocks a rerun. The lock file keeps the holder's pid and host, which a
waiting or refused process names. Where ``fcntl`` does not exist (Windows) the lock is a
no-op with a warning.

One process per run directory: two processes training into one run directory would
interleave checkpoints and dashboard rows. :func:`acquire_run_lock` takes an
``fcntl.flock`` on ``run_dir/.lock`` that the process keeps until it exits (the kernel
releases it even on ``kill -9``); a second process gets a :class:`RunLockedError` naming
the holder's pid and host.

Example:
    >>> import tempfile
    >>> d = tempfile.mkdtemp()
    >>> with DirectoryLock(d, what="demo"):
    ...     with DirectoryLock(d, what="demo", timeout_s=0):  # doctest: +IGNORE_EXCEPTION_DETAIL
    ...         pass
    Traceback (most recent call last):
    DirectoryLockedError: ...
"""
from __future__ import annotations

import importlib.util
import json
import os
import socket
import time
from pathlib import Path
from typing import Any

from torchrl_warmstart.infra.logging import get_logger

__all__ = ["DirectoryLock", "DirectoryLockedError", "LOCK_FILE", "RunLockedError", "RunLock",
           "acquire_run_lock"]

log = get_logger(__name__)
_HAVE_FCNTL = importlib.util.find_spec("fcntl") is not None
if _HAVE_FCNTL:
    import fcntl


class DirectoryLockedError(RuntimeError):
    """Another process holds the lock (and the caller would not wait, or waited too long)."""


class DirectoryLock:
    """Exclusive ``flock`` on ``directory/name``, re-entrant per instance only.

    Args:
        directory: the directory to guard (created if missing).
        name: the lock file's name inside it.
        what: what the holder is doing (for messages), e.g. ``"expert data collection"``.
        timeout_s: seconds to wait for a busy lock; None waits as long as it takes, 0
            refuses at once. On expiry :class:`DirectoryLockedError` names the holder.
        poll_s: seconds between attempts while waiting.

    Raises:
        PermissionError: the directory is read-only (the lock file cannot be created).
    """

    def __init__(self, directory: str | os.PathLike, name: str = ".lock", what: str = "a writer",
                 timeout_s: float | None = None, poll_s: float = 0.5) -> None:
        self.path = Path(directory) / name
        self.what = what
        self.timeout_s = None if timeout_s is None else float(timeout_s)
        self.poll_s = float(poll_s)
        self._fd: int | None = None

    def _holder(self) -> str:
        try:
            text = self.path.read_text().strip()
        except OSError:
            text = ""
        return text or "an unknown process"

    def acquire(self) -> "DirectoryLock":
        """Takes the lock, waiting per ``timeout_s``; returns ``self``."""
        if self._fd is not None:
            return self
        if not _HAVE_FCNTL:  # pragma: no cover - Windows
            log.warning("no fcntl on this platform: %s is not locked against concurrent writers",
                        self.path.parent)
            return self
        import fcntl

        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        t0 = time.monotonic()
        told = False
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                waited = time.monotonic() - t0
                if self.timeout_s is not None and waited >= self.timeout_s:
                    os.close(fd)
                    raise DirectoryLockedError(
                        f"{self.path.parent} is locked by {self._holder()} ({self.what}; lock "
                        f"file {self.path}); wait for it to finish, or stop it and rerun"
                        + (f" (waited {waited:.0f} s)" if self.timeout_s else "")) from None
                if not told:
                    log.info("waiting for %s to release %s (%s)", self._holder(), self.path,
                             self.what)
                    told = True
                time.sleep(self.poll_s)
        os.ftruncate(fd, 0)
        os.write(fd, f"pid {os.getpid()} on {socket.gethostname()}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        """Releases the lock (idempotent). The lock file stays (removing it would race)."""
        if self._fd is None:
            return
        import fcntl

        fcntl.flock(self._fd, fcntl.LOCK_UN)
        os.close(self._fd)
        self._fd = None

    @property
    def held(self) -> bool:
        """Whether this instance holds the lock."""
        return self._fd is not None

    def __enter__(self) -> "DirectoryLock":
        return self.acquire()

    def __exit__(self, *exc: Any) -> None:
        self.release()


# --- one process per run directory --------------------------------------------------------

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
