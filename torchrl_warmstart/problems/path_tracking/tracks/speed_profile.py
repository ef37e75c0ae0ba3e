"""A curvature-limited speed reference along a track (one speed per waypoint).

The kinematic bicycle has no grip limit, so nothing in the model slows the car into a
hairpin; a constant reference speed makes the MPC arrive at a 1.4 m hairpin at 9-10 m/s,
where the 25-step horizon (0.5 s, 5 m) sees the corner too late for a local solver to
find the full-lock plan. This module turns the centerline into the classic racing-line
speed reference: the corner speed ``sqrt(a_lat_max * R)`` capped at ``v_max``, then a
backward pass so that the reference never asks for more deceleration than ``a_brake``
(it starts slowing *before* the corner, beyond the horizon), and a forward pass so that
it never asks for more acceleration than ``a_accel``. The MPC cost reads it by segment.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from torchrl_warmstart.problems.path_tracking.tracks.track import Track

__all__ = ["speed_profile", "SpeedProfile"]


def _limit_rate(v: np.ndarray, ds: np.ndarray, accel: float, reverse: bool) -> np.ndarray:
    """``v[i] <= sqrt(v[j]^2 + 2 accel ds)`` for each neighbour ``j`` on a closed loop."""
    n = len(v)
    out = v.copy()
    order = range(2 * n - 1, -1, -1) if reverse else range(2 * n)  # two laps: the loop wraps
    for k in order:
        i = k % n
        if reverse:  # braking: waypoint i is limited by i + 1 ahead of it
            j = (i + 1) % n
            lim = math.sqrt(out[j] ** 2 + 2.0 * accel * ds[i])
        else:  # acceleration: waypoint i is limited by i - 1 behind it
            j = (i - 1) % n
            lim = math.sqrt(out[j] ** 2 + 2.0 * accel * ds[j])
        if lim < out[i]:
            out[i] = lim
    return out


def speed_profile(track: Track, v_max: float, a_lat_max: float, a_brake: float,
                  a_accel: float | None = None, v_floor: float = 0.5,
                  half_window: int = 3) -> np.ndarray:
    """Reference speed (m/s) at every waypoint of ``track``.

    Args:
        track: the reference track.
        v_max: the speed cap (m/s).
        a_lat_max: lateral acceleration allowed in corners (m/s^2): ``v <= sqrt(a_lat_max R)``.
        a_brake: deceleration the reference may ask for ahead of a corner (m/s^2); at most
            the throttle bound, less leaves the solver margin.
        a_accel: acceleration allowed out of a corner (m/s^2); ``None``: no limit.
        v_floor: lowest reference (m/s), so that a kink in the centerline never asks the
            car to stop.
        half_window: curvature estimated over ``+-half_window`` waypoints
            (:meth:`Track.curvature_radius`); small values see the tight apex.

    Returns:
        ``(N,)`` float64, ``v_floor <= v <= v_max``.

    Examples:
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> t = generate_track(0)
        >>> v = speed_profile(t, v_max=10.0, a_lat_max=20.0, a_brake=4.0)
        >>> v.shape == (t.num_points,), bool(v.max() <= 10.0), bool(v.min() < 10.0)
        (True, True, True)
    """
    if a_lat_max <= 0 or a_brake <= 0 or (a_accel is not None and a_accel <= 0):
        raise ValueError(f"speed_profile needs positive accelerations, got a_lat_max={a_lat_max}, "
                         f"a_brake={a_brake}, a_accel={a_accel}")
    radius = track.curvature_radius(half_window)
    v = np.minimum(float(v_max), np.sqrt(float(a_lat_max) * radius))
    v = np.maximum(v, float(v_floor))
    v = _limit_rate(v, track.seg_len, float(a_brake), reverse=True)
    if a_accel is not None:
        v = _limit_rate(v, track.seg_len, float(a_accel), reverse=False)
    return np.ascontiguousarray(np.clip(v, float(v_floor), float(v_max)), dtype=np.float64)


@dataclass(frozen=True)
class SpeedProfile:
    """The parameters of :func:`speed_profile`, as a config group builds them.

    Calling it on a track gives the per-waypoint reference (cached per track object is the
    caller's job: the cost computes it once per track).

    Examples:
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> v = SpeedProfile(a_lat_max=5.0, a_brake=4.0)(generate_track(0), v_max=10.0)
        >>> bool(v.min() >= 0.5 and v.max() <= 10.0)
        True
    """

    a_lat_max: float = 5.0
    a_brake: float = 4.0
    a_accel: float | None = None
    v_floor: float = 0.5
    half_window: int = 3

    def __call__(self, track: Track, v_max: float) -> np.ndarray:
        return speed_profile(track, v_max, self.a_lat_max, self.a_brake, self.a_accel,
                             self.v_floor, self.half_window)
