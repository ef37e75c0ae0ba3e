"""Reading and validating F1TENTH centerline CSV files."""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.problems.path_tracking.tracks.track import Track

__all__ = ["TrackFormatError", "load_track", "save_track", "MIN_TRACK_POINTS",
           "MAX_GAP_RATIO", "self_intersections", "check_track_geometry", "check_not_doubled_back",
           "MAX_DOUBLED_FRACTION", "MAX_COORD_M",
           "SPACING_RANGE_M", "MIN_LENGTH_M", "MIN_HALF_WIDTH_M", "MAX_HALF_WIDTH_M"]

log = get_logger(__name__)

#: A closed track needs enough waypoints to carry a horizon of look-ahead points.
MIN_TRACK_POINTS = 10
#: a segment longer than this many median spacings is a gap (an open centerline or
#: missing rows); the shipped tracks' longest segment is 1.1x their median
MAX_GAP_RATIO = 10.0

_HEADER = "# x_m, y_m, w_tr_right_m, w_tr_left_m"

# Geometry a vehicle of the F1TENTH scale can drive (the shipped tracks: coordinates within
# 150 m of the origin, 0.35-0.46 m spacing, 260-500 m laps, 1.1 m to each border). A file
# outside these is a unit mix-up (km, mm), a scaled export or a corrupt row, and used to
# "run" with |xte| 0 and progress 0.
#: largest |x|, |y| (m): far beyond any circuit, small enough that float64 arithmetic on
#: positions keeps millimetres (1e150 m coordinates ran with every error 0)
MAX_COORD_M = 1e5
#: median waypoint spacing (m): the look-ahead points and the projection use waypoints
SPACING_RANGE_M = (0.01, 10.0)
#: shortest lap (m): the vehicle needs room for its horizon (a 2 mm circle was accepted)
MIN_LENGTH_M = 10.0
#: narrowest / widest distance from the centerline to a border (m): the car is 0.3 m wide
MIN_HALF_WIDTH_M, MAX_HALF_WIDTH_M = 0.1, 100.0


class TrackFormatError(ConfigError):
    """A track file is malformed; the message names the file, the row and the fix.

    A :class:`~torchrl_warmstart.infra.errors.ConfigError` (so a ``ValueError``): the
    entry points print it as one ``error:`` line.
    """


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


def check_track_geometry(data: np.ndarray, where: str | os.PathLike) -> None:
    """Refuses a centerline a vehicle cannot drive: scale, spacing, size and width.

    Args:
        data: ``(N, 4)`` rows ``x, y, w_right, w_left`` (m).
        where: the file (named in the error).

    Raises:
        TrackFormatError: coordinates beyond :data:`MAX_COORD_M`, a median spacing outside
            :data:`SPACING_RANGE_M`, a lap shorter than :data:`MIN_LENGTH_M`, or a width
            outside [:data:`MIN_HALF_WIDTH_M`, :data:`MAX_HALF_WIDTH_M`]; the message names
            the file, the value and the likely cause.

    Examples:
        >>> th = np.linspace(0, 2 * np.pi, 40, endpoint=False)
        >>> check_track_geometry(np.c_[30 * np.cos(th), 30 * np.sin(th), np.ones(40), np.ones(40)],
        ...                      "ok.csv")
        >>> check_track_geometry(np.c_[1e-3 * np.cos(th), 1e-3 * np.sin(th), np.ones(40),
        ...                            np.ones(40)], "tiny.csv")
        Traceback (most recent call last):
        ...
        torchrl_warmstart.problems.path_tracking.tracks.io.TrackFormatError: tiny.csv: waypoints are 0.000157 m apart ...
    """
    xy = data[:, :2]
    big = float(np.abs(xy).max())
    if big > MAX_COORD_M:
        raise TrackFormatError(
            f"{where}: coordinates reach {big:.3g} m (limit {MAX_COORD_M:.0e} m); a track file "
            "is in metres around its own origin: check the units or subtract the offset")
    seg = np.hypot(*(np.roll(xy, -1, axis=0) - xy).T)
    spacing = float(np.median(seg))
    lo, hi = SPACING_RANGE_M
    if not lo <= spacing <= hi:
        raise TrackFormatError(
            f"{where}: waypoints are {spacing:.3g} m apart (median; accepted {lo}-{hi} m, the "
            "shipped tracks ~0.4 m); check the units (mm? km?) or resample the centerline")
    length = float(seg.sum())
    if length < MIN_LENGTH_M:
        raise TrackFormatError(
            f"{where}: the lap is {length:.3g} m long (at least {MIN_LENGTH_M:g} m); check the "
            "units or the file")
    w = data[:, 2:4]
    if float(w.min()) < MIN_HALF_WIDTH_M or float(w.max()) > MAX_HALF_WIDTH_M:
        row = int(np.argmin(w.min(axis=1)) if float(w.min()) < MIN_HALF_WIDTH_M
                  else np.argmax(w.max(axis=1)))
        raise TrackFormatError(
            f"{where}: waypoint {row} has border distances right={w[row, 0]:.3g} m, left="
            f"{w[row, 1]:.3g} m (accepted {MIN_HALF_WIDTH_M}-{MAX_HALF_WIDTH_M:g} m each; the "
            "car is 0.3 m wide, the shipped tracks 1.1 m); check the width columns and units")


