"""An exclusive, advisory lock on a directory, so that one process at a time writes into it.

:class:`DirectoryLock` holds ``fcntl.flock`` on a lock file inside the directory. The
kernel releases it when the holder exits, however it exits (``kill -9`` included), so a
stale lock never blocks a rerun. The lock file keeps the holder's pid and host, which a
waiting or refused process names. Where ``fcntl`` does not exist (Windows) the lock is a
no-op with a warning.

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
import os
import socket
import time
from pathlib import Path
from typing import Any

from torchrl_warmstart._logging import get_logger

__all__ = ["DirectoryLock", "DirectoryLockedError"]

log = get_logger(__name__)
_HAVE_FCNTL = importlib.util.find_spec("fcntl") is not None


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
