"""Compiled CPU twins of the navigation hot path's torch op chains, bit for bit.

The MPPI solve evaluates the bicycle rollout and the navigation cost on ``K`` plans
per iteration; on CPU most of a small solve was the dispatch of ~200 small torch ops,
not arithmetic. The kernels here replace the chains of those ops that can be reproduced
exactly, and only those:

- single IEEE operations (``+``, ``-``, ``*``, ``/``, comparisons, ``min``/``max`` with
  torch's NaN propagation), each rounded to the data's dtype, in the order the torch
  code applies them (numba compiles them without FMA contraction or reassociation);
- ``torch.addcmul``, which torch's CPU kernels compute as one fused multiply-add (AVX2):
  ``llvm.fma`` here, used only where :func:`fma_is_addcmul` finds torch doing the same;
- ``torch.cumsum`` on CPU, which accumulates in float64 and rounds each prefix to the
  data's dtype (``at::acc_type<float, false>`` is ``double``);
- integer counting, selection and minima (order-free).

Everything else stays a torch op on the same operands: ``tan``/``cos``/``sin``/``sqrt``
(SLEEF on CPU; torch's float32 ``sqrt`` is not the IEEE one), the norms and the
floating-point sums (whose order depends on sizes and strides), the matrix product.
The callers use a kernel only on CPU, for the dtype of all operands, and on tensors that
require no gradient (the torch chain stays the differentiable and the CUDA path).
Constants come as an array of the data's dtype, so a Python float is rounded as torch
rounds a scalar operand. ``tests/problems/navigation/test_kernels.py`` compares every
path with a copy of the torch code from before the kernels (``torch.equal``).
"""
from __future__ import annotations

import functools

import numba
import numpy as np
import torch
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