#: largest share of waypoints that may lie on another part of the lap (within the track's
#: half-width, more than :data:`MIN_LENGTH_M` further along it); a there-and-back line has ~1
MAX_DOUBLED_FRACTION = 0.5


def check_not_doubled_back(data: np.ndarray, where: str | os.PathLike) -> None:
    """Refuses a centerline that runs back over itself (a there-and-back line: no area).

    Such a file loads as a "loop" whose progress and cross-track error are ambiguous along
    its whole length (the car is on both legs at once). A waypoint counts as doubled when
    another waypoint more than :data:`MIN_LENGTH_M` away along the lap lies within its
    half-width; a crossing (a figure eight) or a hairpin doubles only a few.

    Raises:
        TrackFormatError: more than :data:`MAX_DOUBLED_FRACTION` of the waypoints are doubled.

    Examples:
        >>> x = np.r_[np.linspace(0, 50, 100, endpoint=False), np.linspace(50, 0, 100, endpoint=False)]
        >>> line = np.c_[x, np.r_[np.zeros(100), np.full(100, 1e-6)], np.ones(200), np.ones(200)]
        >>> check_not_doubled_back(line, "line.csv")
        Traceback (most recent call last):
        ...
        torchrl_warmstart.problems.path_tracking.tracks.io.TrackFormatError: line.csv: the centerline runs back over itself ...
    """
    from scipy.spatial import cKDTree

    xy = data[:, :2]
    seg = np.hypot(*(np.roll(xy, -1, axis=0) - xy).T)
    s = np.r_[0.0, np.cumsum(seg)[:-1]]
    lap = float(seg.sum())
    radius = float(np.median(np.minimum(data[:, 2], data[:, 3])))
    pairs = cKDTree(xy).query_pairs(radius, output_type="ndarray")
    if len(pairs) == 0:
        return
    d = np.abs(s[pairs[:, 0]] - s[pairs[:, 1]])
    far = pairs[np.minimum(d, lap - d) > MIN_LENGTH_M]
    share = len(np.unique(far)) / len(xy)
    if share > MAX_DOUBLED_FRACTION:
        area = 0.5 * abs(float(np.dot(xy[:, 0], np.roll(xy[:, 1], -1))
                               - np.dot(xy[:, 1], np.roll(xy[:, 0], -1))))
        raise TrackFormatError(
            f"{where}: the centerline runs back over itself along {share:.0%} of the lap (it "
            f"encloses {area:.3g} m^2 for a {lap:.0f} m lap: a there-and-back line, not a "
            "loop), so progress and cross-track error are ambiguous everywhere; a track file "
            "is one closed loop around the circuit (check for a duplicated, reversed block "
            "of rows)")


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
            too few points, coincident consecutive waypoints, a gap (an open centerline
            whose last point is far from its first, or missing rows), or a geometry no
            vehicle drives (:func:`check_track_geometry`: scale, spacing, size, width).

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
    check_track_geometry(data, path)
    spacing = float(np.median(seg))
    if np.any(seg > MAX_GAP_RATIO * spacing):
        bad = int(np.argmax(seg))
        where = ("the last waypoint is that far from the first: the centerline is not a "
                 "closed loop" if bad == len(data) - 1 else "rows are missing there")
        raise TrackFormatError(
            f"{path}: a {seg[bad]:.2f} m gap between waypoints {bad} and "
            f"{(bad + 1) % len(data)} (median spacing {spacing:.2f} m); {where}. A track file "
            "must describe a closed loop with evenly spaced waypoints")
    check_not_doubled_back(data, path)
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
