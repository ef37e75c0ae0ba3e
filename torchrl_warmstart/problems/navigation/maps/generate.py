"""Seeded generator of navigation maps, and the shipped train/test map sets.

A map is a road (straight along +y, or smoothly curved) with 6-12 random polygon
obstacles, a left and a right spawn near the start and a goal disc near the end.
Obstacles are placed one at a time; one that would leave no way for a vehicle disc
from every spawn to the goal is re-drawn: on a coarse grid, the road shrunk by the
vehicle radius minus the obstacles inflated by it plus a clearance must connect them
(4-connectivity, so no diagonal squeezes).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.problems.navigation.maps.geometry import polygon_sdf
from torchrl_warmstart.problems.navigation.maps.navmap import MAP_KINDS, NavMap

__all__ = ["generate_map", "generate_map_sets", "path_exists", "TRAIN_MAPS", "TEST_MAPS"]

log = get_logger(__name__)

#: ``(kind, seed)`` of the training maps (2 straight + 2 curved).
TRAIN_MAPS = (("straight", 0), ("straight", 1), ("curved", 2), ("curved", 3))
#: ``(kind, seed)`` of the held-out test maps (3 + 3, seeds never used in training).
TEST_MAPS = (("straight", 100), ("straight", 101), ("straight", 102),
             ("curved", 103), ("curved", 104), ("curved", 105))


def _resample(xy: np.ndarray, spacing: float) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    n = max(int(round(s[-1] / spacing)), 1) + 1
    q = np.linspace(0.0, s[-1], n)
    return np.c_[np.interp(q, s, xy[:, 0]), np.interp(q, s, xy[:, 1])]


def _centerline(rng: np.random.Generator, kind: str, length: float, spacing: float) -> np.ndarray:
    if kind == "straight":  # two points: exact, and the cheapest for the MPPI cost
        return np.array([[0.0, 0.0], [0.0, length]])
    ds = 0.25
    s = np.arange(0.0, length + ds / 2, ds)
    kappa = np.zeros_like(s)
    for _ in range(3):
        period = rng.uniform(30.0, 90.0)
        kappa += rng.uniform(-1, 1) * np.sin(2 * np.pi * s / period + rng.uniform(0, 2 * np.pi))
    kappa *= np.clip(s / 10.0, 0.0, 1.0)  # straight first metres: spawns side by side
    kappa *= rng.uniform(1 / 40, 1 / 18) / max(np.abs(kappa).max(), 1e-9)  # min radius 18-40 m
    yaw = np.concatenate([[0.0], np.cumsum(kappa[:-1] * ds)])
    lim = 1.2  # keep the heading within ~70 deg of +y: the road never folds back on itself
    if np.abs(yaw).max() > lim:
        yaw *= lim / np.abs(yaw).max()
    yaw += np.pi / 2
    xy = np.c_[np.concatenate([[0.0], np.cumsum(np.cos(yaw[:-1]) * ds)]),
               np.concatenate([[0.0], np.cumsum(np.sin(yaw[:-1]) * ds)])]
    return _resample(xy, spacing)


def _frame_at(cl: np.ndarray, s_query: float) -> tuple[np.ndarray, float]:
    """Point and heading of the centerline at arc length ``s_query``."""
    seg = np.diff(cl, axis=0)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*seg.T))])
    i = int(np.clip(np.searchsorted(s, s_query) - 1, 0, len(seg) - 1))
    t = (s_query - s[i]) / max(s[i + 1] - s[i], 1e-12)
    return cl[i] + t * seg[i], float(math.atan2(seg[i, 1], seg[i, 0]))


def _polygon(rng: np.random.Generator, center: np.ndarray, radius: float) -> np.ndarray:
    """A random convex or star-shaped polygon (counter-clockwise, 3-8 vertices)."""
    rot = rng.uniform(0, 2 * np.pi)
    if rng.random() < 0.5:  # convex: hull of points near a circle
        from scipy.spatial import ConvexHull

        k = int(rng.integers(3, 9))
        ang = rot + np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = radius * rng.uniform(0.75, 1.0, k)
        pts = np.c_[rad * np.cos(ang), rad * np.sin(ang)]
        try:
            hull = ConvexHull(pts)
        except Exception:  # noqa: BLE001 - degenerate draw (collinear points): use a triangle
            a = rot + np.array([0.0, 2.1, 4.2])
            return center + radius * np.c_[np.cos(a), np.sin(a)]
        poly = pts[hull.vertices]
        if len(poly) < 3 or abs(hull.volume) < 0.15 * radius**2:
            a = rot + np.array([0.0, 2.1, 4.2])
            return center + radius * np.c_[np.cos(a), np.sin(a)]
        return center + poly
    k = int(rng.integers(5, 9))  # star-shaped: sorted angles, alternating radii
    ang = rot + (np.arange(k) + rng.uniform(-0.3, 0.3, k)) * (2 * np.pi / k)
    rad = np.where(np.arange(k) % 2 == 0, rng.uniform(0.8, 1.0, k), rng.uniform(0.35, 0.7, k))
    rad *= radius
    return center + np.c_[rad * np.cos(ang), rad * np.sin(ang)]


def _road_grid(cl: np.ndarray, step: float, lat_max: float) -> np.ndarray:
    """Curvilinear grid ``[n_s, n_lat, 2]``: rows along the road, columns across it."""
    seg = np.diff(cl, axis=0)
    s_v = np.concatenate([[0.0], np.cumsum(np.hypot(*seg.T))])
    h_seg = np.unwrap(np.arctan2(seg[:, 1], seg[:, 0]))
    h_v = np.concatenate([[h_seg[0]], (h_seg[:-1] + h_seg[1:]) / 2, [h_seg[-1]]])
    s = np.arange(0.0, s_v[-1] + 1e-9, step)
    x, y = np.interp(s, s_v, cl[:, 0]), np.interp(s, s_v, cl[:, 1])
    h = np.interp(s, s_v, h_v)
    lat = np.arange(-lat_max, lat_max + 1e-9, step)
    lat = lat - (lat[0] + lat[-1]) / 2  # centred
    return np.stack([x[:, None] - np.sin(h)[:, None] * lat, y[:, None] + np.cos(h)[:, None] * lat],
                    -1)


def path_exists(nav_map: NavMap, vehicle_radius: float = 1.0, clearance: float = 0.5,
                grid: float = 0.5) -> bool:
    """Whether a disc of ``vehicle_radius`` can drive from every spawn to the goal.

    Grid nodes (a curvilinear grid along the road, ``grid`` apart) at least
    ``vehicle_radius`` inside the road borders and ``vehicle_radius + clearance`` from
    every obstacle are free; every spawn and the goal disc must reach a common
    4-connected component of free nodes.

    Examples:
        >>> path_exists(generate_map(0))
        True
    """
    from scipy import ndimage

    pts_np = _road_grid(nav_map.centerline, grid, nav_map.half_width - vehicle_radius - 1e-6)
    free_np = np.ones(pts_np.shape[:2], dtype=bool)
    if nav_map.num_obstacles:
        t = nav_map.to_tensors(dtype=torch.float64)
        sdf = polygon_sdf(torch.as_tensor(pts_np), t["obstacles"]).amin(-1)
        free_np = sdf.numpy() > vehicle_radius + clearance
    labels, _ = ndimage.label(free_np)

    def comps_near(p: np.ndarray, r: float) -> set[int]:
        d = np.hypot(pts_np[..., 0] - p[0], pts_np[..., 1] - p[1])
        return set(labels[(d <= r) & free_np].tolist())

    goal = comps_near(nav_map.goal_center, nav_map.goal_radius)
    if not goal:
        return False
    return all(comps_near(np.asarray(s[:2]), max(grid, 0.75)) & goal for s in nav_map.spawns)


def generate_map(seed: int, kind: str = "straight", length: float | None = None,
                 half_width: float = 4.0, n_obstacles: int | None = None, spacing: float = 2.0,
                 goal_radius: float = 3.0, vehicle_radius: float = 1.0, clearance: float = 0.5,
                 grid: float = 0.5,
                 max_tries: int = 200, name: str | None = None) -> NavMap:
    """Generates a seeded map; the same arguments always give the same map.

    Args:
        seed: RNG seed.
        kind: ``"straight"`` (along +y) or ``"curved"`` (min radius 18-40 m).
        length: road length (default: uniform in 60-100 m).
        half_width: road half-width (m).
        n_obstacles: number of polygons (default: uniform in 6-12).
        spacing: centerline vertex spacing of curved roads (m); a straight road's
            centerline is its two end points.
        goal_radius: goal disc radius (m); the default 3 m spans the lateral range a
            vehicle disc of radius 1 can occupy on a 4 m half-width road.
        vehicle_radius: the disc that must fit through (path check and clearances).
        clearance: extra free space the path check requires around obstacles (m), so
            that every gap left open is at least ``2 (vehicle_radius + clearance)`` wide.
        grid: grid step of the path check (m).
        max_tries: candidate draws per obstacle before giving up.
        name: map name (default ``<kind>_<seed>``).

    Raises:
        ValueError: unknown ``kind``.
        RuntimeError: no passable obstacle layout within the draws.

    Examples:
        >>> m = generate_map(3, "curved")
        >>> m.kind, 6 <= m.num_obstacles <= 12, 60 <= m.length <= 101
        ('curved', True, True)
    """
    if kind not in MAP_KINDS:
        raise ValueError(f"unknown map kind {kind!r}; use one of {MAP_KINDS}")
    rng = np.random.default_rng([seed, MAP_KINDS.index(kind)])
    length = float(rng.uniform(60.0, 100.0) if length is None else length)
    n_obs = int(rng.integers(6, 13) if n_obstacles is None else n_obstacles)
    cl = _centerline(rng, kind, length, spacing)
    road_len = float(np.hypot(*np.diff(cl, axis=0).T).sum())
    s_spawn, s_goal = 6.0, road_len - 6.0
    p0, h0 = _frame_at(cl, s_spawn)
    n0 = np.array([-math.sin(h0), math.cos(h0)])
    spawns = [(*(p0 + n0 * half_width / 2), h0), (*(p0 - n0 * half_width / 2), h0)]
    goal, _ = _frame_at(cl, s_goal)
    name = name or f"{kind}_{seed}"
    obstacles: list[np.ndarray] = []
    circles: list[tuple[np.ndarray, float]] = []
    rejected = 0
    for _ in range(max_tries * n_obs):
        if len(obstacles) == n_obs:
            break
        r = float(rng.uniform(0.5, 2.5))
        s = float(rng.uniform(s_spawn + 10.0, s_goal - 4.0))
        mode = rng.random()
        if mode < 0.35:  # near the road centre
            lat = float(rng.normal(0.0, 0.6))
        elif mode < 0.7:  # near a border (possibly sticking out of the road)
            lat = float(rng.choice([-1.0, 1.0]) * (half_width - rng.uniform(-0.5, 1.0)))
        else:
            lat = float(rng.uniform(-half_width, half_width))
        p, h = _frame_at(cl, s)
        c = p + lat * np.array([-math.sin(h), math.cos(h)])
        if any(np.hypot(c[0] - sx, c[1] - sy) < r + vehicle_radius + 2.0 for sx, sy, _ in spawns):
            continue
        if np.hypot(*(c - goal)) < r + goal_radius + vehicle_radius:
            continue
        poly = _polygon(rng, c, r)
        # keep bounding circles (about the vertex mean) apart: the polygons are then
        # disjoint, which the MPPI cost's single-edge-list SDF relies on for speed
        pc = poly.mean(0)
        pr = float(np.hypot(*(poly - pc).T).max())
        if any(np.hypot(*(pc - c2)) < pr + r2 + 0.5 for c2, r2 in circles):
            continue
        trial = NavMap(name=name, kind=kind, centerline=cl, half_width=half_width,
                       obstacles=obstacles + [poly], spawns=spawns, goal_center=goal,
                       goal_radius=goal_radius, seed=seed, source=f"generated:{kind}:{seed}")
        if not path_exists(trial, vehicle_radius, clearance, grid):  # this one would block
            rejected += 1
            continue
        obstacles.append(poly)
        circles.append((pc, pr))
    if len(obstacles) < n_obs:
        raise RuntimeError(f"could not place {n_obs} passable obstacles on map {name!r} in "
                           f"{max_tries * n_obs} draws; lower n_obstacles or widen the road")
    log.debug("map %s: %d obstacle(s) rejected for blocking the way", name, rejected)
    return NavMap(name=name, kind=kind, centerline=cl, half_width=half_width, obstacles=obstacles,
                  spawns=spawns, goal_center=goal, goal_radius=goal_radius, seed=seed,
                  source=f"generated:{kind}:{seed}")


def generate_map_sets(root: str | Path | None = None, plots: bool = True) -> dict[str, list[Path]]:
    """Writes the training and test maps as JSON (and a PNG of each) under ``root``.

    ``root`` defaults to ``<repo>/assets/maps``; maps go to ``root/train`` and
    ``root/test`` (see :data:`TRAIN_MAPS`, :data:`TEST_MAPS`).

    Returns:
        ``{"train": [json paths], "test": [json paths]}``.
    """
    from torchrl_warmstart.problems.navigation.maps.io import maps_dir, save_map

    root = Path(root) if root is not None else maps_dir()
    out: dict[str, list[Path]] = {}
    for split, specs in (("train", TRAIN_MAPS), ("test", TEST_MAPS)):
        out[split] = []
        for kind, seed in specs:
            m = generate_map(seed, kind)
            p = save_map(m, root / split / f"{m.name}.json")
            if plots:
                from torchrl_warmstart.problems.navigation.maps.plot import plot_map

                plot_map(m, p.with_suffix(".png"), title=f"{split}: {m.name}")
            log.info("%s/%s: %s road %.1f m, %d obstacles -> %s", split, m.name, kind, m.length,
                     m.num_obstacles, p)
            out[split].append(p)
    return out