__all__ = ["cpu_exact", "constants", "fma_is_addcmul", "NUMPY_DTYPES", "bicycle_speed_yaw",
           "bicycle_positions", "navigation_distances", "positions_distances",
           "navigation_running", "navigation_terms", "local_map_offsets", "local_map_select"]


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (LLVM's ``llvm.fma``: the FMA instruction, or libm's fma)."""
    if not (isinstance(a, types.Float) and a == b and b == c):
        return None

    def codegen(context, builder, signature, args):
        ty = context.get_value_type(signature.return_type)
        fn = builder.module.declare_intrinsic("llvm.fma", [ty], ir.FunctionType(ty, [ty, ty, ty]))
        return builder.call(fn, args)

    return a(a, b, c), codegen


@numba.njit(cache=True)
def bicycle_speed_yaw(u, tan_steer, s0, c, states, v_prev, yaw_prev):
    """Speed and yaw of the bicycle rollout; writes ``states[..., 2:4]``, ``v_prev``, ``yaw_prev``.

    The torch chain (``fast_bicycle_rollout``)::

        dv = u[..., 1] * dt;  v = cumsum(dv) + v0
        if no NaN in v and (min v < v_min or max v > v_max):   # over the whole batch
            v_k = clamp(v_{k-1} + dv_k, v_min, v_max)           # sequential, from v0
        v_prev = [v0, v[:-1]];  yaw = cumsum(v_prev * tan_steer) * (dt / L) + yaw0
        yaw_prev = [yaw0, yaw[:-1]]

    Args:
        u: ``[B, H, m]`` controls (``u[..., 1]`` the throttle).
        tan_steer: ``[B, H]``, ``torch.tan`` of the steering.
        s0: ``[1 or B, 4]`` initial states.
        c: ``[dt, v_min, v_max, dt / L]`` in the data's dtype.
        states: ``[B, H, 4]`` output (columns 2 and 3 written here).
        v_prev, yaw_prev: ``[B, H]`` outputs.

    Returns:
        Whether the sequential speed clamp ran.
    """
    n, h = tan_steer.shape
    dt, v_min, v_max, k_yaw = c[0], c[1], c[2], c[3]
    one = s0.shape[0] == 1
    nan = False
    leaves = False
    for b in range(n):
        r = 0 if one else b
        v0 = s0[r, 3]
        acc = 0.0
        for k in range(h):
            acc += u[b, k, 1] * dt
            states[b, k, 3] = acc  # rounds the float64 prefix sum to the dtype
            v = states[b, k, 3] + v0
            states[b, k, 3] = v
            if v != v:
                nan = True
            elif v < v_min or v > v_max:
                leaves = True
    clamp = leaves and not nan
    for b in range(n):
        r = 0 if one else b
        v0 = s0[r, 3]
        yaw0 = s0[r, 2]
        if clamp:
            vk = v0
            for k in range(h):
                vk = vk + u[b, k, 1] * dt
                if vk < v_min:
                    vk = v_min
                elif vk > v_max:
                    vk = v_max
                states[b, k, 3] = vk
        acc = 0.0
        for k in range(h):
            vp = v0 if k == 0 else states[b, k - 1, 3]
            v_prev[b, k] = vp
            acc += vp * tan_steer[b, k]
            states[b, k, 2] = acc
            y = states[b, k, 2] * k_yaw
            states[b, k, 2] = y + yaw0
            yaw_prev[b, k] = yaw0 if k == 0 else states[b, k - 1, 2]
    return clamp


@numba.njit(cache=True)
def bicycle_positions(v_prev, cos_yaw, sin_yaw, s0, c, states):
    """Positions of the bicycle rollout; writes ``states[..., 0:2]``.

    The torch chain: ``step = v_prev * dt``, ``x = cumsum(step * cos(yaw_prev)) + x0``,
    ``y = cumsum(step * sin(yaw_prev)) + y0``; ``c[0]`` is ``dt``.
    """
    n, h = v_prev.shape
    dt = c[0]
    one = s0.shape[0] == 1
    for b in range(n):
        r = 0 if one else b
        x0 = s0[r, 0]
        y0 = s0[r, 1]
        ax = 0.0
        ay = 0.0
        for k in range(h):
            step = v_prev[b, k] * dt
            ax += step * cos_yaw[b, k]
            ay += step * sin_yaw[b, k]
            states[b, k, 0] = ax
            states[b, k, 1] = ay
            states[b, k, 0] = states[b, k, 0] + x0
            states[b, k, 1] = states[b, k, 1] + y0


@numba.njit(cache=True)
def navigation_distances(states, seg, lo, hi, poly, unit, d2, parity):
    """Squared distances to the road and to each polygon, and the polygons' crossing parity.

    The torch chains before their square roots: ``road_distance_from_fields`` (for each
    segment ``t = clamp(addcmul(wx * dxn, wy, dyn), lo, hi)``, ``ex = addcmul(wx, t, dx,
    value=-1)``, ``ey`` likewise, ``addcmul(ex * ex, ey, ey)``, the minimum over segments)
    and ``_sdf_parts``/``_sdf_core`` (the same per edge with ``t`` clamped to ``[0, 1]``,
    the minimum over each polygon's edges, and the parity of the edges with
    ``(wy < 0) ^ (wy < dy)`` and ``addcmul(wx * ady, wy, dxs, value=-1) < 0``); each
    ``addcmul`` is one fused multiply-add, as torch's CPU kernels compute it (the callers
    check :func:`fma_is_addcmul`); minima propagate NaN, as ``amin``.

    Args:
        states: ``[B, H, >= 2]`` (the points are ``states[b, k, :2]``).
        seg: ``[6, S]`` segment fields (``ax, ay, dx, dy, dx/|d|^2, dy/|d|^2``), ``S >= 1``.
        lo, hi: ``[S]`` the clamps of the projection parameter.
        poly: ``[M, E, 8]`` edge fields per polygon (``M`` may be 0; ``E >= 1``).
        unit: ``[0, 1]`` in the data's dtype.
        d2: ``[B H, 1 + M]`` output: the road's, then each polygon's squared distance.
        parity: ``[B H, M]`` output: 1 where the point is inside the polygon.
    """
    n, h = states.shape[0], states.shape[1]
    n_seg = seg.shape[1]
    m_n, e_n = poly.shape[0], poly.shape[1]
    zero, one = unit[0], unit[1]
    for b in range(n):
        for k in range(h):
            p = b * h + k
            px = states[b, k, 0]
            py = states[b, k, 1]
            best = zero
            for j in range(n_seg):
                wx = px - seg[0, j]
                wy = py - seg[1, j]
                t = _fma(wy, seg[5, j], wx * seg[4, j])
                if t < lo[j]:
                    t = lo[j]
                if t > hi[j]:
                    t = hi[j]
                ex = _fma(-t, seg[2, j], wx)
                ey = _fma(-t, seg[3, j], wy)
                q = _fma(ey, ey, ex * ex)
                if j == 0 or q < best or q != q:
                    best = q
            d2[p, 0] = best
            for m in range(m_n):
                count = 0
                best = zero
                for e in range(e_n):
                    dx = poly[m, e, 2]
                    dy = poly[m, e, 3]
                    wx = px - poly[m, e, 0]
                    wy = py - poly[m, e, 1]
                    t = _fma(wy, poly[m, e, 5], wx * poly[m, e, 4])
                    if t < zero:
                        t = zero
                    if t > one:
                        t = one
                    ex = _fma(-t, dx, wx)
                    ey = _fma(-t, dy, wy)
                    q = _fma(ey, ey, ex * ex)
                    if e == 0 or q < best or q != q:
                        best = q
                    if ((wy < zero) != (wy < dy)) and \
                            _fma(-wy, poly[m, e, 7], wx * poly[m, e, 6]) < zero:
                        count += 1
                d2[p, 1 + m] = best
                parity[p, m] = count & 1


@numba.njit(cache=True)
def positions_distances(v_prev, cos_yaw, sin_yaw, s0, c, states, seg, lo, hi, poly, unit,
                        goal_center, d2, parity, goal_offset):
    """:func:`bicycle_positions`, then :func:`navigation_distances` of the positions and the
    offsets ``goal_offset[b, j] = states[b, g0 + j, :2] - goal_center`` of the last ``g``
    steps (``goal_offset`` is ``[B, g, 2]``): the fused rollout and cost's second kernel."""
    bicycle_positions(v_prev, cos_yaw, sin_yaw, s0, c, states)
    navigation_distances(states, seg, lo, hi, poly, unit, d2, parity)
    h = states.shape[1]
    g0 = h - goal_offset.shape[1]
    for b in range(states.shape[0]):
        for j in range(goal_offset.shape[1]):
            goal_offset[b, j, 0] = states[b, g0 + j, 0] - goal_center[0]
            goal_offset[b, j, 1] = states[b, g0 + j, 1] - goal_center[1]


