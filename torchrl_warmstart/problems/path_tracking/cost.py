"""MPC cost kernels (numba): the path-tracking objective of the paper.

The hot loop (one cost evaluation) is a single compiled call that allocates nothing:
it rolls the noise-free bicycle over the horizon and projects every predicted
position onto a small window of centerline segments that advances with the plan.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from torchrl_warmstart.problems.path_tracking.tracks.geometry import track_errors_window
from torchrl_warmstart.problems.path_tracking.tracks.speed_profile import SpeedProfile
from torchrl_warmstart.problems.path_tracking.tracks.track import Track
from torchrl_warmstart.problems.vehicle.dynamics import BicycleParams

__all__ = ["CostWeights", "path_tracking_cost", "path_tracking_cost_reference", "PathTrackingCost",
           "PathTrackingObjective", "CostQuery", "CTX_SIZE"]


@dataclass(frozen=True)
class CostWeights:
    """Weights of the path-tracking cost, per horizon step.

    ``w_xte xte^2 + w_heading eth^2 + w_speed (v - v_ref)^2 + w_steer_rate dsteer^2
    + w_throttle_rate dthrottle^2``.

    Defaults (see ``conf/solver/cobyla.yaml``): cross-track error dominates (a 5 cm
    error costs as much as 0.5 m/s of speed deficit); heading error keeps the plan
    parallel to the centerline; the speed term is small so that the car slows into
    corners rather than leaving the track; the steering-rate term smooths the plan and
    penalizes a guess whose first steer jumps away from the last applied one.
    """

    xte: float = 10.0
    heading: float = 1.0
    speed: float = 0.01
    steer_rate: float = 1.0
    throttle_rate: float = 0.001

    def as_array(self) -> np.ndarray:
        """Weights as float64 in kernel order."""
        return np.array([self.xte, self.heading, self.speed, self.steer_rate,
                         self.throttle_rate], dtype=np.float64)


# ctx layout: state(4) last_u(2) u_scale(2) params(4: L, dt, v_min, v_max) weights(5)
#             v_ref(1) search_back(1) search_fwd(1)
CTX_SIZE = 20


@numba.njit(cache=True)
def path_tracking_cost(z: np.ndarray, ctx: np.ndarray, seg0: int, xy: np.ndarray,
                       seg_d: np.ndarray, seg_inv_len2: np.ndarray, seg_heading: np.ndarray,
                       v_ref_seg: np.ndarray):
    """Cost of the normalized plan ``z`` (``2H``, entries clipped to ``[-1, 1]``).

    Controls are ``u_k = clip(z_k, -1, 1) * u_scale`` (the clip replaces bound
    constraints, which COBYLA handles far more slowly). The speed term compares the plan's
    speed with the reference of the segment it is on (``v_ref_seg``: constant, or a
    curvature-limited
    :func:`~torchrl_warmstart.problems.path_tracking.tracks.speed_profile.speed_profile`).

    Returns ``(cost, accumulated_abs_xte)``.
    """
    x = ctx[0]
    y = ctx[1]
    yaw = ctx[2]
    v = ctx[3]
    prev_s = ctx[4]
    prev_t = ctx[5]
    s_scale = ctx[6]
    t_scale = ctx[7]
    wheelbase = ctx[8]
    dt = ctx[9]
    v_min = ctx[10]
    v_max = ctx[11]
    w0 = ctx[12]
    w1 = ctx[13]
    w2 = ctx[14]
    w3 = ctx[15]
    w4 = ctx[16]
    back = int(ctx[18])
    count = back + int(ctx[19]) + 1
    horizon = z.shape[0] // 2
    seg = seg0
    cost = 0.0
    acc = 0.0
    for k in range(horizon):
        zs = min(max(z[2 * k], -1.0), 1.0)
        zt = min(max(z[2 * k + 1], -1.0), 1.0)
        steer = zs * s_scale
        thr = zt * t_scale
        x = x + v * math.cos(yaw) * dt
        y = y + v * math.sin(yaw) * dt
        yaw = yaw + v / wheelbase * math.tan(steer) * dt
        v = min(max(v + thr * dt, v_min), v_max)
        xte, eth, seg, _t = track_errors_window(x, y, yaw, xy, seg_d, seg_inv_len2,
                                                seg_heading, seg - back, count)
        ds = steer - prev_s
        dth = thr - prev_t
        dv = v - v_ref_seg[seg]
        cost += w0 * xte * xte + w1 * eth * eth + w2 * dv * dv + w3 * ds * ds + w4 * dth * dth
        acc += abs(xte)
        prev_s = steer
        prev_t = thr
    return cost, acc


class PathTrackingCost:
    """The path-tracking MPC objective for one track, as a reusable callable.

    Args:
        track: the reference track.
        horizon: number of control steps ``H``.
        steer_max: steering bound (rad); controls are ``[-steer_max, steer_max]``.
        throttle_max: acceleration bound (m/s^2).
        weights: cost weights.
        params: vehicle parameters.
        v_ref: reference speed (m/s).
        search_back: segments searched behind the previous projection per step.
        search_fwd: segments searched ahead of it.

    Examples:
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> cost = PathTrackingCost(generate_track(0))
        >>> q = cost.query(np.r_[cost.track.pose_at(0.0), 10.0], np.zeros(2))
        >>> c, acc = cost.evaluate(q, np.zeros((25, 2)))
        >>> c > 0
        True
    """

    def __init__(self, track: Track, horizon: int = 25, steer_max: float = 1.2,
                 throttle_max: float = 5.0, weights: CostWeights = CostWeights(),
                 params: BicycleParams = BicycleParams(), v_ref: float = 10.0,
                 search_back: int = 2, search_fwd: int = 4,
                 speed_profile: SpeedProfile | None = None) -> None:
        self.track = track
        self.horizon = int(horizon)
        self.u_scale = np.array([steer_max, throttle_max], dtype=np.float64)
        self.weights = weights
        self.params = params
        self.v_ref = float(v_ref)
        #: the speed reference of every segment (constant without a speed profile)
        self.v_ref_seg = np.ascontiguousarray(
            speed_profile(track, min(params.v_max, self.v_ref)) if speed_profile is not None
            else np.full(track.num_points, self.v_ref), dtype=np.float64)
        # the plan moves at most v_max * dt per step; the window must cover that
        max_step = params.v_max * params.dt
        fwd = max(int(search_fwd), int(math.ceil(max_step / track.seg_len.min())) + 1)
        self._static = np.concatenate([self.u_scale, params.as_array(), weights.as_array(),
                                       [self.v_ref, float(search_back), float(fwd)]])

    def query(self, state: np.ndarray, last_control: np.ndarray, segment: int | None = None
              ) -> "CostQuery":
        """Binds a vehicle state, the control applied last and its track segment."""
        if segment is None:
            segment = self.track.frame(state).segment
        ctx = np.empty(CTX_SIZE, dtype=np.float64)
        ctx[0:4] = state[:4]
        ctx[4:6] = last_control
        ctx[6:] = self._static
        return CostQuery(self, ctx, int(segment))

    def evaluate(self, query: "CostQuery", controls: np.ndarray) -> tuple[float, float]:
        """``(cost, accumulated |xte|)`` of a ``(H, 2)`` plan in physical units."""
        z = np.ascontiguousarray(np.asarray(controls, dtype=np.float64) / self.u_scale).ravel()
        return query(z)


@dataclass
class CostQuery:
    """A :class:`PathTrackingCost` bound to one state: ``query(z) -> (cost, acc_xte)``."""

    cost: PathTrackingCost
    ctx: np.ndarray
    segment: int

    def kernel_args(self) -> tuple:
        """``(kernel, args)`` such that ``kernel(z, *args)`` is this query's cost (hot loop)."""
        t = self.cost.track
        return path_tracking_cost, (self.ctx, self.segment, t.xy, t.seg_d, t.seg_inv_len2,
                                    t.seg_heading, self.cost.v_ref_seg)

    def __call__(self, z: np.ndarray) -> tuple[float, float]:
        kernel, args = self.kernel_args()
        return kernel(z, *args)


