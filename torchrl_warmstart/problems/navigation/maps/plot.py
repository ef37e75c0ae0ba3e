"""Pictures of navigation maps: road borders, obstacles, spawns, goal, optional driven paths."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping

import numpy as np
import torch

from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.problems.navigation.maps.geometry import road_borders
from torchrl_warmstart.problems.navigation.maps.navmap import NavMap

__all__ = ["plot_map", "draw_map"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_map(ax, nav_map: NavMap) -> None:
    """Draws ``nav_map`` onto a matplotlib axis (equal aspect)."""
    from matplotlib.patches import Circle, Polygon

    left, right = (b.numpy() for b in road_borders(torch.as_tensor(nav_map.centerline),
                                                    nav_map.half_width))
    ax.fill(np.r_[left[:, 0], right[::-1, 0]], np.r_[left[:, 1], right[::-1, 1]],
            color="0.93", zorder=0)
    for b in (left, right):
        ax.plot(b[:, 0], b[:, 1], color="0.35", lw=1.2)
    ax.plot(*nav_map.centerline.T, "--", color="0.6", lw=0.7)
    for poly in nav_map.obstacles:
        ax.add_patch(Polygon(poly, closed=True, fc="tab:red", ec="darkred", alpha=0.75, lw=0.8))
    for i, (x, y, yaw) in enumerate(nav_map.spawns):
        ax.plot(x, y, "o", color="k", ms=5)  # black: blue is the learned start's colour
        ax.arrow(x, y, 2.0 * np.cos(yaw), 2.0 * np.sin(yaw), head_width=0.6, color="k",
                 length_includes_head=True, label="spawns" if i == 0 else None)
    ax.add_patch(Circle(nav_map.goal_center, nav_map.goal_radius, fc="tab:green", alpha=0.35,
                        ec="darkgreen", label="goal"))
    ax.set_aspect("equal")


def plot_map(nav_map: NavMap, path: str | os.PathLike,
             paths: Mapping[str, np.ndarray] | None = None, title: str = "") -> Path:
    """Saves a PNG of the map, with optional driven paths ``{label: (T, 2)}`` on top.

    Examples:
        >>> import tempfile, pathlib
        >>> from torchrl_warmstart.problems.navigation.maps.generate import generate_map
        >>> p = plot_map(generate_map(0), pathlib.Path(tempfile.mkdtemp()) / "m.png")
        >>> p.stat().st_size > 0
        True
    """
    plt = _pyplot()
    cl = nav_map.centerline
    span = cl.max(0) - cl.min(0) + 2 * nav_map.half_width + 2.0
    h = 9.0
    w = float(np.clip(h * span[0] / max(span[1], 1e-6), 2.5, 12.0))
    fig, ax = plt.subplots(figsize=(w + 1.2, h), dpi=100)
    draw_map(ax, nav_map)
    for label, xy in (paths or {}).items():
        xy = np.asarray(xy)
        ax.plot(xy[:, 0], xy[:, 1], lw=1.3, label=label)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or nav_map.name, fontsize=9)
    ax.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    out = atomic_write(path, lambda p: fig.savefig(p, format="png"))
    plt.close(fig)
    return out
