"""Resolving a track by name: configured directory, ``$TORCHRL_WARMSTART_TRACKS``, user cache."""
from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from torchrl_warmstart.problems.path_tracking.tracks.catalog import F1TENTH_TRACKS, TRACK_SHA256
from torchrl_warmstart.problems.path_tracking.tracks.io import load_track
from torchrl_warmstart.problems.path_tracking.tracks.track import Track

__all__ = [
    "TRACKS_ENV_VAR",
    "TrackNotFoundError",
    "TrackLocation",
    "assets_track_dir",
    "user_cache_dir",
    "search_dirs",
    "find_track_file",
    "get_track",
    "list_tracks",
]

TRACKS_ENV_VAR = "TORCHRL_WARMSTART_TRACKS"


class TrackNotFoundError(FileNotFoundError):
    """No file for the named track in any searched directory; the message lists the fix."""


@dataclass(frozen=True)
class TrackLocation:
    """Where a track was found (or is expected)."""

    name: str
    path: Path | None
    origin: str


def user_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/torchrl_warmstart/tracks`` (default ``~/.cache/...``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "torchrl_warmstart" / "tracks"


def assets_track_dir() -> Path:
    """The generated example tracks that ship with the project (``assets/tracks``)."""
    return Path(__file__).resolve().parents[4] / "assets" / "tracks"


def search_dirs(track_dir: str | os.PathLike | None = None) -> list[tuple[Path, str]]:
    """Directories searched for track files, in order, with a label for each.

    Raises:
        TrackNotFoundError: ``track_dir`` or a directory of ``$TORCHRL_WARMSTART_TRACKS``
            does not exist (a typo would silently give the shipped tracks of that name).
    """
    dirs: list[tuple[Path, str]] = []
    if track_dir:
        dirs.append((Path(track_dir).expanduser(), "configured track_dir"))
    env = os.environ.get(TRACKS_ENV_VAR)
    if env:
        for p in env.split(os.pathsep):
            if p:
                dirs.append((Path(p).expanduser(), f"${TRACKS_ENV_VAR}"))
    for d, origin in dirs:
        if not d.is_dir():
            what = f"env.track_dir={d}" if origin == "configured track_dir" else \
                f"{TRACKS_ENV_VAR}={os.environ.get(TRACKS_ENV_VAR)}"
            raise TrackNotFoundError(f"{what}: {d} is not a directory (does it exist?); fix the "
                                     "path, or unset it to use the downloaded and shipped tracks")
    dirs.append((user_cache_dir(), "user cache"))
    dirs.append((assets_track_dir(), "shipped assets"))
    return dirs


def _candidates(directory: Path, name: str) -> list[Path]:
    return [directory / f"{name}_centerline.csv", directory / f"{name}.csv",
            directory / name / f"{name}_centerline.csv"]


def _canonical(name: str) -> str:
    for known in F1TENTH_TRACKS:
        if known.lower() == name.lower():
            return known
    return name


def find_track_file(name: str, track_dir: str | os.PathLike | None = None) -> TrackLocation:
    """Finds the file of track ``name`` (case-insensitive for the catalogue's tracks).

    Raises:
        TrackNotFoundError: naming the track, every place searched and the fix.
    """
    name = _canonical(name)
    searched = []
    for directory, origin in search_dirs(track_dir):
        for cand in _candidates(directory, name):
            searched.append(str(cand))
            if cand.is_file():
                return TrackLocation(name, cand, origin)
    fix = (f"run `python -m torchrl_warmstart.tracks download` (fetches the ten F1TENTH tracks "
           f"into {user_cache_dir()}), or point ${TRACKS_ENV_VAR} (or the config's "
           "env.track_dir) at a directory holding <Name>_centerline.csv")
    if name not in TRACK_SHA256:
        fix += f"; known tracks are {', '.join(F1TENTH_TRACKS)} and the generated ones in assets/tracks"
    from torchrl_warmstart.infra.errors import did_you_mean

    known = list(F1TENTH_TRACKS) + sorted(p.name.removesuffix("_centerline.csv")
                                          for p in assets_track_dir().glob("*_centerline.csv"))
    hint = did_you_mean(name, known)
    if hint:  # a misspelt name: say so first, the download is not the fix
        raise TrackNotFoundError(f"track {name!r} not found{hint} (known tracks: "
                                 f"{', '.join(F1TENTH_TRACKS)} and the generated ones in "
                                 "assets/tracks)")
    raise TrackNotFoundError(
        f"track {name!r} not found. Searched: " + "; ".join(searched) + f". To fix: {fix}.")


#: names of the generated hairpin tracks
#: (:func:`~torchrl_warmstart.problems.path_tracking.tracks.generate.generate_hairpin_track`):
#: ``hairpin_<seed>`` (tightest 1.2 m, others up to 3 m) or ``hairpin_<seed>_r<lo>-<hi>``
#: (tightest exactly ``lo`` m, the others ``lo`` .. ``hi`` m)
_HAIRPIN = re.compile(r"hairpin_(\d+)(?:_r(\d+(?:\.\d+)?)-(\d+(?:\.\d+)?))?")


def get_track(name: str, track_dir: str | os.PathLike | None = None) -> Track:
    """Loads a track by name; ``hairpin_<seed>`` (no file of that name found) is generated;
    a name ending in ``.csv`` that is a file is loaded from that path.

    Examples:
        >>> get_track("generated_0").name  # a generated track that ships in assets/tracks
        'generated_0'
        >>> round(float(get_track("hairpin_3").curvature_radius(1).min()), 1)  # 1.2 m hairpins
        1.2
        >>> round(float(get_track("hairpin_5_r0.9-1.0").curvature_radius(1).min()), 1)
        0.9
    """
    if name.endswith(".csv") and Path(name).expanduser().is_file():  # a track file by its path
        return load_track(Path(name).expanduser(), name=name)
    match = _HAIRPIN.fullmatch(name)
    if match:
        try:
            loc = find_track_file(name, track_dir)
        except TrackNotFoundError:
            from torchrl_warmstart.problems.path_tracking.tracks.generate import \
                generate_hairpin_track

            if match.group(2) is None:
                return generate_hairpin_track(int(match.group(1)))
            return generate_hairpin_track(int(match.group(1)), hairpin_radius=float(match.group(2)),
                                          max_radius=float(match.group(3)), name=name)
        return load_track(loc.path, name=loc.name)
    loc = find_track_file(name, track_dir)
    return load_track(loc.path, name=loc.name)


def list_tracks(track_dir: str | os.PathLike | None = None) -> list[TrackLocation]:
    """Every catalogue track and every CSV in the search path, with where it resolves."""
    seen: dict[str, TrackLocation] = {}
    for name in F1TENTH_TRACKS:
        try:
            seen[name] = find_track_file(name, track_dir)
        except TrackNotFoundError:
            seen[name] = TrackLocation(name, None, "missing")
    for directory, origin in search_dirs(track_dir):
        if directory.is_dir():
            for f in sorted(directory.glob("*.csv")):
                nm = f.name.removesuffix(".csv").removesuffix("_centerline")
                if nm not in seen:
                    seen[nm] = TrackLocation(nm, f, origin)
    return list(seen.values())
