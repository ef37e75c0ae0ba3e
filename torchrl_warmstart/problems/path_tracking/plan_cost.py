"""A torch twin of the compiled path-tracking kernel: the solver's plan cost, batched and
differentiable.

:class:`PathTrackingPlanCost` computes, for a batch of queries (state, last control,
track segment, track) and initial guesses, exactly the value that
:class:`~torchrl_warmstart.mpc.cobyla.CobylaSolver` evaluates first when it is started
from that guess: the guess is clipped to the control bounds (the solver's
:class:`~torchrl_warmstart.mpc.solver.GuessSanitizer`), normalized, projected onto the
move-blocking knots by least squares and expanded back (``solver.blocking``, as the
solver does before its first evaluation), clipped to ``[-1, 1]`` and rolled through the
noise-free bicycle; every predicted position is projected onto the centerline segments
of the same advancing window as :func:`~torchrl_warmstart.problems.path_tracking.cost.path_tracking_cost`
(the window's argmin is piecewise constant, so the gradient flows through the chosen
segment's geometry), and the per-step terms ``w_xte xte^2 + w_heading eth^2 +
w_speed (v - v_ref(seg))^2 + w_steer_rate dsteer^2 + w_throttle_rate dthrottle^2`` are
summed. ``tests/problems/test_plan_cost.py`` checks it against the kernel (relative
error <= 1e-6 in float64).

Several tracks share one batch: their polylines are concatenated once (offsets per
track), so that a replay batch mixing the training tracks is one vectorized rollout.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch
from tensordict import TensorDictBase
from torch import nn

from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective
from torchrl_warmstart.problems.path_tracking.tracks.track import Track

__all__ = ["PathTrackingPlanCost"]


class PathTrackingPlanCost(nn.Module):
    """Batched, differentiable twin of the path-tracking kernel on a fixed list of tracks.

    Args:
        objective: the solver's objective (horizon, bounds, weights, vehicle model, speed
            reference); its cached per-track costs are used, so the speed references and
            search windows are the kernel's own.
        tracks: the scenes a query's ``scene`` index refers to.
        basis: the solver's move-blocking projector ``B pinv(B)`` (``(H, H)``), or
            ``None`` (no blocking: every step is a variable).
        dtype: the computation dtype (float64 for the parity test, float32 for training).

    Examples:
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective
        >>> track = generate_track(0)
        >>> twin = PathTrackingPlanCost(PathTrackingObjective(), [track])
        >>> state = torch.tensor([[*track.pose_at(0.0), 5.0]], dtype=torch.float64)
        >>> cost, quality = twin.cost(state, torch.zeros(1, 2), torch.zeros(1, dtype=torch.long),
        ...                           torch.zeros(1, dtype=torch.long), torch.zeros(1, 25, 2))
        >>> cost.shape, bool(cost[0] > 0)
        (torch.Size([1]), True)
    """

    def __init__(self, objective: PathTrackingObjective, tracks: Sequence[Track],
                 basis: np.ndarray | None = None, dtype: torch.dtype = torch.float32,
                 compiled: bool = True) -> None:
        super().__init__()
        #: the rollout and its gradient as compiled calls (``False``: torch operations)
        self.compiled = bool(compiled)
        if not tracks:
            raise ValueError("PathTrackingPlanCost needs at least one track")
        self.horizon = int(objective.horizon)
        costs = [objective.cost_for(t) for t in tracks]
        static = costs[0]._static  # u_scale(2) params(4) weights(5) v_ref back fwd
        self.wheelbase, self.dt, self.v_min, self.v_max = (float(v) for v in static[2:6])
        self.weights = tuple(float(v) for v in static[6:11])
        self.back = int(static[12])
        fwd = [int(c._static[13]) for c in costs]
        self.count = self.back + max(fwd) + 1
        n = [t.num_points for t in tracks]
        off = np.concatenate([[0], np.cumsum(n)[:-1]])
        f = dict(dtype=dtype)
        self.register_buffer("u_scale", torch.tensor(objective.u_scale, **f))
        self.register_buffer("xy", torch.tensor(np.concatenate([t.xy for t in tracks]), **f))
        self.register_buffer("seg_d", torch.tensor(np.concatenate([t.seg_d for t in tracks]), **f))
        self.register_buffer("inv_len2", torch.tensor(
            np.concatenate([t.seg_inv_len2 for t in tracks]), **f))
        self.register_buffer("heading", torch.tensor(
            np.concatenate([t.seg_heading for t in tracks]), **f))
        self.register_buffer("v_ref", torch.tensor(np.concatenate([c.v_ref_seg for c in costs]), **f))
        self.register_buffer("n_seg", torch.tensor(n, dtype=torch.long))
        self.register_buffer("offset", torch.tensor(off, dtype=torch.long))
        # the window of track i has back + fwd_i + 1 entries; the rest are masked out
        self.register_buffer("win_count", torch.tensor([self.back + w + 1 for w in fwd],
                                                       dtype=torch.long))
        proj = None if basis is None else torch.tensor(np.asarray(basis), **f)
        self.register_buffer("projector", proj)
        f64 = np.float64
        self._kernel_args = {
            "tracks": (np.ascontiguousarray(np.concatenate([t.xy for t in tracks]), dtype=f64),
                       np.ascontiguousarray(np.concatenate([t.seg_d for t in tracks]), dtype=f64),
                       np.concatenate([t.seg_inv_len2 for t in tracks]).astype(f64),
                       np.concatenate([t.seg_heading for t in tracks]).astype(f64),
                       np.concatenate([c.v_ref_seg for c in costs]).astype(f64),
                       np.asarray(n, dtype=np.int64), np.asarray(off, dtype=np.int64),
                       np.asarray([self.back + w + 1 for w in fwd], dtype=np.int64)),
            "back": self.back,
            "params": np.array([self.wheelbase, self.dt, self.v_min, self.v_max]),
            "weights": np.array(self.weights, dtype=f64),
            # the bounds as this twin's dtype holds them (the clip's ties are those of torch)
            "u_scale_t": self.u_scale.double().numpy().copy(),
            "projector": (np.zeros((0, 0)) if proj is None
                          else proj.double().numpy().copy())}

    def normalized_plan(self, plan: torch.Tensor) -> torch.Tensor:
        """The ``(B, H, 2)`` normalized plan the solver evaluates first for the guess ``plan``
        (physical units): clipped to the bounds, normalized, projected onto the knots."""
        z = torch.maximum(torch.minimum(plan.to(self.u_scale.dtype), self.u_scale), -self.u_scale)
        z = z / self.u_scale
        if self.projector is not None:
            z = self.projector @ z
        return z

    def forward(self, query: TensorDictBase, plan: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(cost, accumulated |xte|)``, each ``(B,)``, of the guesses ``plan`` at ``query``.

        ``query`` holds the entries of :meth:`PathTrackingProblem.encode_query
        <torchrl_warmstart.problems.path_tracking.PathTrackingProblem.encode_query>`:
        ``state`` ``(B, 4)``, ``last_control`` ``(B, 2)``, ``segment`` and ``scene``
        ``(B, 1)``.
        """
        return self.cost(query.get("state"), query.get("last_control"), query.get("segment"),
                         query.get("scene"), plan)

    def cost(self, state: torch.Tensor, last_control: torch.Tensor, segment: torch.Tensor,
             scene: torch.Tensor, plan: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(cost, accumulated |xte|)``, each ``(B,)``, of the guesses ``plan`` ``(B, H, 2)``.

        Args:
            state: ``(B, 4)`` ``x, y, yaw, v``.
            last_control: ``(B, 2)`` the control applied last (physical units).
            segment: ``(B,)`` or ``(B, 1)`` the state's track segment.
            scene: ``(B,)`` or ``(B, 1)`` index into the tracks.
            plan: ``(B, H, 2)`` the guesses (physical units).
        """
        dt_ = self.u_scale.dtype
        scene = scene.reshape(-1).long()
        seg = segment.reshape(-1).long()
        if self.compiled and plan.device.type == "cpu":
            from torchrl_warmstart.problems.path_tracking.plan_cost_kernel import CompiledPlanCost

            return CompiledPlanCost.apply(plan, self, state, last_control,
                                          seg.numpy().astype(np.int64),
                                          scene.numpy().astype(np.int64))
        z = self.normalized_plan(plan)
        z = z.clamp(-1.0, 1.0)
        state = state.to(dt_)
        x, y, yaw, v = state.unbind(-1)
        prev = last_control.to(dt_)
        prev_s, prev_t = prev[:, 0], prev[:, 1]
        n = self.n_seg[scene][:, None]
        off = self.offset[scene][:, None]
        j = torch.arange(self.count, device=z.device)
        invalid = j[None, :] >= self.win_count[scene][:, None]
        w0, w1, w2, w3, w4 = self.weights
        s_scale, t_scale = self.u_scale[0], self.u_scale[1]
        cost = torch.zeros_like(x)
        acc = torch.zeros_like(x)
        for k in range(self.horizon):
            steer = z[:, k, 0] * s_scale
            thr = z[:, k, 1] * t_scale
            x = x + v * torch.cos(yaw) * self.dt
            y = y + v * torch.sin(yaw) * self.dt
            yaw = yaw + v / self.wheelbase * torch.tan(steer) * self.dt
            v = (v + thr * self.dt).clamp(self.v_min, self.v_max)
            local = torch.remainder(seg[:, None] - self.back + j[None, :], n)
            g = off + local
            ax, ay = self.xy[g, 0], self.xy[g, 1]
            dx, dy = self.seg_d[g, 0], self.seg_d[g, 1]
            t = (((x[:, None] - ax) * dx + (y[:, None] - ay) * dy) * self.inv_len2[g]).clamp(0.0, 1.0)
            qx = ax + t * dx - x[:, None]
            qy = ay + t * dy - y[:, None]
            d2 = (qx * qx + qy * qy).detach().masked_fill(invalid, math.inf)
            best = d2.argmin(-1, keepdim=True)  # first minimum, as the kernel's strict <
            seg = local.gather(1, best).squeeze(1)
            gi = off.squeeze(1) + seg
            tb = t.gather(1, best).squeeze(1)
            sdx, sdy = self.seg_d[gi, 0], self.seg_d[gi, 1]
            px = self.xy[gi, 0] + tb * sdx
            py = self.xy[gi, 1] + tb * sdy
            xte = (sdx * (y - py) - sdy * (x - px)) * torch.sqrt(self.inv_len2[gi])
            eth = torch.remainder(yaw - self.heading[gi] + math.pi, 2.0 * math.pi) - math.pi
            ds = steer - prev_s
            dth = thr - prev_t
            dv = v - self.v_ref[gi]
            cost = cost + w0 * xte * xte + w1 * eth * eth + w2 * dv * dv + w3 * ds * ds + w4 * dth * dth
            acc = acc + xte.abs()
            prev_s, prev_t = steer, thr
        return cost, acc
