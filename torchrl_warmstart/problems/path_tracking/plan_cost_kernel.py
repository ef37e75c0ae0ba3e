"""The path-tracking plan cost of a batch and its gradient, compiled (forward and adjoint).

:class:`~torchrl_warmstart.problems.path_tracking.plan_cost.PathTrackingPlanCost` trains the
warm start on the solver's own plan cost. Its torch form runs ~40 small tensor operations
per horizon step, forward and backward, which made one update on a batch of 256 cost
~37 ms. Here the same rollout runs in one compiled call per batch (float64), remembering
what the adjoint needs, and :func:`plan_cost_backward` walks the horizon backwards:

- ``lambda_k = dJ/ds'_k`` (``s'_k``: the state after step ``k``) is the step's own cost
  gradient plus the next step's Jacobian transposed times ``lambda_{k+1}``;
- the controls' gradient is ``lambda_yaw v_k dt sec^2(steer_k) / L`` (steer) and
  ``lambda_v dt`` where the speed is not clamped (throttle), plus the rate terms of steps
  ``k`` and ``k + 1``.

The projection's argmin is piecewise constant (the gradient flows through the chosen
segment, as in the torch form) and the cross-track error of a point on segment ``i`` is
``cross(d_i, p - a_i) / |d_i|`` whatever the projection parameter, so
``dxte/dp = (-d_y, d_x) / |d_i|``. ``tests/problems/test_plan_cost.py`` checks values and
gradients against the torch form and the solver's kernel.
"""
from __future__ import annotations

import math

import numba
import numpy as np
import torch

__all__ = ["plan_cost_forward", "plan_cost_backward", "prepare_plan", "plan_gradient",
           "CompiledPlanCost"]


@numba.njit(cache=True)
def plan_cost_forward(z, state, last, seg0, scene, xy, seg_d, inv_len2, heading, v_ref,
                      n_seg, offset, win_count, back, params, weights, u_scale, saved):
    """Costs ``(B,)`` and accumulated ``|xte|`` ``(B,)`` of the clamped normalized plans
    ``z`` ``(B, H, 2)``; ``saved`` ``(B, H, 10)`` receives, per step, ``x, y, yaw, v`` after
    the step, the chosen segment's ``d_x, d_y`` scaled by ``1/|d|`` (``dxte/dp``), the
    speed clamp's pass flag and the step's ``xte``, heading and speed errors."""
    nb, horizon = z.shape[0], z.shape[1]
    wheelbase, dt, v_min, v_max = params[0], params[1], params[2], params[3]
    w0, w1, w2, w3, w4 = weights[0], weights[1], weights[2], weights[3], weights[4]
    s_scale, t_scale = u_scale[0], u_scale[1]
    cost = np.zeros(nb)
    acc = np.zeros(nb)
    two_pi = 2.0 * math.pi
    for b in range(nb):
        x, y, yaw, v = state[b, 0], state[b, 1], state[b, 2], state[b, 3]
        prev_s, prev_t = last[b, 0], last[b, 1]
        sc = scene[b]
        n = n_seg[sc]
        off = offset[sc]
        count = win_count[sc]
        seg = seg0[b]
        c = 0.0
        a = 0.0
        for k in range(horizon):
            steer = z[b, k, 0] * s_scale
            thr = z[b, k, 1] * t_scale
            x = x + v * math.cos(yaw) * dt
            y = y + v * math.sin(yaw) * dt
            yaw = yaw + v / wheelbase * math.tan(steer) * dt
            vn = v + thr * dt
            inside = 1.0 if (vn >= v_min and vn <= v_max) else 0.0
            v = min(max(vn, v_min), v_max)
            best_d2 = np.inf
            best = seg
            for j in range(count):
                loc = (seg - back + j) % n
                if loc < 0:
                    loc += n
                g = off + loc
                ax, ay = xy[g, 0], xy[g, 1]
                dx, dy = seg_d[g, 0], seg_d[g, 1]
                t = ((x - ax) * dx + (y - ay) * dy) * inv_len2[g]
                t = min(max(t, 0.0), 1.0)
                qx = ax + t * dx - x
                qy = ay + t * dy - y
                d2 = qx * qx + qy * qy
                if d2 < best_d2:
                    best_d2 = d2
                    best = loc
            seg = best
            g = off + seg
            il = math.sqrt(inv_len2[g])
            dx, dy = seg_d[g, 0], seg_d[g, 1]
            xte = (dx * (y - xy[g, 1]) - dy * (x - xy[g, 0])) * il
            eth = (yaw - heading[g] + math.pi) % two_pi - math.pi
            ds = steer - prev_s
            dth = thr - prev_t
            dv = v - v_ref[g]
            c += w0 * xte * xte + w1 * eth * eth + w2 * dv * dv + w3 * ds * ds + w4 * dth * dth
            a += abs(xte)
            prev_s, prev_t = steer, thr
            saved[b, k, 0] = x
            saved[b, k, 1] = y
            saved[b, k, 2] = yaw
            saved[b, k, 3] = v
            saved[b, k, 4] = -dy * il
            saved[b, k, 5] = dx * il
            saved[b, k, 6] = inside
            saved[b, k, 7] = xte
            saved[b, k, 8] = eth
            saved[b, k, 9] = dv
        cost[b] = c
        acc[b] = a
    return cost, acc


