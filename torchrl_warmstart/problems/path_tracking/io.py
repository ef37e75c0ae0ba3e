"""Path tracking without TorchRL: the policy's observation and the MPC query from a state.

:func:`path_tracking_observation` is the observation of
:class:`~torchrl_warmstart.problems.path_tracking.env.PathTrackingEnv` (which calls it), and
:class:`PathTrackingIO` gives it, with the solver's
:class:`~torchrl_warmstart.problems.path_tracking.query.PathTrackingQuery`, to a deployed
:class:`~torchrl_warmstart.mpc.controller.WarmStartedMPC`.
"""
from __future__ import annotations

import math

import numpy as np

from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery
from torchrl_warmstart.problems.path_tracking.tracks.track import Track, TrackFrame

__all__ = ["path_tracking_observation", "PathTrackingIO"]


def path_tracking_observation(track: Track, state: np.ndarray, frame: TrackFrame,
                              last_control: np.ndarray, offsets: np.ndarray,
                              out: np.ndarray | None = None) -> np.ndarray:
    """``[xte, heading_error, v, last_steer, last_throttle, (x_i, y_i)...]`` (float64).

    ``(x_i, y_i)`` are the centerline points ``offsets`` (m) ahead of the car's projection,
    in the vehicle frame (x forward, y left).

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


class PathTrackingIO:
    """The path-tracking :class:`~torchrl_warmstart.mpc.controller.ControllerIO`.

    Keeps the car's track segment between steps (a local projection search, as the env).

    Args:
        lookahead_points: centerline points in the observation (the env's).
        lookahead_spacing: their spacing (m).
        track: the track (or give it to :meth:`reset`).

    Examples:
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> io = PathTrackingIO(track=generate_track(0))
        >>> state = np.r_[io.track.pose_at(0.0), 5.0]
        >>> io.observe(state, np.zeros(2)).shape, io.query(state, np.zeros(2)).segment
        ((25,), 0)
    """

    def __init__(self, lookahead_points: int = 10, lookahead_spacing: float = 0.5,
                 track: Track | None = None) -> None:
        self.offsets = float(lookahead_spacing) * np.arange(1, int(lookahead_points) + 1)
        self.track = track
        self.segment: int | None = None
        self._key = None
        self._frame: TrackFrame | None = None

    def reset(self, scene: Track) -> None:
        self.track = scene
        self.segment = None
        self._key = None

    def frame(self, state: np.ndarray) -> TrackFrame:
        """The track frame of ``state`` (computed once per state)."""
        key = (float(state[0]), float(state[1]), float(state[2]))
        if key != self._key:
            self._frame = self.track.frame(state, hint=self.segment)
            self.segment = self._frame.segment
            self._key = key
        return self._frame

    def observe(self, state: np.ndarray, last_control: np.ndarray) -> np.ndarray:
        obs = path_tracking_observation(self.track, state, self.frame(state), last_control,
                                        self.offsets)
        return obs.astype(np.float32)

    def query(self, state: np.ndarray, last_control: np.ndarray) -> PathTrackingQuery:
        return PathTrackingQuery(self.track, np.array(state, dtype=np.float64),
                                 np.array(last_control, dtype=np.float64),
                                 self.frame(state).segment)