@numba.njit(inline="always")
def _signed_min(dist, parity, p, m_n):
    """``amin`` over the polygons of ``where(parity, -dist, dist)`` (NaN propagates)."""
    d = dist[p, 1]
    if parity[p, 0]:
        d = -d
    for m in range(1, m_n):
        if d != d:
            break
        s = dist[p, 1 + m]
        if parity[p, m]:
            s = -s
        if s < d or s != s:
            d = s
    return d


@numba.njit(inline="always")
def _step_terms(u0, u1, v, d, a, has_obstacles, c):
    """The unweighted running terms of one step (see :func:`navigation_terms`)."""
    zero = c[14]
    one = c[15]
    throttle = u1 * u1
    steer = u0 * u0
    dv = v - c[0]
    speed = dv * dv
    if has_obstacles:
        x = c[1] - d
        if x < zero:  # clamp_min(0): NaN stays NaN
            x = zero
        x = x * c[2]
        obstacle = x * x + c[4] * (one if d < c[3] else zero)
    else:
        obstacle = zero
    y = a - c[5]
    if y < zero:
        y = zero
    y = y * c[6]
    border = y * y + c[4] * (one if a > c[7] else zero)
    return throttle, steer, speed, obstacle, border


@numba.njit(cache=True)
def navigation_running(u, states, dist, parity, gd, c, out, goal):
    """Weighted running cost ``out[B, H]`` and goal terms ``goal[B, g]`` of the navigation cost.

    The torch chain (``navigation_cost``): the terms of :func:`navigation_terms`, then
    ``w_t throttle + w_s steer + w_v speed + w_o obstacle + w_b border`` (left to right);
    ``goal = clamp_min(gd - goal_radius, 0)``. The sums over the horizon stay torch's.

    Args:
        u: ``[B, H, m]`` controls; states: ``[B, H, 4]`` (the speed is ``states[..., 3]``).
        dist: ``[B H, 1 + M]`` the road distance, then the distance to each polygon
            (:func:`navigation_distances` after torch's square root); parity: ``[B H, M]``.
        gd: ``[B, g]`` goal-centre distances.
        c: the constants (:func:`navigation_terms`), then ``w_t, w_s, w_v, w_o, w_b``.
        out: ``[B, H]``; goal: ``[B, g]``.
    """
    n, h = states.shape[0], states.shape[1]
    m_n = parity.shape[1]
    zero = c[14]
    for b in range(n):
        for k in range(h):
            p = b * h + k
            d = _signed_min(dist, parity, p, m_n) if m_n > 0 else zero
            t0, t1, t2, t3, t4 = _step_terms(u[b, k, 0], u[b, k, 1], states[b, k, 3], d,
                                             dist[p, 0], m_n > 0, c)
            out[b, k] = c[16] * t0 + c[17] * t1 + c[18] * t2 + c[19] * t3 + c[20] * t4
        for j in range(gd.shape[1]):
            g = gd[b, j] - c[8]
            goal[b, j] = zero if g < zero else g


