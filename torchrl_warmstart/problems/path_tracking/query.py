"""Problem instances handed from an environment to a solver (plain data, no TorchRL)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from torchrl_warmstart.problems.path_tracking.tracks.track import Track

__all__ = ["PathTrackingQuery"]


@dataclass
class PathTrackingQuery:
    """One path-tracking MPC problem: the track, the measured state, the last control.

    Attributes:
        track: the reference track.
        state: ``(x, y, yaw, v)`` float64.
        last_control: ``(steer, throttle)`` applied at the previous step (the first
            control difference of the cost is taken against it).
        segment: the track segment closest to ``state`` (``None``: search the track).
        stop_target: the cost attainable at this state, for a per-state stop rule
            (:class:`~torchrl_warmstart.mpc.stop.NearTarget`); ``None``: none given.
    """

    track: Track
    state: np.ndarray
    last_control: np.ndarray
    segment: int | None = None
    stop_target: float | None = None
