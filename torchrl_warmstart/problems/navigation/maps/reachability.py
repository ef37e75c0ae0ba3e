"""Whether a vehicle disc can drive from every spawn of a map to its goal.

Used by the generator (an obstacle that blocks the way is re-drawn) and by the map
loader (a map no vehicle can drive is refused).
"""
from __future__ import annotations

import numpy as np
import torch

from torchrl_warmstart.problems.navigation.maps.geometry import polygon_sdf
from torchrl_warmstart.problems.navigation.maps.navmap import NavMap

__all__ = ["path_exists"]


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
        >>> from torchrl_warmstart.problems.navigation.maps.generate import generate_map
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
