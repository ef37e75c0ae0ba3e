"""Downloading the F1TENTH tracks at the pinned upstream commit, verified by SHA-256."""
from __future__ import annotations

import hashlib
import os
import urllib.error
import urllib.request
from pathlib import Path

from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.problems.path_tracking.tracks.catalog import (F1TENTH_TRACKS, TRACK_SHA256,
                                                                     UPSTREAM_COMMIT, UPSTREAM_URL)
from torchrl_warmstart.problems.path_tracking.tracks.registry import TRACKS_ENV_VAR, user_cache_dir

__all__ = ["TrackDownloadError", "download_tracks", "sha256_of"]

log = get_logger(__name__)


class TrackDownloadError(RuntimeError):
    """A track could not be fetched or failed its checksum."""


def sha256_of(data: bytes) -> str:
    """Hex SHA-256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def _fetch(url: str, timeout: float) -> bytes:
    if "://" not in url:  # a plain local path (a mirror directory)
        return Path(url).read_bytes()
    with urllib.request.urlopen(url, timeout=timeout) as resp:  # noqa: S310 (https/file only)
        return resp.read()


def download_tracks(
    names: list[str] | tuple[str, ...] | None = None,
    dest: str | os.PathLike | None = None,
    url_template: str = UPSTREAM_URL,
    commit: str = UPSTREAM_COMMIT,
    timeout: float = 30.0,
    force: bool = False,
) -> list[Path]:
    """Fetches track centerlines and verifies them against :data:`TRACK_SHA256`.

    Files are written atomically; an existing file whose checksum matches is kept.

    Args:
        names: tracks to fetch (default: all ten).
        dest: target directory (default: the user cache).
        url_template: URL with ``{commit}`` and ``{track}`` placeholders; a ``file://``
            URL or a plain directory template works as an offline mirror.
        commit: upstream commit.
        timeout: per-request timeout in seconds.
        force: re-download even when a verified file exists.

    Raises:
        TrackDownloadError: naming the track, the URL and how to get the file otherwise.

    Examples:
        >>> download_tracks(["IMS"], url_template="/nonexistent/{track}.csv")  # doctest: +SKIP
    """
    names = list(names or F1TENTH_TRACKS)
    dest = Path(dest) if dest is not None else user_cache_dir()
    written = []
    for name in names:
        if name not in TRACK_SHA256:
            raise TrackDownloadError(
                f"unknown track {name!r}; downloadable tracks: {', '.join(F1TENTH_TRACKS)}")
        target = dest / f"{name}_centerline.csv"
        want = TRACK_SHA256[name]
        if target.is_file() and not force and sha256_of(target.read_bytes()) == want:
            log.info("%s: already present and verified at %s", name, target)
            written.append(target)
            continue
        url = url_template.format(commit=commit, track=name)
        try:
            data = _fetch(url, timeout)
        except (urllib.error.URLError, OSError, TimeoutError) as err:
            raise TrackDownloadError(
                f"could not fetch track {name!r} from {url}: {err}. If this machine is offline, "
                f"copy {name}_centerline.csv from a checkout of the upstream repository "
                f"into {dest} or set ${TRACKS_ENV_VAR} to a directory that holds it") from err
        got = sha256_of(data)
        if got != want:
            raise TrackDownloadError(
                f"checksum mismatch for track {name!r} from {url}: got {got}, expected {want}; "
                "the file was not saved (a wrong commit or a corrupted mirror?)")
        atomic_write(target, lambda p, d=data: p.write_bytes(d))
        log.info("%s: downloaded and verified -> %s", name, target)
        written.append(target)
    return written