@numba.njit(cache=True)
def navigation_terms(u, states, dist, parity, gd, c, out):
    """The unweighted per-step terms ``out[6, B, H]`` of ``navigation_cost_terms``.

    Rows: throttle ``u1^2``, steer ``u0^2``, speed ``(v - v_ref)^2``, obstacle
    ``hinge2(r + m - d, m) + collision [d < r]`` (0 without obstacles), border
    ``hinge2(a - (hw - r - mb), mb) + collision [a > hw - r]``, goal (0 before the last
    ``g = gd.shape[1]`` steps, there ``clamp_min(gd - goal_radius, 0)``), with
    ``hinge2(x, s) = (clamp_min(x, 0) * (1 / s))^2``.

    ``c``: ``v_ref, r + m, 1 / m, r, collision, hw - r - mb, 1 / mb, hw - r,
    goal_radius`` (indices 0-8), then unused 9-13, ``0, 1`` (14, 15).
    """
    n, h = states.shape[0], states.shape[1]
    m_n = parity.shape[1]
    zero = c[14]
    g0 = h - gd.shape[1]
    for b in range(n):
        for k in range(h):
            p = b * h + k
            d = _signed_min(dist, parity, p, m_n) if m_n > 0 else zero
            t0, t1, t2, t3, t4 = _step_terms(u[b, k, 0], u[b, k, 1], states[b, k, 3], d,
                                             dist[p, 0], m_n > 0, c)
            out[0, b, k] = t0
            out[1, b, k] = t1
            out[2, b, k] = t2
            out[3, b, k] = t3
            out[4, b, k] = t4
            if k < g0:
                out[5, b, k] = zero
            else:
                g = gd[b, k - g0] - c[8]
                out[5, b, k] = zero if g < zero else g


@numba.njit(cache=True)
def local_map_offsets(p, centers, seg_a, seg_d, seg_len2, c, c_diff, s_diff):
    """The offsets whose norms :func:`~torchrl_warmstart.problems.navigation.cost.local_map`
    thresholds: ``c_diff = centers - p`` and, with ``t = clamp(((p - a) * d).sum(-1) / len2,
    0, 1)``, ``s_diff = a + t d - p`` (each operation rounded as the torch chain's; the
    two-element sum is one addition); ``c[3:5]`` is ``0, 1`` in the data's dtype."""
    px = p[0]
    py = p[1]
    zero = c[3]
    one = c[4]
    for m in range(centers.shape[0]):
        c_diff[m, 0] = centers[m, 0] - px
        c_diff[m, 1] = centers[m, 1] - py
    for j in range(seg_a.shape[0]):
        ax = seg_a[j, 0]
        ay = seg_a[j, 1]
        dx = seg_d[j, 0]
        dy = seg_d[j, 1]
        x = (px - ax) * dx
        y = (py - ay) * dy
        t = (x + y) / seg_len2[j]
        if t < zero:
            t = zero
        if t > one:
            t = one
        s_diff[j, 0] = (ax + t * dx) - px
        s_diff[j, 1] = (ay + t * dy) - py


