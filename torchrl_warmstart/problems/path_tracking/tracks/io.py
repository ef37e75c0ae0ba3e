"""Reading and validating F1TENTH centerline CSV files."""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.problems.path_tracking.tracks.track import Track

__all__ = ["TrackFormatError", "load_track", "save_track", "MIN_TRACK_POINTS",
           "MAX_GAP_RATIO", "self_intersections"]

log = get_logger(__name__)

#: A closed track needs enough waypoints to carry a horizon of look-ahead points.
MIN_TRACK_POINTS = 10
#: a segment longer than this many median spacings is a gap (an open centerline or
#: missing rows); the shipped tracks' longest segment is 1.1x their median
MAX_GAP_RATIO = 10.0

_HEADER = "# x_m, y_m, w_tr_right_m, w_tr_left_m"


class TrackFormatError(ValueError):
    """A track file is malformed; the message names the file, the row and the fix."""


def self_intersections(xy: np.ndarray, limit: int = 5) -> list[tuple[int, int]]:
    """Pairs ``(i, j)`` of non-adjacent segments of the closed polyline ``xy`` that cross.

    Segment ``i`` joins waypoints ``i`` and ``i + 1`` (the last one closes the loop). At most
    ``limit`` pairs are returned.

    Examples:
        >>> bowtie = np.array([[0, 0], [1, 1], [1, 0], [0, 1]], dtype=float)
        >>> self_intersections(bowtie)
        [(0, 2)]
        >>> self_intersections(np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float))
        []
    """
    a = np.asarray(xy, dtype=np.float64)
    n = len(a)
    d = np.roll(a, -1, axis=0) - a
    # candidate pairs from a grid of cells no smaller than the longest segment: two
    # crossing segments have their midpoints in the same or neighbouring cells
    cell = max(float(np.hypot(*d.T).max()), 1e-9)
    keys = np.floor((a + 0.5 * d) / cell).astype(np.int64)
    grid: dict[tuple[int, int], list[int]] = {}
    for idx, (cx, cy) in enumerate(keys.tolist()):
        grid.setdefault((cx, cy), []).append(idx)
    pi, pj = [], []
    for idx, (cx, cy) in enumerate(keys.tolist()):
        for ox in (-1, 0, 1):
            for oy in (-1, 0, 1):
                for j in grid.get((cx + ox, cy + oy), ()):
                    if j > idx + 1 and not (idx == 0 and j == n - 1):
                        pi.append(idx)
                        pj.append(j)
    if not pi:
        return []
    i, j = np.asarray(pi), np.asarray(pj)

    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    denom = cross(d[i], d[j])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = cross(a[j] - a[i], d[j]) / denom
        u = cross(a[j] - a[i], d[i]) / denom
    hit = (np.abs(denom) > 1e-12) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    order = np.lexsort((j[hit], i[hit]))
    return [(int(x), int(y)) for x, y in zip(i[hit][order], j[hit][order])][:limit]


