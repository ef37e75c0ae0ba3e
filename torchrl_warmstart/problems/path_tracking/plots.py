"""Figures: driven paths over the centerline, per-solve evaluation histograms."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.problems.path_tracking.tracks.track import Track

__all__ = ["plot_paths", "plot_eval_histogram", "track_borders"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def track_borders(track: Track) -> tuple[np.ndarray, np.ndarray]:
    """Left and right border polylines ``(N, 2)`` of a track."""
    h = track.seg_heading
    normal = np.c_[-np.sin(h), np.cos(h)]
    return track.xy + normal * track.w_left[:, None], track.xy - normal * track.w_right[:, None]


def plot_paths(track: Track, paths: Mapping[str, np.ndarray], path: str | os.PathLike,
               title: str = "", failed: Sequence[str] = (), zoom_m: float = 6.0) -> Path:
    """Saves a PNG of driven paths (``{label: (T, 2)}``) over the centerline and borders:
    the whole track, and a zoom on its tightest corner where the paths part (on the whole
    track they lie within centimetres of each other).

    Each method keeps its colour and line style of every other figure
    (:func:`~torchrl_warmstart.infra.plotting.method_style`); a failed lap ends in a cross.
    """
    from torchrl_warmstart.infra.plotting import _order, method_style

    plt = _pyplot()
    fig, (ax, az) = plt.subplots(1, 2, figsize=(13, 6.5), dpi=110,
                                 gridspec_kw={"width_ratios": [1.25, 1]})
    left, right = track_borders(track)
    radius = np.abs(track.curvature_radius())
    corner = track.xy[int(np.argmin(radius))]
    for a, lw in ((ax, 1.0), (az, 1.8)):
        for b in (left, right):
            a.plot(*np.vstack([b, b[:1]]).T, color="0.55", lw=0.8)
        a.plot(*np.vstack([track.xy, track.xy[:1]]).T, "-", color="0.8", lw=0.6,
               label="centerline")
        for label in _order(paths):
            xy = paths[label]
            suffix = " (failed)" if label in failed else ""
            style = method_style(label)
            a.plot(xy[:, 0], xy[:, 1], lw=lw, label=f"{label}{suffix}", **style)
            if label in failed and len(xy):
                a.plot(xy[-1, 0], xy[-1, 1], "x", ms=10, mew=2.5, color=style["color"], zorder=5)
        a.plot(*track.xy[0], "o", color="k", label="start")
        a.set_aspect("equal")
        a.set_xlabel("x (m)")
    ax.add_patch(plt.Rectangle(corner - zoom_m, 2 * zoom_m, 2 * zoom_m, fill=False, ec="k",
                               lw=0.8, ls="--"))
    az.set_xlim(corner[0] - zoom_m, corner[0] + zoom_m)
    az.set_ylim(corner[1] - zoom_m, corner[1] + zoom_m)
    az.set_title(f"tightest corner (R {float(radius.min()):.1f} m, dashed box)", fontsize=9)
    ax.set_ylabel("y (m)")
    ax.set_title(title or track.name)
    az.legend(loc="best", fontsize=8)
    fig.tight_layout()
    out = atomic_write(path, lambda p: fig.savefig(p, format="png"))
    plt.close(fig)
    return out


def plot_eval_histogram(evals: Mapping[str, np.ndarray], path: str | os.PathLike,
                        cap: int, title: str = "") -> Path:
    """Saves a PNG histogram of cost evaluations per solve for each warm start: outlines
    (no filled bars hiding each other), each method's mean as a dashed line."""
    from torchrl_warmstart.infra.plotting import _order, method_style

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    bins = np.linspace(0, cap, min(cap, 50) + 1)
    for label in _order(evals):
        n = np.asarray(evals[label], dtype=float)
        if not len(n):
            continue
        style = method_style(label)
        ax.hist(n, bins=bins, histtype="step", lw=1.6, color=style["color"],
                linestyle=style["linestyle"], label=f"{label} (mean {np.mean(n):.1f})")
        ax.axvline(float(np.mean(n)), color=style["color"], lw=1.0, ls="--")
    ax.set_xlabel("cost evaluations per solve")
    ax.set_ylabel("solves")
    ax.set_title(title or f"evaluations per solve, cap {cap}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = atomic_write(path, lambda p: fig.savefig(p, format="png"))
    plt.close(fig)
    return out