class PathTrackingObjective:
    """The path-tracking MPC problem as a solver objective (see :class:`~torchrl_warmstart.mpc.objective.Objective`).

    Binds a :class:`~torchrl_warmstart.problems.path_tracking.query.PathTrackingQuery` (track,
    state, last
    control, segment) to :func:`path_tracking_cost`; one :class:`PathTrackingCost` is
    cached per track. The quality is the plan's accumulated |xte| (m).

    Args:
        horizon: number of control steps ``H``.
        steer_max: steering bound (rad).
        throttle_max: acceleration bound (m/s^2).
        weights: cost weights (a :class:`CostWeights` or a dict of its fields).
        params: the MPC's internal (noise-free) vehicle model.
        v_ref: reference speed (m/s); with ``speed_profile`` its cap.
        speed_profile: a curvature-limited speed reference along the track (a
            :class:`~torchrl_warmstart.problems.path_tracking.tracks.speed_profile.SpeedProfile`
            or a dict of its
            fields); ``None``: ``v_ref`` everywhere (the paper's cost).

    Examples:
        >>> from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> track = generate_track(0)
        >>> obj = PathTrackingObjective()
        >>> q = PathTrackingQuery(track, np.r_[track.pose_at(0.0), 10.0], np.zeros(2))
        >>> kernel, args = obj.bind(q)
        >>> cost, acc_xte = kernel(np.zeros(50), *args)
        >>> bool(cost > 0 and acc_xte >= 0)
        True
    """

    control_dim = 2

    def __init__(self, horizon: int = 25, steer_max: float = 1.2, throttle_max: float = 5.0,
                 weights: CostWeights | dict = CostWeights(),
                 params: BicycleParams = BicycleParams(), v_ref: float = 10.0,
                 speed_profile: SpeedProfile | dict | None = None) -> None:
        if isinstance(weights, dict):
            weights = CostWeights(**weights)
        if isinstance(speed_profile, dict):
            speed_profile = SpeedProfile(**speed_profile)
        self.horizon = int(horizon)
        self.u_scale = np.array([steer_max, throttle_max], dtype=np.float64)
        self.cost_kwargs = dict(horizon=self.horizon, steer_max=float(steer_max),
                                throttle_max=float(throttle_max), weights=weights,
                                params=params, v_ref=float(v_ref), speed_profile=speed_profile)
        self._costs: dict[int, PathTrackingCost] = {}
        self._bound: dict[int, tuple] = {}

    def cost_for(self, track: Track) -> PathTrackingCost:
        """The (cached) cost object of ``track``."""
        cost = self._costs.get(id(track))
        if cost is None or cost.track is not track:
            cost = PathTrackingCost(track, **self.cost_kwargs)
            self._costs[id(track)] = cost
        return cost

    def bind(self, query) -> tuple:
        """``(kernel, args)`` of ``query``: ``kernel(z, *args) -> (cost, accumulated |xte|)``."""
        track = query.track
        hit = self._bound.get(id(track))
        if hit is None or hit[0] is not track:
            cost = self.cost_for(track)
            hit = self._bound[id(track)] = (track, cost._static, (
                track.xy, track.seg_d, track.seg_inv_len2, track.seg_heading, cost.v_ref_seg))
        segment = query.segment
        if segment is None:
            segment = track.frame(query.state).segment
        ctx = np.empty(CTX_SIZE, dtype=np.float64)
        _fill_ctx(ctx, query.state, query.last_control, hit[1])
        return path_tracking_cost, (ctx, int(segment), *hit[2])