def load_track(path: str | os.PathLike, name: str | None = None) -> Track:
    """Loads an F1TENTH centerline CSV (``# x_m, y_m, w_tr_right_m, w_tr_left_m``).

    Rows starting with ``#`` are comments; a UTF-8 byte-order mark is accepted. A last
    point that repeats the first one (an explicitly closed loop) is dropped. A centerline
    that crosses itself loads with a warning naming the file and the segments.

    Args:
        path: the CSV file.
        name: track name; defaults to the file name without ``_centerline.csv``.

    Raises:
        TrackFormatError: on a missing file, a binary (non-text) file, a row with the
            wrong number of columns, non-numeric / NaN / inf values, non-positive widths,
            too few points, coincident consecutive waypoints, or a gap (an open centerline
            whose last point is far from its first, or missing rows).

    Examples:
        >>> import tempfile, pathlib
        >>> p = pathlib.Path(tempfile.mkdtemp()) / "sq_centerline.csv"
        >>> rows = [f"{10*np.cos(a)}, {10*np.sin(a)}, 1.1, 1.1"
        ...         for a in np.linspace(0, 6.2, 40)]
        >>> _ = p.write_text("# x_m, y_m, w_tr_right_m, w_tr_left_m\\n" + "\\n".join(rows))
        >>> load_track(p).name
        'sq'
    """
    path = Path(path)
    if name is None:
        name = path.name.removesuffix(".csv").removesuffix("_centerline")
    if not path.is_file():
        raise TrackFormatError(f"track file {str(path)!r} does not exist")
    try:
        text_lines = path.read_text(encoding="utf-8-sig").splitlines()
    except UnicodeDecodeError as err:
        raise TrackFormatError(
            f"{path} is not a text CSV file (byte {err.start} is not UTF-8); a track file has "
            "rows 'x_m, y_m, w_tr_right_m, w_tr_left_m' (is this the right file?)") from None
    if any("\x00" in line for line in text_lines):
        raise TrackFormatError(f"{path} contains NUL bytes: it is a binary file, not a "
                               "centerline CSV (is this the right file?)")
    rows: list[list[float]] = []
    for lineno, line in enumerate(text_lines, start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        if not rows and text.replace(" ", "").lower().startswith("x_m,"):
            continue  # a header row without the leading '#'
        parts = [p.strip() for p in text.split(",")]
        if len(parts) != 4:
            raise TrackFormatError(
                f"{path}:{lineno}: expected 4 comma-separated columns "
                f"(x_m, y_m, w_tr_right_m, w_tr_left_m), got {len(parts)}: {text!r}")
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise TrackFormatError(
                f"{path}:{lineno}: non-numeric value in {text!r}; every column must be a "
                "number in metres") from None
        if not all(math.isfinite(v) for v in vals):
            raise TrackFormatError(
                f"{path}:{lineno}: NaN or inf in {text!r}; fix or remove the row")
        if vals[2] <= 0 or vals[3] <= 0:
            raise TrackFormatError(
                f"{path}:{lineno}: track widths must be positive, got right={vals[2]}, "
                f"left={vals[3]}")
        rows.append(vals)
    data = np.asarray(rows, dtype=np.float64).reshape(-1, 4)
    if len(data) >= 2 and np.allclose(data[0, :2], data[-1, :2], atol=1e-9):
        data = data[:-1]
    if len(data) < MIN_TRACK_POINTS:
        raise TrackFormatError(
            f"{path}: only {len(data)} waypoints; a closed track needs at least "
            f"{MIN_TRACK_POINTS} (is this the right file?)")
    seg = np.hypot(*(np.roll(data[:, :2], -1, axis=0) - data[:, :2]).T)
    if np.any(seg <= 1e-9):
        bad = int(np.flatnonzero(seg <= 1e-9)[0])
        raise TrackFormatError(
            f"{path}: waypoints {bad} and {(bad + 1) % len(data)} coincide "
            "(zero-length segment); remove the duplicate row")
    spacing = float(np.median(seg))
    if np.any(seg > MAX_GAP_RATIO * spacing):
        bad = int(np.argmax(seg))
        where = ("the last waypoint is that far from the first: the centerline is not a "
                 "closed loop" if bad == len(data) - 1 else "rows are missing there")
        raise TrackFormatError(
            f"{path}: a {seg[bad]:.2f} m gap between waypoints {bad} and "
            f"{(bad + 1) % len(data)} (median spacing {spacing:.2f} m); {where}. A track file "
            "must describe a closed loop with evenly spaced waypoints")
    crossings = self_intersections(data[:, :2])
    if crossings:
        log.warning("track file %s: the centerline crosses itself (segments %s); the "
                    "progress along it and the cross-track error are ambiguous near a crossing",
                    path, ", ".join(f"{i}/{j}" for i, j in crossings))
    return Track(name=name, xy=data[:, :2], w_right=data[:, 2], w_left=data[:, 3],
                 source=str(path))


def save_track(track: Track, path: str | os.PathLike) -> Path:
    """Writes a track in the F1TENTH centerline format, atomically."""
    from torchrl_warmstart.infra.io import atomic_write

    data = np.c_[track.xy, track.w_right, track.w_left]

    def _write(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(_HEADER + "\n")
            for row in data:
                f.write(", ".join(repr(float(v)) for v in row) + "\n")

    return atomic_write(path, _write)
