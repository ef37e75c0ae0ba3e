"""MPPI navigation figures: a map with every method's driven path (:func:`nav_paths`) and a
grid of maps (:func:`nav_overview`).

Examples:
    >>> from torchrl_warmstart.problems.navigation.maps import list_maps
    >>> nav_overview(list_maps(), "/tmp/maps.png")  # doctest: +SKIP
    PosixPath('/tmp/maps.png')
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.plotting import (RecordSource, _grid_figure, _order, _plt, _records,
                                              _save, _save_xy_grid, method_color)

__all__ = ["nav_paths", "nav_overview"]

log = get_logger(__name__)


def _nav_map(nav_map: Any, root: str | os.PathLike | None = None):
    from torchrl_warmstart.problems.navigation.maps.io import get_map

    if isinstance(nav_map, (str, os.PathLike)):
        return get_map(str(nav_map), root=root)
    return nav_map


def nav_paths(nav_map: Any, paths_by_method: Mapping[str, RecordSource],
              path: str | os.PathLike, title: str = "",
              map_root: str | os.PathLike | None = None) -> Path:
    """Saves an MPPI navigation map with each method's driven path, hit steps marked.

    Args:
        nav_map: a :class:`~torchrl_warmstart.problems.navigation.maps.NavMap` or a shipped map's
        name.
        paths_by_method: ``{method: episode record CSV path or records}`` with columns
            ``x``, ``y`` and optionally ``hit`` (non-zero where the vehicle touches an
            obstacle or leaves the road). An unreadable one is skipped with a warning.
        path: PNG to write.
        title: axis title (default: the map's name).
        map_root: directory with ``train/`` and ``test/`` maps replacing the shipped ones.

    Examples:
        >>> nav_paths("curved_2", {"full": "run/eval/episodes/curved_2/"
        ...           "learned_cap200_spawn0_seed0.csv"}, "/tmp/nav.png")  # doctest: +SKIP
        PosixPath('/tmp/nav.png')
    """
    from torchrl_warmstart.problems.navigation.maps.plot import draw_map

    nav_map = _nav_map(nav_map, map_root)
    plt = _plt()
    cl = nav_map.centerline
    span = cl.max(0) - cl.min(0) + 2 * nav_map.half_width + 2.0
    h = 8.0
    w = float(np.clip(h * span[0] / max(span[1], 1e-6), 3.0, 12.0))
    fig, ax = plt.subplots(figsize=(w + 2.6, h))
    draw_map(ax, nav_map)
    for m in _order(paths_by_method):
        r = _records(paths_by_method[m], f"nav {nav_map.name}/{m}", ("x", "y"))
        if r is None:
            continue
        c = method_color(m)
        hits = np.flatnonzero(r["hit"] > 0) if "hit" in r else np.array([], dtype=int)
        ax.plot(r["x"], r["y"], lw=1.5, color=c, label=f"{m} ({len(hits)} hit steps)")
        ax.plot(r["x"][-1], r["y"][-1], "s", ms=4, color=c)
        if len(hits):
            ax.plot(r["x"][hits], r["y"][hits], "x", ms=6, mew=1.5, color=c)
    ax.plot([], [], "x", color="k", label="hit step")
    ax.plot([], [], "s", color="k", ms=4, label="episode end")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or nav_map.name, fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, borderaxespad=0)
    fig.tight_layout()
    return _save(fig, path)


def nav_overview(maps: Sequence[Any], path: str | os.PathLike, max_cols: int = 5,
                 map_root: str | os.PathLike | None = None,
                 splits: Mapping[str, str] | None = None) -> Path | None:
    """Saves a grid of navigation maps (road, obstacles, spawns, goal).

    Args:
        maps: :class:`~torchrl_warmstart.problems.navigation.maps.NavMap` objects or map names;
        one that
            cannot be loaded is skipped with a warning.
        path: PNG to write.
        max_cols: subplots per row.
        map_root: directory replacing the shipped maps.
        splits: optional ``{map name: split label}`` added to the titles.

    Returns:
        The written path, or ``None`` when no map could be loaded.

    Examples:
        >>> from torchrl_warmstart.problems.navigation.maps import list_maps
        >>> nav_overview(list_maps(), "/tmp/maps.png")  # doctest: +SKIP
        PosixPath('/tmp/maps.png')
    """
    from torchrl_warmstart.problems.navigation.maps.plot import draw_map

    loaded = []
    for m in maps:
        try:
            loaded.append(_nav_map(m, map_root))
        except (OSError, ValueError) as err:
            log.warning("nav overview: map %r skipped (%s)", m, err)
    if not loaded:
        log.warning("nav overview: no map could be loaded; %s not written", path)
        return None
    fig, axes = _grid_figure(len(loaded), max_cols, (3.2, 5.0))
    for ax, nm in zip(axes, loaded):
        draw_map(ax, nm)
        split = (splits or {}).get(nm.name)
        ax.set_title(f"{nm.name}" + (f" ({split})" if split else ""), fontsize=10)
        ax.tick_params(labelsize=7)
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="lower right", fontsize=8)
    return _save_xy_grid(fig, path)
