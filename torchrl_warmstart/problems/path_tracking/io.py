"""Path tracking without TorchRL: the policy's observation and the MPC query from a state.

:func:`frame_observation` is the one compiled call behind both: it projects the car onto
the centerline (a local window around the last segment, or the whole track), writes the
float32 observation of
:class:`~torchrl_warmstart.problems.path_tracking.env.PathTrackingEnv` (which calls it
too) and returns the track frame. :class:`PathTrackingIO` gives the observation and the
solver's :class:`~torchrl_warmstart.problems.path_tracking.query.PathTrackingQuery` to a
deployed :class:`~torchrl_warmstart.mpc.controller.WarmStartedMPC`, sharing that work
between ``observe`` and ``query``. :func:`path_tracking_observation` is the plain numpy
reference the compiled call is tested against.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery
from torchrl_warmstart.problems.path_tracking.tracks.geometry import track_errors_window
from torchrl_warmstart.problems.path_tracking.tracks.track import Track, TrackFrame

__all__ = ["path_tracking_observation", "frame_observation", "PathTrackingIO", "FRAME_WINDOW"]

#: half-width (segments) of the local projection search around the last segment
FRAME_WINDOW = 24


def path_tracking_observation(track: Track, state: np.ndarray, frame: TrackFrame,
                              last_control: np.ndarray, offsets: np.ndarray,
                              out: np.ndarray | None = None) -> np.ndarray:
    """``[xte, heading_error, v, last_steer, last_throttle, (x_i, y_i)...]`` (float64).

    ``(x_i, y_i)`` are the centerline points ``offsets`` (m) ahead of the car's projection,
    in the vehicle frame (x forward, y left). The numpy reference of
    :func:`frame_observation` (same values, cast to float32 there).

    Examples:
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> track = generate_track(0)
        >>> state = np.r_[track.pose_at(0.0), 5.0]
        >>> obs = path_tracking_observation(track, state, track.frame(state), np.zeros(2),
        ...                                 0.5 * np.arange(1, 11))
        >>> obs.shape, bool(abs(obs[6]) < 0.1)  # the first point lies ahead, not aside
        ((25,), True)
    """
    n = offsets.shape[0]
    out = np.empty(5 + 2 * n) if out is None else out
    x, y, yaw, v = state[0], state[1], state[2], state[3]
    pts = track.points_at(frame.s + offsets)
    px = pts[:, 0] - x
    py = pts[:, 1] - y
    c, s = math.cos(yaw), math.sin(yaw)
    out[0] = frame.xte
    out[1] = frame.heading_error
    out[2] = v
    out[3] = last_control[0]
    out[4] = last_control[1]
    out[5::2] = c * px + s * py
    out[6::2] = -s * px + c * py
    return out


@numba.njit(cache=True)
def _frame_observation(state, last_control, has_hint, hint, window, xy, seg_d, seg_inv_len2,
                       seg_heading, w_left, w_right, s_start, seg_len, length, offsets, out):
    n = xy.shape[0]
    if not has_hint:
        start, count = 0, n
    else:
        start, count = hint - window, 2 * window + 1
    x = state[0]
    y = state[1]
    yaw = state[2]
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)
            and math.isfinite(state[3])):
        return -1, 0.0, 0.0, 0.0, 0.0, True
    xte, eth, seg, t = track_errors_window(x, y, yaw, xy, seg_d, seg_inv_len2, seg_heading,
                                           start, count)
    nxt = (seg + 1) % n
    w_l = (1 - t) * w_left[seg] + t * w_left[nxt]
    w_r = (1 - t) * w_right[seg] + t * w_right[nxt]
    off = xte > w_l or -xte > w_r
    s = s_start[seg] + t * seg_len[seg]
    if out.shape[0] > 0:
        c = math.cos(yaw)
        sn = math.sin(yaw)
        out[0] = xte
        out[1] = eth
        out[2] = state[3]
        out[3] = last_control[0]
        out[4] = last_control[1]
        for i in range(offsets.shape[0]):
            si = np.mod(s + offsets[i], length)
            k = np.searchsorted(s_start, si, side="right") - 1
            tk = (si - s_start[k]) / seg_len[k]
            px = (xy[k, 0] + tk * seg_d[k, 0]) - x
            py = (xy[k, 1] + tk * seg_d[k, 1]) - y
            out[5 + 2 * i] = c * px + sn * py
            out[6 + 2 * i] = (-sn) * px + c * py
    return seg, t, s, xte, eth, off


def frame_observation(track: Track, state: np.ndarray, last_control: np.ndarray,
                      offsets: np.ndarray, out: np.ndarray, hint: int | None = None,
                      window: int = FRAME_WINDOW) -> tuple:
    """The track frame of ``state`` and its observation written into ``out``, in one call.

    The same values as :meth:`Track.frame <torchrl_warmstart.problems.path_tracking.tracks.
    track.Track.frame>` and :func:`path_tracking_observation` (bit for bit: the same IEEE
    operations, compiled), without their Python objects and temporaries.

    Args:
        track: the track.
        state: ``(x, y, yaw, v)`` float64.
        last_control: ``(steer, throttle)`` float64.
        offsets: look-ahead distances (m), float64.
        out: the observation buffer (``5 + 2 len(offsets)``, float32 or float64; an empty
            array computes the frame only).
        hint: the segment to search around (``None``: the whole track).
        window: half-width of that search, in segments.

    Returns:
        ``(segment, t, s, xte, heading_error, off_track)``; ``segment`` is -1 for a state
        with a NaN/inf entry (nothing else is computed then).

    Examples:
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> track = generate_track(0)
        >>> state = np.r_[track.pose_at(0.0), 5.0]
        >>> out = np.empty(25, dtype=np.float32)
        >>> seg, t, s, xte, eth, off = frame_observation(track, state, np.zeros(2),
        ...                                              0.5 * np.arange(1, 11), out)
        >>> ref = path_tracking_observation(track, state, track.frame(state), np.zeros(2),
        ...                                 0.5 * np.arange(1, 11)).astype(np.float32)
        >>> seg == track.frame(state).segment, bool(np.array_equal(out, ref))
        (True, True)
    """
    return _frame_observation(state, last_control, hint is not None,
                              0 if hint is None else int(hint),
                              int(window), track.xy, track.seg_d, track.seg_inv_len2,
                              track.seg_heading, track.w_left, track.w_right, track.s_start,
                              track.seg_len, track.length, offsets, out)


class PathTrackingIO:
    """The path-tracking :class:`~torchrl_warmstart.mpc.controller.ControllerIO`.

    Keeps the car's track segment between steps (a local projection search, as the env).
    ``observe`` and ``query`` of one state share one compiled call
    (:func:`frame_observation`); the observation is written into a buffer allocated once
    (copy it if you keep it across steps).

    Args:
        lookahead_points: centerline points in the observation (the env's).
        lookahead_spacing: their spacing (m).
        track: the track (or give it to :meth:`reset`).
        max_offset: a state farther than this (m) from the centerline is refused (a wrong
            frame or a lost car, not a control problem).

    Examples:
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> io = PathTrackingIO(track=generate_track(0))
        >>> state = np.r_[io.track.pose_at(0.0), 5.0]
        >>> io.observe(state, np.zeros(2)).shape, io.query(state, np.zeros(2)).segment
        ((25,), 0)
    """

    #: the plant state's length ``(x, y, yaw, v)``
    state_dim = 4

    def __init__(self, lookahead_points: int = 10, lookahead_spacing: float = 0.5,
                 track: Track | None = None, max_offset: float = 50.0) -> None:
        self.max_offset = float(max_offset)
        self.offsets = float(lookahead_spacing) * np.arange(1, int(lookahead_points) + 1)
        self.track = track
        self.segment: int | None = None
        self._obs = np.empty(5 + 2 * self.offsets.shape[0], dtype=np.float32)
        self._none = np.empty(0, dtype=np.float32)
        self._state = np.full(4, np.nan)
        self._last = np.full(2, np.nan)
        self._have_obs = False
        self._hint: int | None = None

    def reset(self, scene: Track) -> None:
        self.track = scene
        self.segment = None
        self._state[:] = np.nan
        self._have_obs = False

    def _update(self, state: np.ndarray, last_control: np.ndarray, want_obs: bool) -> None:
        """The frame (and, ``want_obs``, the observation) of ``state``, once per state."""
        if self.track is None:
            raise RuntimeError("PathTrackingIO has no track: call reset(track) (or "
                               "WarmStartedMPC.reset(track)) before the first step")
        cached = self._state
        same = state[0] == cached[0] and state[1] == cached[1] and state[2] == cached[2]
        if same:
            if not want_obs or (self._have_obs and state[3] == cached[3]
                                and last_control[0] == self._last[0]
                                and last_control[1] == self._last[1]):
                return
            hint = self._hint  # the same search as the first time this state was seen
        else:
            hint = self.segment
        seg, _t, _s, xte, _e, _off = frame_observation(
            self.track, state, last_control, self.offsets, self._obs if want_obs else self._none,
            hint)
        if seg < 0:
            raise ValueError(f"state {np.asarray(state).tolist()} has NaN/inf entries; the state "
                             "estimate diverged (check the sensors / estimator)")
        if abs(xte) > self.max_offset:
            raise ValueError(
                f"state {np.asarray(state).tolist()} is {abs(xte):.3g} m from the centerline of "
                f"track {self.track.name!r} (more than max_offset={self.max_offset:g} m): wrong "
                "track or coordinate frame, or a car that left the track; call reset(track) for a "
                "new episode")
        self._hint = hint
        self.segment = int(seg)
        cached[:] = state[:4]
        self._last[:] = last_control[:2]
        self._have_obs = want_obs

    def frame(self, state: np.ndarray) -> TrackFrame:
        """The track frame of ``state`` (a fresh projection around the kept segment)."""
        seg, t, s, xte, eth, off = frame_observation(self.track, state, np.zeros(2),
                                                     self.offsets, self._none, self.segment)
        return TrackFrame(int(seg), float(t), float(s), float(xte), float(eth), bool(off))

    def observe(self, state: np.ndarray, last_control: np.ndarray) -> np.ndarray:
        self._update(state, last_control, True)
        return self._obs

    def query(self, state: np.ndarray, last_control: np.ndarray) -> PathTrackingQuery:
        self._update(state, last_control, False)
        return PathTrackingQuery(self.track, np.array(state, dtype=np.float64),
                                 np.array(last_control, dtype=np.float64), self.segment)