@numba.njit(cache=True)
def _fill_ctx(ctx, state, last_control, static):
    for i in range(4):
        ctx[i] = state[i]
    ctx[4] = last_control[0]
    ctx[5] = last_control[1]
    for i in range(static.shape[0]):
        ctx[6 + i] = static[i]


def path_tracking_cost_reference(controls: np.ndarray, state: np.ndarray, last_control: np.ndarray,
                                 track: Track, weights: CostWeights = CostWeights(),
                                 params: BicycleParams = BicycleParams(), v_ref: float = 10.0,
                                 v_ref_seg: np.ndarray | None = None) -> tuple[float, float]:
    """Plain numpy version of :func:`path_tracking_cost` (global projection), for checks.

    Slow (a full-track projection per horizon step); the numba kernel must agree with it.
    """
    from torchrl_warmstart.problems.vehicle.dynamics import bicycle_rollout_np

    traj = bicycle_rollout_np(state, controls, params)
    cost = 0.0
    acc = 0.0
    prev = np.asarray(last_control, dtype=np.float64)
    for k, s in enumerate(traj):
        f = track.frame(s)
        du = controls[k] - prev
        cost += (weights.xte * f.xte**2 + weights.heading * f.heading_error**2
                 + weights.speed * (s[3] - (v_ref if v_ref_seg is None else v_ref_seg[f.segment])) ** 2
                 + weights.steer_rate * du[0] ** 2
                 + weights.throttle_rate * du[1] ** 2)
        acc += abs(f.xte)
        prev = controls[k]
    return float(cost), float(acc)
