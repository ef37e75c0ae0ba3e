"""Atomic writes and the free-space check shared by every module that saves data."""
from __future__ import annotations

import errno
import os
import shutil
import tempfile
from pathlib import Path
from typing import Callable

from torchrl_warmstart.infra.errors import ConfigError

__all__ = ["atomic_write", "write_csv", "atomic_write_bytes", "DiskFullError", "check_free_space",
           "check_output_location"]


def _read_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()  # read once at import: os.umask can only be read by setting it


class DiskFullError(OSError):
    """Not enough free space for a write; the message names the path and the bytes needed."""


#: free space kept in reserve beyond a write's own size (file-system metadata, logs)
_SPACE_MARGIN = 64 << 10


def check_free_space(path: str | os.PathLike, nbytes: int) -> None:
    """Raises :class:`DiskFullError` unless ``path``'s file system has ``nbytes`` (+64 KiB) free.

    Args:
        path: the file about to be written (its parent directory must exist).
        nbytes: the size of the write.

    Examples:
        >>> import tempfile
        >>> check_free_space(tempfile.mkdtemp() + "/f.bin", 10)
    """
    path = Path(path)
    free = shutil.disk_usage(path.parent).free
    if free < int(nbytes) + _SPACE_MARGIN:
        raise DiskFullError(errno.ENOSPC,
                            f"not enough free space to write {path}: it needs {int(nbytes)} "
                            f"bytes (+{_SPACE_MARGIN} in reserve), {free} are free on its file "
                            "system; free some space (e.g. delete old runs) or point the run "
                            "elsewhere", str(path))


def _nearly_full(path: Path) -> bool:
    try:
        return shutil.disk_usage(path.parent).free < _SPACE_MARGIN
    except OSError:
        return False


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None],
                 nbytes: int | None = None) -> Path:
    """Writes a file atomically: ``write(tmp_path)`` then ``os.replace``.

    A crash mid-write leaves the previous file (or nothing) at ``path``, never a
    truncated one; a full disk (``ENOSPC`` / ``EDQUOT``) raises :class:`DiskFullError`
    naming the path, and the temporary file is removed.

    Args:
        path: final destination.
        write: callable that writes the content to the temporary path it is given.
        nbytes: the size of the content when known: the free space is checked before
            anything is written.

    Raises:
        DiskFullError: not enough free space (checked first when ``nbytes`` is given).

    Examples:
        >>> import tempfile, pathlib
        >>> d = pathlib.Path(tempfile.mkdtemp())
        >>> _ = atomic_write(d / "a.txt", lambda p: p.write_text("hi"))
        >>> (d / "a.txt").read_text()
        'hi'
        >>> oct((d / "a.txt").stat().st_mode & 0o777) == oct(0o666 & ~_UMASK)
        True
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if nbytes is not None:
        check_free_space(path, nbytes)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        write(tmp_path)
        # mkstemp makes the file private (0600); give it the usual umask mode
        os.chmod(tmp_path, 0o666 & ~_UMASK)
        os.replace(tmp_path, path)
    except Exception as err:
        # ENOSPC, or a writer that reports it its own way (torch.save: "iostream error")
        full = isinstance(err, OSError) and err.errno in (errno.ENOSPC, errno.EDQUOT)
        if not isinstance(err, DiskFullError) and (full or _nearly_full(path)):
            need = "" if nbytes is None else f" ({int(nbytes)} bytes)"
            raise DiskFullError(errno.ENOSPC, f"the disk filled up while writing {path}{need}; "
                                "free some space and retry (the previous file, if any, is "
                                "intact)", str(path)) from err
        raise
    finally:
        if tmp_path.exists():
            tmp_path.unlink()
    return path


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Writes ``data`` to ``path`` atomically after checking that it fits on the disk.

    Serialize first (e.g. ``torch.save`` into a :class:`io.BytesIO`), then write: the size
    is known, so a full disk is reported before anything is written.

    Examples:
        >>> import tempfile, pathlib
        >>> p = atomic_write_bytes(pathlib.Path(tempfile.mkdtemp()) / "b.bin", b"abc")
        >>> p.read_bytes()
        b'abc'
    """
    def _write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())

    return atomic_write(path, _write, nbytes=len(data))


def _existing_ancestor(path: Path) -> Path:
    p = path
    while not p.exists() and not p.is_symlink():
        if p.parent == p:
            break
        p = p.parent
    return p


def check_output_location(path: str | os.PathLike, key: str, need_bytes: int = 0,
                          is_file: bool = False) -> None:
    """Whether ``path`` (a directory, or a file with ``is_file``) can be written, before work.

    Nothing is created: the nearest existing ancestor must be a writable directory (or
    ``path`` itself an existing writable directory / file), and its file system must have
    ``need_bytes`` free. ``key`` names the setting in the error (``hydra.run.dir``,
    ``output_dir``, ``--out``).

    Raises:
        ConfigError: ``path`` lies under a regular file, is a directory where a file is
            wanted (or the reverse), is not writable (permissions, read-only file system),
            or its file system lacks room.

    Examples:
        >>> import tempfile
        >>> from torchrl_warmstart.infra.io import check_output_location
        >>> check_output_location(tempfile.mkdtemp() + "/run", "hydra.run.dir", need_bytes=1)
    """
    path = Path(path).expanduser()
    if path.exists():
        if is_file and path.is_dir():
            raise ConfigError(f"{key}={str(path)!r} is a directory; give a file name "
                              f"(e.g. {key}={path / 'policy.onnx'})")
        if not is_file and not path.is_dir():
            raise ConfigError(f"{key}={str(path)!r} is a file, not a directory; choose "
                              "another location")
    base = _existing_ancestor(path)
    if base != path and not base.is_dir():
        raise ConfigError(f"{key}={str(path)!r} cannot be created: {str(base)!r} is a file, "
                          "not a directory; choose another location")
    probe = base if base.is_dir() else base.parent
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"{key}={str(path)!r} is not writable ({str(probe)!r} is read-only "
                          "or not yours); choose a writable location")
    if need_bytes > 0:
        try:
            free = shutil.disk_usage(probe).free
        except OSError:
            return
        if free < need_bytes:
            raise ConfigError(f"{key}={str(path)!r}: its file system has {free / 2**20:.1f} MiB "
                              f"free, the run writes about {need_bytes / 2**20:.1f} MiB; free "
                              "some space or choose another location")


def write_csv(path: str | os.PathLike, rows, fields) -> None:
    """``rows`` (mappings) as a CSV of ``fields`` (extra keys ignored), written atomically.

    Examples:
        >>> import tempfile
        >>> p = Path(tempfile.mkdtemp()) / "t.csv"
        >>> write_csv(p, [{"a": 1, "b": 2, "c": 3}], ["a", "b"])
        >>> p.read_text().split()
        ['a,b', '1,2']
    """
    import csv

    def w(tmp: Path) -> None:
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(fields), extrasaction="ignore")
            writer.writeheader()
            writer.writerows(rows)

    atomic_write(Path(path), w)
