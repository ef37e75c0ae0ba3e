"""Batched torch geometry of navigation maps: polygon SDF, road offset, ray ranges, collisions.

Every function takes points with any leading batch dims (``[..., 2]``) and works in
float32 as well as float64; nothing loops over points in Python (only broadcasting
over points x obstacles x vertices, or points x segments).

Obstacles come as the padded tensors of :meth:`NavMap.to_tensors
<torchrl_warmstart.problems.navigation.maps.navmap.NavMap.to_tensors>`: ``obstacles[M, Vmax, 2]``
where a
polygon with fewer than ``Vmax`` vertices repeats its last vertex. The edge list
``v_i -> v_{(i+1) mod Vmax}`` of a padded polygon is its true edge list plus
zero-length edges, which neither change a distance nor cross a ray, so ``nverts`` is
only needed for validation and is accepted for clarity.
"""
from __future__ import annotations

import math

import torch

__all__ = [
    "polygon_edges",
    "polygon_sdf",
    "edge_table",
    "min_polygon_sdf",
    "polygon_fields",
    "min_sdf_from_fields",
    "segment_fields",
    "road_distance_from_fields",
    "road_offset",
    "road_distance",
    "road_borders",
    "ray_ranges",
    "vehicle_hits",
]

_EPS = 1e-12


