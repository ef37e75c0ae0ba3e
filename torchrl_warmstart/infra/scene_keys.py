"""A scene's file-name id and its content hash: a name is never a path, a result is keyed by content.

A scene is named in the config by a name (``generated_0``, ``straight_0``) or, where the
problem allows it, by a file path (``/data/maps/my_map.json``, ``../x/good``). Output
files are named by :func:`scene_id`: the name itself when it is a plain file name, else
its stem with a hash of the whole name (never a ``/`` or ``..``), so that no scene writes
outside the output directory. Results and caches of a scene (evaluation episodes,
expert data) are keyed by :func:`scene_digest`, a hash of the scene's *content* (the
geometry, the parameters), so that a name redefined to mean another geometry (through
``$TORCHRL_WARMSTART_TRACKS``, ``env.track_dir``, ``env.map_dir``) is never answered with
the other geometry's results.

Example:
    >>> scene_id("generated_0"), scene_id("/data/maps/my_map.json")  # doctest: +ELLIPSIS
    ('generated_0', 'my_map-...')
    >>> ".." in scene_id("../../x/good.json") or "/" in scene_id("../../x/good.json")
    False
"""
from __future__ import annotations

import dataclasses
import hashlib
import re
from pathlib import PurePath
from typing import Any

import numpy as np

__all__ = ["SCENE_COLUMN", "LEGACY_SCENE_COLUMN", "upgrade_row", "scene_id", "scene_digest"]

#: the column naming an episode's scene in records, rows and summaries (a track, a map, ...)
SCENE_COLUMN = "scene"
#: its name in files written before 2026-12-19 (still read: :func:`upgrade_row`)
LEGACY_SCENE_COLUMN = "track"


def upgrade_row(row: dict) -> dict:
    """``row`` (a summary row, an episode's meta, a card row) with its scene under
    :data:`SCENE_COLUMN`: files written by earlier versions name it ``"track"``.

    Examples:
        >>> upgrade_row({"track": "IMS", "method": "zeros"})
        {'scene': 'IMS', 'method': 'zeros'}
        >>> upgrade_row({"scene": "IMS"})
        {'scene': 'IMS'}
    """
    if SCENE_COLUMN in row or LEGACY_SCENE_COLUMN not in row:
        return row
    return {(SCENE_COLUMN if k == LEGACY_SCENE_COLUMN else k): v for k, v in row.items()}

_PLAIN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,99}")
#: dataclass fields that name or locate a scene rather than describe it
_NOT_CONTENT = frozenset({"name", "source", "seed"})


def scene_id(name: str) -> str:
    """The scene's name as it may appear in a file name: no separator, no ``..``.

    A plain name (letters, digits, ``_ . + -``, not starting with a dot) is kept; any
    other (a path, a split prefix such as ``test/curved_103``) becomes its sanitised stem
    plus the first 8 hex digits of the name's sha256 (two paths with one stem differ).

    Examples:
        >>> scene_id("Zandvoort")
        'Zandvoort'
        >>> scene_id("test/curved_103")  # doctest: +ELLIPSIS
        'curved_103-...'
        >>> scene_id("../good.json") == scene_id("../good.json") != scene_id("./good.json")
        True
    """
    name = str(name)
    if _PLAIN.fullmatch(name) and ".." not in name:
        return name
    stem = PurePath(name.replace("\\", "/")).stem or "scene"
    stem = re.sub(r"[^A-Za-z0-9_+-]+", "_", stem).strip("_")[:60] or "scene"
    return f"{stem}-{hashlib.sha256(name.encode()).hexdigest()[:8]}"


def _feed(h: Any, obj: Any) -> None:
    if isinstance(obj, np.ndarray) or (hasattr(obj, "numpy") and hasattr(obj, "dtype")):
        a = np.ascontiguousarray(np.asarray(obj, dtype=np.float64))
        h.update(f"a{a.shape}".encode())
        h.update(a.tobytes())
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        h.update(type(obj).__name__.encode())
        for f in dataclasses.fields(obj):
            if f.init and f.name not in _NOT_CONTENT:
                h.update(f"|{f.name}=".encode())
                _feed(h, getattr(obj, f.name))
    elif isinstance(obj, dict):
        for k in sorted(obj, key=str):
            h.update(f"|{k}=".encode())
            _feed(h, obj[k])
    elif isinstance(obj, (list, tuple)):
        h.update(f"l{len(obj)}".encode())
        for v in obj:
            _feed(h, v)
    elif isinstance(obj, float):
        h.update(np.float64(obj).tobytes())
    else:
        h.update(repr(obj).encode())


def scene_digest(scene: Any) -> str:
    """The sha256 (hex) of a scene's content: what it is, not what it is called.

    A dataclass scene (a :class:`~torchrl_warmstart.problems.path_tracking.tracks.track.Track`,
    a :class:`~torchrl_warmstart.problems.navigation.maps.navmap.NavMap`, pendulum
    parameters) hashes its init fields but its ``name``, ``source`` and ``seed``; arrays by
    their float64 bytes.

    Examples:
        >>> from torchrl_warmstart.problems.path_tracking.tracks.registry import get_track
        >>> t = get_track("generated_0")
        >>> scene_digest(t) == scene_digest(get_track("generated_0"))
        True
        >>> moved = dataclasses.replace(t, xy=t.xy + 1.0)
        >>> scene_digest(moved) == scene_digest(t)
        False
    """
    h = hashlib.sha256()
    _feed(h, scene)
    return h.hexdigest()
