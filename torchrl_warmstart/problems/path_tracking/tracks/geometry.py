"""Numba kernels for race-track geometry: projection onto the centerline polyline.

Every query projects onto the polyline *segments* (not the nearest waypoint vertex):
waypoints are ~0.4 m apart, so a vertex distance would report ~0.1 m of error on a
car driving exactly on the centerline.
"""
from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["project_window", "project_global", "track_errors_window"]


@numba.njit(cache=True, inline="always")
def _project_segment(px, py, ax, ay, dx, dy, inv_len2):
    t = ((px - ax) * dx + (py - ay) * dy) * inv_len2
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    qx = ax + t * dx - px
    qy = ay + t * dy - py
    return t, qx * qx + qy * qy


@numba.njit(cache=True)
def project_window(px: float, py: float, xy: np.ndarray, seg_d: np.ndarray,
                   seg_inv_len2: np.ndarray, start: int, count: int):
    """Closest point on segments ``start .. start+count-1`` (indices wrap around).

    Returns ``(segment_index, t, squared_distance)``.
    """
    n = xy.shape[0]
    best_i = 0
    best_t = 0.0
    best_d2 = 1e300
    for j in range(count):
        i = (start + j) % n
        if i < 0:
            i += n
        t, d2 = _project_segment(px, py, xy[i, 0], xy[i, 1], seg_d[i, 0], seg_d[i, 1],
                                 seg_inv_len2[i])
        if d2 < best_d2:
            best_d2 = d2
            best_i = i
            best_t = t
    return best_i, best_t, best_d2


@numba.njit(cache=True)
def project_global(points: np.ndarray, xy: np.ndarray, seg_d: np.ndarray,
                   seg_inv_len2: np.ndarray):
    """Projects each of ``points[M, 2]`` onto the whole polyline.

    Returns ``(segment_index[M], t[M])``.
    """
    m = points.shape[0]
    n = xy.shape[0]
    idx = np.empty(m, dtype=np.int64)
    ts = np.empty(m, dtype=np.float64)
    for k in range(m):
        i, t, _ = project_window(points[k, 0], points[k, 1], xy, seg_d, seg_inv_len2, 0, n)
        idx[k] = i
        ts[k] = t
    return idx, ts


@numba.njit(cache=True)
def track_errors_window(px: float, py: float, yaw: float, xy: np.ndarray, seg_d: np.ndarray,
                        seg_inv_len2: np.ndarray, seg_heading: np.ndarray, start: int,
                        count: int):
    """Signed cross-track error (left positive) and heading error near segment ``start``.

    Returns ``(xte, heading_error, segment_index, t)``.
    """
    i, t, _ = project_window(px, py, xy, seg_d, seg_inv_len2, start, count)
    dx = seg_d[i, 0]
    dy = seg_d[i, 1]
    inv_len = math.sqrt(seg_inv_len2[i])
    ax = xy[i, 0] + t * dx
    ay = xy[i, 1] + t * dy
    xte = (dx * (py - ay) - dy * (px - ax)) * inv_len
    eth = yaw - seg_heading[i]
    eth = (eth + math.pi) % (2.0 * math.pi) - math.pi
    return xte, eth, i, t