@numba.njit(cache=True)
def plan_cost_backward(grad_cost, z, state, last, saved, params, weights, u_scale):
    """``dJ/dz`` ``(B, H, 2)`` (times ``grad_cost``) of :func:`plan_cost_forward`'s cost."""
    nb, horizon = z.shape[0], z.shape[1]
    wheelbase, dt = params[0], params[1]
    w0, w1, w2, w3, w4 = weights[0], weights[1], weights[2], weights[3], weights[4]
    s_scale, t_scale = u_scale[0], u_scale[1]
    out = np.zeros(z.shape)
    for b in range(nb):
        gc = grad_cost[b]
        lx = ly = lyaw = lv = 0.0
        for k in range(horizon - 1, -1, -1):
            steer = z[b, k, 0] * s_scale
            thr = z[b, k, 1] * t_scale
            if k > 0:
                prev_s = z[b, k - 1, 0] * s_scale
                prev_t = z[b, k - 1, 1] * t_scale
                v_in = saved[b, k - 1, 3]
            else:
                prev_s = last[b, 0]
                prev_t = last[b, 1]
                v_in = state[b, 3]
            xte = saved[b, k, 7]
            # the step's own terms at s'_k
            lx += 2.0 * w0 * xte * saved[b, k, 4]
            ly += 2.0 * w0 * xte * saved[b, k, 5]
            lyaw += 2.0 * w1 * saved[b, k, 8]
            lv += 2.0 * w2 * saved[b, k, 9]
            # controls of step k: through yaw'_k and v'_k, and the rate terms of k and k + 1
            sec2 = 1.0 + math.tan(steer) ** 2
            g_s = lyaw * v_in / wheelbase * sec2 * dt + 2.0 * w3 * (steer - prev_s)
            g_t = lv * dt * saved[b, k, 6] + 2.0 * w4 * (thr - prev_t)
            if k + 1 < horizon:
                g_s -= 2.0 * w3 * (z[b, k + 1, 0] * s_scale - steer)
                g_t -= 2.0 * w4 * (z[b, k + 1, 1] * t_scale - thr)
            out[b, k, 0] = gc * g_s * s_scale
            out[b, k, 1] = gc * g_t * t_scale
            # lambda_{k-1} = J_k^T lambda_k (step k maps s'_{k-1} -> s'_k)
            if k > 0:
                yaw_in = saved[b, k - 1, 2]
            else:
                yaw_in = state[b, 2]
            cy, sy = math.cos(yaw_in), math.sin(yaw_in)
            n_lyaw = lyaw + lx * (-v_in * sy * dt) + ly * (v_in * cy * dt)
            n_lv = (lx * cy * dt + ly * sy * dt + lyaw * math.tan(steer) * dt / wheelbase
                    + lv * saved[b, k, 6])
            lyaw = n_lyaw
            lv = n_lv
    return out