@numba.njit(cache=True)
def local_map_select(c_norm, radius, c, s_norm, keep):
    """The crop of :func:`~torchrl_warmstart.problems.navigation.cost.local_map` from the norms.

    Keeps obstacle ``m`` where ``c_norm[m] - radius[m] <= c[0]``; the segments are the
    first and last ``j`` with ``s_norm[j] <= (min(s_norm) + c[1]) + c[2]`` (all of them
    when none is, e.g. for a NaN state).

    Returns:
        ``(number kept, i0, i1)``; ``keep`` (bool ``[M]``) is filled.
    """
    n_keep = 0
    for m in range(c_norm.shape[0]):
        k = (c_norm[m] - radius[m]) <= c[0]
        keep[m] = k
        if k:
            n_keep += 1
    n = s_norm.shape[0]
    mn = s_norm[0]
    for j in range(1, n):
        if mn != mn:
            break
        if s_norm[j] < mn or s_norm[j] != s_norm[j]:
            mn = s_norm[j]
    thr = mn + c[1]
    thr = thr + c[2]
    i0 = -1
    i1 = -1
    for j in range(n):
        if s_norm[j] <= thr:
            if i0 < 0:
                i0 = j
            i1 = j
    if i0 < 0:
        i0 = 0
        i1 = n - 1
    return n_keep, i0, i1


@numba.njit(cache=True)
def _fma_into(a, b, c, out):
    for i in range(out.shape[0]):
        out[i] = _fma(a[i], b[i], c[i])


@functools.lru_cache(maxsize=None)
def fma_is_addcmul() -> bool:
    """Whether this torch's CPU ``addcmul`` is one fused multiply-add (checked once, on data
    where a separate multiply and add differ), in its vectorized, scalar and broadcast loops,
    for ``value`` 1 and -1, in float32 and float64: the condition for
    :func:`navigation_distances` to stand in for the distance chains."""
    g = torch.Generator().manual_seed(0)
    for dtype in _DTYPES:
        a, b, c = (torch.randn(2 * 4099, generator=g, dtype=dtype) for _ in range(3))
        for x, y, z in ((a, b, c), (a[::2], b[::2], c[::2])):  # contiguous / strided loops
            for value in (1.0, -1.0):
                ref = torch.addcmul(x, y, z, value=value)
                out = torch.empty_like(ref)
                _fma_into((value * y).contiguous().numpy(), z.contiguous().numpy(),
                          x.contiguous().numpy(), out.numpy())
                if not torch.equal(ref, out):
                    return False
        col, row = a[:60].view(60, 1), b[:7]  # the broadcast of points x segments
        ref = torch.addcmul(c[:420].view(60, 7), col, row)
        out = torch.empty(420, dtype=dtype)
        _fma_into(col.expand(60, 7).reshape(-1).numpy(), row.expand(60, 7).reshape(-1).numpy(),
                  c[:420].numpy(), out.numpy())
        if not torch.equal(ref.reshape(-1), out):
            return False
    return True


def cpu_exact(*tensors) -> bool:
    """Whether the kernels may stand in for the torch chain on these operands.

    All on CPU, of one floating dtype (float32 or float64), and none requiring a gradient
    (the torch chain stays the differentiable and the CUDA path).
    """
    dtype = tensors[0].dtype
    if dtype not in _DTYPES:
        return False
    for t in tensors:
        if t.device.type != "cpu" or t.dtype != dtype or t.requires_grad:
            return False
    return True


def constants(values, like) -> np.ndarray:
    """``values`` as a 1-D array of ``like``'s dtype (each rounded as torch rounds a scalar)."""
    return np.asarray(values, dtype=NUMPY_DTYPES[like.dtype])


_DTYPES = (torch.float32, torch.float64)
#: the numpy dtype of each torch dtype the kernels take
NUMPY_DTYPES = {torch.float32: np.float32, torch.float64: np.float64}
