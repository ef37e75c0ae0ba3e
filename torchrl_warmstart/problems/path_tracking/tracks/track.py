"""The :class:`Track`: a closed centerline with widths, and its geometry queries."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from torchrl_warmstart.problems.path_tracking.tracks.geometry import (project_global,
                                                                      track_errors_window)

__all__ = ["Track", "TrackFrame"]


@dataclass(frozen=True)
class TrackFrame:
    """Where a pose sits relative to the track.

    Attributes:
        segment: index of the closest centerline segment.
        t: position along that segment in ``[0, 1]``.
        s: arc length of the closest point from the first waypoint (m).
        xte: signed cross-track error (m), positive to the left of the driving direction.
        heading_error: yaw minus the segment heading, wrapped to ``[-pi, pi)``.
        off_track: whether the point lies beyond the track's left/right width.
    """

    segment: int
    t: float
    s: float
    xte: float
    heading_error: float
    off_track: bool


@dataclass(frozen=True, eq=False)
class Track:
    """A closed race-track centerline (metres), as in the F1TENTH format.

    The loop is closed implicitly: segment ``i`` joins waypoint ``i`` to ``i + 1``
    and the last one joins the last waypoint back to the first.

    Args:
        name: track name.
        xy: ``(N, 2)`` waypoints.
        w_right: ``(N,)`` distance from the centerline to the right border.
        w_left: ``(N,)`` distance from the centerline to the left border.
        source: where it was loaded from (a path or ``"generated:<seed>"``).

    Examples:
        >>> th = np.linspace(0, 2 * np.pi, 200, endpoint=False)
        >>> circle = Track("circle", np.c_[10 * np.cos(th), 10 * np.sin(th)],
        ...                np.full(200, 1.1), np.full(200, 1.1))
        >>> round(circle.frame(np.array([11.0, 0.0, np.pi / 2])).xte, 3)
        -1.0
    """

    name: str
    xy: np.ndarray
    w_right: np.ndarray
    w_left: np.ndarray
    source: str = ""
    seg_d: np.ndarray = field(init=False, repr=False)
    seg_len: np.ndarray = field(init=False, repr=False)
    seg_inv_len2: np.ndarray = field(init=False, repr=False)
    seg_heading: np.ndarray = field(init=False, repr=False)
    s_start: np.ndarray = field(init=False, repr=False)
    length: float = field(init=False)

    def __post_init__(self) -> None:
        xy = np.ascontiguousarray(self.xy, dtype=np.float64)
        object.__setattr__(self, "xy", xy)
        object.__setattr__(self, "w_right", np.ascontiguousarray(self.w_right, dtype=np.float64))
        object.__setattr__(self, "w_left", np.ascontiguousarray(self.w_left, dtype=np.float64))
        d = np.roll(xy, -1, axis=0) - xy
        seg_len = np.hypot(d[:, 0], d[:, 1])
        if np.any(seg_len <= 1e-9):
            bad = int(np.flatnonzero(seg_len <= 1e-9)[0])
            raise ValueError(f"track {self.name!r}: waypoints {bad} and {(bad + 1) % len(xy)} "
                             "coincide (zero-length segment); remove the duplicate row")
        object.__setattr__(self, "seg_d", np.ascontiguousarray(d))
        object.__setattr__(self, "seg_len", seg_len)
        object.__setattr__(self, "seg_inv_len2", 1.0 / seg_len**2)
        object.__setattr__(self, "seg_heading", np.arctan2(d[:, 1], d[:, 0]))
        object.__setattr__(self, "s_start", np.concatenate([[0.0], np.cumsum(seg_len)[:-1]]))
        object.__setattr__(self, "length", float(seg_len.sum()))

    @property
    def num_points(self) -> int:
        """Number of waypoints (= number of segments)."""
        return self.xy.shape[0]

    @property
    def mean_spacing(self) -> float:
        """Mean waypoint spacing (m)."""
        return self.length / self.num_points

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Global projection of ``points[M, 2]``: ``(segment[M], t[M])``."""
        pts = np.ascontiguousarray(np.atleast_2d(points), dtype=np.float64)
        return project_global(pts, self.xy, self.seg_d, self.seg_inv_len2)

    def arc_length(self, segment: np.ndarray | int, t: np.ndarray | float) -> np.ndarray:
        """Arc length (m) of the point ``t`` along ``segment``."""
        return self.s_start[segment] + np.asarray(t) * self.seg_len[segment]

    def frame(self, pose: np.ndarray, hint: int | None = None, window: int = 24) -> TrackFrame:
        """Track-relative frame of ``pose = (x, y, yaw, ...)``.

        Args:
            pose: at least ``(x, y, yaw)``.
            hint: segment index near the pose; searches ``window`` segments around it
                instead of the whole track (a car moves ~0.2 m per step).
            window: half-width of the local search, in segments.
        """
        if hint is None:
            start, count = 0, self.num_points
        else:
            start, count = int(hint) - window, 2 * window + 1
        xte, eth, seg, t = track_errors_window(float(pose[0]), float(pose[1]), float(pose[2]),
                                               self.xy, self.seg_d, self.seg_inv_len2,
                                               self.seg_heading, start, count)
        nxt = (seg + 1) % self.num_points
        w_l = (1 - t) * self.w_left[seg] + t * self.w_left[nxt]
        w_r = (1 - t) * self.w_right[seg] + t * self.w_right[nxt]
        off = bool(xte > w_l or -xte > w_r)
        return TrackFrame(int(seg), float(t), float(self.arc_length(seg, t)), float(xte),
                          float(eth), off)

    def progress_delta(self, s_from: float, s_to: float) -> float:
        """Signed arc-length advance from ``s_from`` to ``s_to``, wrapping at the finish line."""
        d = (s_to - s_from) % self.length
        if d > 0.5 * self.length:
            d -= self.length
        return float(d)

    def points_at(self, s: np.ndarray) -> np.ndarray:
        """Centerline points at arc lengths ``s`` (wrapped), ``(M, 2)``."""
        s = np.mod(np.asarray(s, dtype=np.float64), self.length)
        seg = np.searchsorted(self.s_start, s, side="right") - 1
        t = (s - self.s_start[seg]) / self.seg_len[seg]
        return self.xy[seg] + t[:, None] * self.seg_d[seg]

    def pose_at(self, s: float) -> np.ndarray:
        """A pose ``(x, y, yaw)`` on the centerline at arc length ``s``, heading along the track."""
        p = self.points_at(np.array([s]))[0]
        seg = int(np.searchsorted(self.s_start, s % self.length, side="right") - 1)
        return np.array([p[0], p[1], self.seg_heading[seg]])

    def curvature_radius(self, half_window: int = 5) -> np.ndarray:
        """Radius of curvature per waypoint from the heading change over ``+-half_window`` points."""
        n = self.num_points
        idx = np.arange(n)
        ahead = (idx + half_window) % n
        behind = (idx - half_window) % n
        # sum of the per-vertex turns (each wrapped), so that a hairpin turning more than
        # pi within the window is not wrapped back to a gentle bend
        turn = (np.roll(self.seg_heading, -1) - self.seg_heading + np.pi) % (2 * np.pi) - np.pi
        cum = np.concatenate([[0.0], np.cumsum(np.concatenate([turn, turn]))])
        lo = (idx - half_window) % n  # turns between segments behind .. ahead, doubled loop
        dh = cum[lo + 2 * half_window] - cum[lo]
        ds = (self.s_start[ahead] - self.s_start[behind]) % self.length
        with np.errstate(divide="ignore"):
            return np.where(np.abs(dh) > 1e-12, ds / np.abs(dh), np.inf)