@numba.njit(cache=True)
def prepare_plan(plan, u_scale, projector, z, gain):
    """``z = clamp(P (clip(plan, -u, u) / u), -1, 1)`` per row (the solver's first point),
    and ``gain`` ``(B, H, 2, 2)``: the gradient factors of the clip (``[..., 0]``) and of the
    clamp (``[..., 1]``), as torch's ``minimum``/``maximum``/``clamp`` give them (a tie
    with the bound passes half through ``minimum``/``maximum``, all through ``clamp``)."""
    nb, horizon = plan.shape[0], plan.shape[1]
    u = np.empty((horizon, 2))
    for b in range(nb):
        for h in range(horizon):
            for j in range(2):
                p = plan[b, h, j]
                hi = u_scale[j]
                g = 1.0
                if p > hi:
                    p, g = hi, 0.0
                elif p == hi:
                    g = 0.5
                if p < -hi:
                    p, g = -hi, 0.0
                elif p == -hi:
                    g *= 0.5
                gain[b, h, j, 0] = g / hi
                u[h, j] = p / hi
        for h in range(horizon):
            for j in range(2):
                if projector.shape[0] == 0:
                    acc = u[h, j]
                else:
                    acc = 0.0
                    for i in range(horizon):
                        acc += projector[h, i] * u[i, j]
                g = 1.0 if -1.0 <= acc <= 1.0 else 0.0
                z[b, h, j] = min(max(acc, -1.0), 1.0)
                gain[b, h, j, 1] = g


@numba.njit(cache=True)
def plan_gradient(grad_z, gain, projector):
    """``dJ/dplan`` from ``dJ/dz`` through the clamp, the projection and the clip."""
    nb, horizon = grad_z.shape[0], grad_z.shape[1]
    out = np.empty(grad_z.shape)
    for b in range(nb):
        for i in range(horizon):
            for j in range(2):
                if projector.shape[0] == 0:
                    acc = grad_z[b, i, j] * gain[b, i, j, 1]
                else:
                    acc = 0.0
                    for h in range(horizon):
                        acc += projector[h, i] * grad_z[b, h, j] * gain[b, h, j, 1]
                out[b, i, j] = acc * gain[b, i, j, 0]
    return out


class CompiledPlanCost(torch.autograd.Function):
    """``(cost, quality)`` of the guesses ``plan`` (physical units, ``(B, H, 2)``) with a
    compiled forward and adjoint (see the module), the solver's clip, normalization and
    move-blocking projection included; ``quality`` carries no gradient (the losses detach
    it)."""

    @staticmethod
    def forward(ctx, plan, twin, state, last, seg0, scene):
        k = twin._kernel_args
        pd = plan.detach().to(torch.float64).contiguous().numpy()
        st = state.detach().to(torch.float64).contiguous().numpy()
        la = last.detach().to(torch.float64).contiguous().numpy()
        z = np.empty(pd.shape)
        gain = np.empty((*pd.shape, 2))
        prepare_plan(pd, k["u_scale_t"], k["projector"], z, gain)
        saved = np.empty((pd.shape[0], pd.shape[1], 10))
        cost, acc = plan_cost_forward(z, st, la, seg0, scene, *k["tracks"], k["back"],
                                      k["params"], k["weights"], k["u_scale_t"], saved)
        ctx.numpy = (z, st, la, saved, gain, k)
        ctx.dtype = plan.dtype
        return (torch.from_numpy(cost).to(plan.dtype), torch.from_numpy(acc).to(plan.dtype))

    @staticmethod
    def backward(ctx, grad_cost, _grad_acc):
        z, st, la, saved, gain, k = ctx.numpy
        grad_z = plan_cost_backward(grad_cost.detach().to(torch.float64).contiguous().numpy(),
                                    z, st, la, saved, k["params"], k["weights"], k["u_scale_t"])
        grad = plan_gradient(grad_z, gain, k["projector"])
        return torch.from_numpy(grad).to(ctx.dtype), None, None, None, None, None