def polygon_edges(obstacles: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Edge start points and edge vectors of padded polygons, both ``[M, Vmax, 2]``.

    Examples:
        >>> sq = torch.tensor([[[0., 0.], [1., 0.], [1., 1.], [0., 1.]]])
        >>> a, d = polygon_edges(sq)
        >>> d[0, -1].tolist()  # the closing edge
        [0.0, -1.0]
    """
    return obstacles, torch.roll(obstacles, -1, dims=-2) - obstacles


def _edge_fields(a: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
    """Per-edge constants ``[..., 8]``: ax, ay, dx, dy, dx/|d|^2, dy/|d|^2, |dy|, dx sign(dy)."""
    dx, dy = d[..., 0], d[..., 1]
    len2 = dx * dx + dy * dy
    inv = torch.where(len2 > _EPS, 1.0 / len2.clamp_min(_EPS), torch.zeros_like(len2))
    sgn = torch.where(dy < 0, -torch.ones_like(dy), torch.ones_like(dy))
    return torch.stack([a[..., 0], a[..., 1], dx, dy, dx * inv, dy * inv, dy.abs(), dx * sgn], -1)


def _sqrt(x: torch.Tensor) -> torch.Tensor:
    """In-place square root, out of place where autograd needs ``x`` (a plan-cost gradient)."""
    return x.sqrt() if x.requires_grad else x.sqrt_()


def _sdf_parts(points: torch.Tensor, e: torch.Tensor):
    """Distance to the nearest edge of each edge set ``e[..., E, 8]`` and the crossing test's
    operands ``(dist, wy, dy, cross)`` (``cross < 0``: the crossing is right of the point)."""
    ax, ay, dx, dy, dxn, dyn, ady, dxs = e.unbind(-1)
    extra = e.dim() - 2  # polygon dims between the point dims and the edge dim
    px, py = points.reshape(points.shape[:-1] + (1,) * (extra + 1) + (2,)).unbind(-1)
    wx = px - ax
    wy = py - ay
    t = torch.addcmul(wx * dxn, wy, dyn).clamp_(0.0, 1.0)  # projection onto each edge
    ex = torch.addcmul(wx, t, dx, value=-1.0)
    ey = torch.addcmul(wy, t, dy, value=-1.0)
    dist = _sqrt(torch.addcmul(ex * ex, ey, ey).amin(-1))
    # crossing number of a ray towards +x: an edge crosses the horizontal line through p
    # when exactly one endpoint is above it (a above: wy < 0; b above: wy < dy); the
    # crossing is right of p when ((p - a) x d) sign(dy) < 0
    cross = torch.addcmul(wx * ady, wy, dxs, value=-1.0)
    return dist, wy, dy, cross


def _sdf_core(points: torch.Tensor, e: torch.Tensor) -> torch.Tensor:
    """Signed distance to the closed edge set(s) ``e[..., E, 8]`` (reduced over ``E``)."""
    dist, wy, dy, cross = _sdf_parts(points, e)
    straddles = (wy < 0) ^ (wy < dy)
    inside = (straddles & (cross < 0)).sum(-1, dtype=torch.int32) & 1
    return torch.where(inside.bool(), -dist, dist)


def polygon_fields(obstacles: torch.Tensor) -> torch.Tensor:
    """Per-edge constants ``[M, Vmax, 8]`` of padded polygons, for :func:`min_sdf_from_fields`.

    What :func:`polygon_sdf` computes from ``obstacles`` on every call: compute it once
    per map (in the points' dtype) and the distances are the same, bit for bit.
    """
    a, d = polygon_edges(obstacles)
    return _edge_fields(a, d)


def min_sdf_from_fields(points: torch.Tensor, fields: torch.Tensor) -> torch.Tensor:
    """Signed distance to the nearest polygon, from precomputed edge constants: ``[...]``.

    ``fields`` is :func:`polygon_fields` ``[M, Vmax, 8]`` (then this is
    ``polygon_sdf(points, obstacles).amin(-1)``, ``M >= 1``) or an :func:`edge_table`
    ``[E, 8]`` of pairwise disjoint polygons (then :func:`min_polygon_sdf`), equal bit
    for bit.

    Examples:
        >>> sq = torch.tensor([[[0., 0.], [2., 0.], [2., 2.], [0., 2.]]])
        >>> pts = torch.tensor([[1., 1.], [4., 1.]])
        >>> torch.equal(min_sdf_from_fields(pts, polygon_fields(sq)), polygon_sdf(pts, sq).amin(-1))
        True
    """
    if fields.dim() == 2 and fields.shape[0] == 0:
        return torch.full(points.shape[:-1], math.inf, dtype=points.dtype, device=points.device)
    sdf = _sdf_core(points, fields)
    return sdf.amin(-1) if fields.dim() == 3 else sdf


def polygon_sdf(points: torch.Tensor, obstacles: torch.Tensor,
                nverts: torch.Tensor | None = None) -> torch.Tensor:
    """Signed distance from each point to each polygon (negative inside).

    The distance is the exact Euclidean distance to the polygon's edges; the sign comes
    from a point-in-polygon test by crossing number (even-odd rule).

    Args:
        points: ``[..., 2]``.
        obstacles: ``[M, Vmax, 2]`` padded polygons (see the module docstring).
        nverts: ``[M]`` vertex counts (unused by the computation, see above).

    Returns:
        ``[..., M]`` signed distances (same dtype as ``points``).

    Examples:
        >>> sq = torch.tensor([[[0., 0.], [2., 0.], [2., 2.], [0., 2.]]])
        >>> polygon_sdf(torch.tensor([[1., 1.], [4., 1.]]), sq).squeeze(-1).tolist()
        [-1.0, 2.0]
    """
    del nverts
    a, d = polygon_edges(obstacles.to(points.dtype))
    return _sdf_core(points, _edge_fields(a, d))


def edge_table(obstacles: torch.Tensor) -> torch.Tensor:
    """The non-degenerate edges of all polygons, flattened: ``[E, 8]`` for :func:`min_polygon_sdf`.

    Examples:
        >>> sq = torch.tensor([[[0., 0.], [2., 0.], [2., 2.], [2., 2.]]])  # a padded triangle
        >>> edge_table(sq).shape
        torch.Size([3, 8])
    """
    a, d = polygon_edges(obstacles)
    keep = (d * d).sum(-1) > _EPS
    return _edge_fields(a[keep], d[keep])


def min_polygon_sdf(points: torch.Tensor, table: torch.Tensor) -> torch.Tensor:
    """Signed distance to the nearest of several pairwise disjoint polygons: ``[...]``.

    Equals ``polygon_sdf(points, obstacles).amin(-1)`` when no two polygons overlap
    (inside one polygon its own boundary is the nearest edge, and the total crossing
    count is odd exactly inside one), with one flattened edge list instead of padded
    per-polygon ones. ``table`` comes from :func:`edge_table`; with no edges the
    distance is ``inf``.

    Examples:
        >>> sq = torch.tensor([[[0., 0.], [2., 0.], [2., 2.], [0., 2.]],
        ...                    [[5., 0.], [6., .5], [5., 1.], [5., 1.]]])  # padded triangle
        >>> min_polygon_sdf(torch.tensor([[1., 1.], [4., 0.5]]), edge_table(sq)).tolist()
        [-1.0, 1.0]
    """
    if table.shape[0] == 0:
        return torch.full(points.shape[:-1], math.inf, dtype=points.dtype, device=points.device)
    return _sdf_core(points, table.to(points.dtype))


def _segment_clamps(n_seg: int, extend_ends: tuple[bool, bool], like: torch.Tensor
                    ) -> tuple[torch.Tensor | float, torch.Tensor | float]:
    """Per-segment bounds of the projection parameter (rays at extended ends)."""
    if not (extend_ends[0] or extend_ends[1]):
        return 0.0, 1.0
    lo = torch.zeros(n_seg, dtype=like.dtype, device=like.device)
    hi = torch.ones(n_seg, dtype=like.dtype, device=like.device)
    if extend_ends[0]:
        lo[0] = -math.inf
    if extend_ends[1]:
        hi[-1] = math.inf
    return lo, hi


def segment_fields(centerline: torch.Tensor) -> torch.Tensor:
    """Per-segment constants ``[6, N - 1]`` of a centerline: ``ax, ay, dx, dy, dx/|d|^2,
    dy/|d|^2`` (segment starts, vectors, scaled vectors), as :func:`road_distance` computes
    them on every call; computed once per map, the distances are the same, bit for bit."""
    a = centerline[:-1]
    d = centerline[1:] - a
    ax, ay, dx, dy = a[:, 0], a[:, 1], d[:, 0], d[:, 1]
    inv_len2 = 1.0 / (dx * dx + dy * dy).clamp_min(_EPS)
    return torch.stack([ax, ay, dx, dy, dx * inv_len2, dy * inv_len2])


def _segment_projection(points: torch.Tensor, centerline: torch.Tensor | None,
                        extend_ends: tuple[bool, bool], fields: torch.Tensor | None = None,
                        clamps: tuple | None = None):
    if fields is None:
        fields = segment_fields(centerline.to(points.dtype))
    ax, ay, dx, dy, dxn, dyn = fields.unbind(0)
    px, py = points.unsqueeze(-2).unbind(-1)  # [..., 1] each
    wx = px - ax  # [..., S]
    wy = py - ay
    lo, hi = _segment_clamps(ax.shape[0], extend_ends, fields) if clamps is None else clamps
    t = torch.addcmul(wx * dxn, wy, dyn)
    t = t.clamp_(lo, hi) if isinstance(lo, float) else torch.clamp(t, lo, hi)
    ex = torch.addcmul(wx, t, dx, value=-1.0)
    ey = torch.addcmul(wy, t, dy, value=-1.0)
    return wx, wy, dx, dy, t, torch.addcmul(ex * ex, ey, ey)


def road_distance(points: torch.Tensor, centerline: torch.Tensor,
                  extend_ends: tuple[bool, bool] = (True, True)) -> torch.Tensor:
    """Unsigned distance from each point to the centerline: ``|lateral|`` of :func:`road_offset`.

    Cheaper than :func:`road_offset` (no sign, no arc length): what a cost needs.

    Examples:
        >>> road_distance(torch.tensor([[-1.5, 4.0]]), torch.tensor([[0., 0.], [0., 10.]])).tolist()
        [1.5]
    """
    return _sqrt(_segment_projection(points, centerline, extend_ends)[-1].amin(-1))


def road_distance_from_fields(points: torch.Tensor, fields: torch.Tensor,
                              clamps: tuple) -> torch.Tensor:
    """:func:`road_distance` from precomputed :func:`segment_fields` and the projection's
    per-segment ``clamps`` (``(lo, hi)``: floats ``0, 1`` or tensors with ``-inf``/``inf``
    at an extended end), equal bit for bit."""
    return _sqrt(_segment_projection(points, None, (False, False), fields, clamps)[-1].amin(-1))


def road_offset(points: torch.Tensor, centerline: torch.Tensor,
                extend_ends: tuple[bool, bool] = (True, True)) -> tuple[torch.Tensor, torch.Tensor]:
    """Signed lateral offset from and arc length along an open centerline polyline.

    Each point is projected onto every segment (not onto the nearest vertex); the
    closest projection wins. The lateral offset is the signed distance to that closest
    point, positive to the left of the driving direction (from the first vertex to the
    last). With ``extend_ends``, the first and last segments extend as rays beyond the
    road's ends, so a point behind the start (or past the end) gets its perpendicular
    offset and a negative (or beyond-length) arc length.

    Args:
        points: ``[..., 2]``.
        centerline: ``[N, 2]``, ``N >= 2``, no repeated consecutive vertices.
        extend_ends: whether to extend the (start, end) segment beyond the polyline.

    Returns:
        ``(lateral[...], arc_length[...])``.

    Examples:
        >>> cl = torch.tensor([[0., 0.], [0., 10.]])  # a straight road along +y
        >>> lat, s = road_offset(torch.tensor([[-1.5, 4.0], [2.0, -3.0]]), cl)
        >>> [round(v, 4) for v in lat.tolist()], [round(v, 4) for v in s.tolist()]
        ([1.5, -2.0], [4.0, -3.0])
    """
    wx, wy, dx, dy, t, d2 = _segment_projection(points, centerline, extend_ends)
    i = d2.argmin(-1, keepdim=True)
    idx = i.squeeze(-1)
    cl = centerline.to(points.dtype)
    seg_len = (cl[1:] - cl[:-1]).norm(dim=-1)
    cum = torch.cat([seg_len.new_zeros(1), torch.cumsum(seg_len, 0)[:-1]])
    cross = torch.gather(torch.addcmul(dx * wy, dy, wx, value=-1.0), -1, i).squeeze(-1)
    dist = torch.gather(d2, -1, i).squeeze(-1).sqrt()
    lateral = torch.where(cross >= 0, dist, -dist)
    arc = cum[idx] + torch.gather(t, -1, i).squeeze(-1) * seg_len[idx]
    return lateral, arc


def road_borders(centerline: torch.Tensor, half_width: float | torch.Tensor
                 ) -> tuple[torch.Tensor, torch.Tensor]:
    """Left and right border polylines ``[N, 2]`` (miter offsets of the centerline).

    At each interior vertex the offset direction bisects the adjacent segment normals
    and is lengthened so that both adjacent border segments lie exactly ``half_width``
    from their centerline segment.

    Examples:
        >>> left, right = road_borders(torch.tensor([[0., 0.], [0., 10.]]), 4.0)
        >>> left[0].tolist(), right[0].tolist()
        ([-4.0, 0.0], [4.0, 0.0])
    """
    cl = centerline
    d = cl[1:] - cl[:-1]
    d = d / d.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    n_seg = torch.stack([-d[:, 1], d[:, 0]], -1)  # left normals of the segments
    n_prev = torch.cat([n_seg[:1], n_seg], 0)
    n_next = torch.cat([n_seg, n_seg[-1:]], 0)
    bis = n_prev + n_next
    bis = bis / bis.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    cos_half = (bis * n_next).sum(-1, keepdim=True).clamp_min(0.2)  # caps very sharp miters
    off = bis / cos_half * torch.as_tensor(half_width, dtype=cl.dtype, device=cl.device)
    return cl + off, cl - off


def _ray_hits(ox, oy, rx, ry, seg_a: torch.Tensor, seg_d: torch.Tensor) -> torch.Tensor:
    """Smallest ray parameter ``t >= 0`` hitting any segment; ``inf`` when none: ``[..., B]``."""
    ax = seg_a[:, 0]
    ay = seg_a[:, 1]
    ex = seg_d[:, 0]
    ey = seg_d[:, 1]
    rx = rx[..., None]  # [..., B, 1]
    ry = ry[..., None]
    wx = ax - ox[..., None, None]  # [..., 1, G]
    wy = ay - oy[..., None, None]
    denom = rx * ey - ry * ex  # [..., B, G]
    ok = denom.abs() > 1e-9
    inv = 1.0 / torch.where(ok, denom, torch.ones_like(denom))
    t = (wx * ey - wy * ex) * inv
    u = (wx * ry - wy * rx) * inv
    valid = ok & (t >= 0) & (u >= 0) & (u <= 1)
    return torch.where(valid, t, torch.full_like(t, math.inf)).amin(-1)


def ray_ranges(pose: torch.Tensor, n_beams: int, max_range: float, obstacles: torch.Tensor,
               nverts: torch.Tensor | None, centerline: torch.Tensor,
               half_width: float | torch.Tensor, fov: float = 2 * math.pi) -> torch.Tensor:
    """Simulated range finder: distance along each beam to the first obstacle edge or border.

    Beams are spread evenly over ``fov`` centred on the heading: for the full circle
    (the default) beam 0 points straight ahead and beams go counter-clockwise; for a
    smaller ``fov`` they run from ``yaw - fov/2`` to ``yaw + fov/2`` inclusive. The
    road's end caps are open (no reading).

    Args:
        pose: ``[..., 3]`` ``(x, y, yaw)`` (a 4th ``v`` column is ignored).
        n_beams: number of beams ``B``.
        max_range: readings are clipped to this (also the reading when nothing is hit).
        obstacles: ``[M, Vmax, 2]`` padded polygons.
        nverts: ``[M]`` vertex counts (see the module docstring).
        centerline: ``[N, 2]`` road centerline.
        half_width: road half-width.
        fov: angular field of view (rad).

    Returns:
        ``[..., B]`` ranges in ``[0, max_range]``.

    Examples:
        >>> cl = torch.tensor([[0., 0.], [0., 50.]])
        >>> wall = torch.tensor([[[-5., 10.], [5., 10.], [5., 11.], [-5., 11.]]])
        >>> r = ray_ranges(torch.tensor([0., 5., math.pi / 2]), 4, 30.0, wall, None, cl, 4.0)
        >>> [round(v, 4) for v in r.tolist()]  # ahead, left, behind (open end cap), right
        [5.0, 4.0, 30.0, 4.0]
    """
    del nverts
    dtype, device = pose.dtype, pose.device
    if fov >= 2 * math.pi - 1e-9:
        rel = torch.arange(n_beams, dtype=dtype, device=device) * (2 * math.pi / n_beams)
    elif n_beams == 1:
        rel = torch.zeros(1, dtype=dtype, device=device)
    else:
        rel = torch.linspace(-fov / 2, fov / 2, n_beams, dtype=dtype, device=device)
    ang = pose[..., 2, None] + rel  # [..., B]
    rx, ry = torch.cos(ang), torch.sin(ang)
    ox, oy = pose[..., 0], pose[..., 1]
    cl = centerline.to(dtype)
    left, right = road_borders(cl, half_width)
    seg_a = [left[:-1], right[:-1]]
    seg_d = [left[1:] - left[:-1], right[1:] - right[:-1]]
    if obstacles.shape[0] > 0:
        a, d = polygon_edges(obstacles.to(dtype))
        seg_a.append(a.reshape(-1, 2))
        seg_d.append(d.reshape(-1, 2))
    t = _ray_hits(ox, oy, rx, ry, torch.cat(seg_a), torch.cat(seg_d))
    return t.clamp(max=max_range)


def vehicle_hits(points: torch.Tensor, radius: float, obstacles: torch.Tensor,
                 nverts: torch.Tensor | None = None, centerline: torch.Tensor | None = None,
                 half_width: float | torch.Tensor | None = None) -> torch.Tensor:
    """Whether a vehicle disc of ``radius`` centred at each point touches an obstacle.

    With ``centerline`` and ``half_width`` given, leaving the road (any part of the disc
    beyond a border) also counts as a hit.

    Returns:
        ``[...]`` bool.

    Examples:
        >>> sq = torch.tensor([[[0., 0.], [2., 0.], [2., 2.], [0., 2.]]])
        >>> vehicle_hits(torch.tensor([[2.5, 1.0], [3.5, 1.0]]), 1.0, sq).tolist()
        [True, False]
    """
    if obstacles.shape[0] > 0:
        hit = (polygon_sdf(points, obstacles, nverts) < radius).any(-1)
    else:
        hit = torch.zeros(points.shape[:-1], dtype=torch.bool, device=points.device)
    if centerline is not None:
        if half_width is None:
            raise ValueError("vehicle_hits: half_width is required together with centerline")
        lat, _ = road_offset(points, centerline)
        hit = hit | (lat.abs() + radius > torch.as_tensor(half_width, dtype=lat.dtype,
                                                          device=lat.device))
    return hit
