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
               title: str = "", failed: Sequence[str] = ()) -> Path:
    """Saves a PNG of driven paths (``{label: (T, 2)}``) over the centerline and borders.

    Each method keeps its colour and line style of every other figure
    (:func:`~torchrl_warmstart.infra.plotting.method_style`); a failed lap ends in a cross.
    """
    from torchrl_warmstart.infra.plotting import _order, method_style

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 8), dpi=110)
    left, right = track_borders(track)
    for b in (left, right):
        ax.plot(*np.vstack([b, b[:1]]).T, color="0.55", lw=0.8)
    ax.plot(*np.vstack([track.xy, track.xy[:1]]).T, "-", color="0.8", lw=0.6, label="centerline")
    for label in _order(paths):
        xy = paths[label]
        suffix = " (failed)" if label in failed else ""
        style = method_style(label)
        ax.plot(xy[:, 0], xy[:, 1], lw=1.4, label=f"{label}{suffix}", **style)
        if label in failed and len(xy):
            ax.plot(xy[-1, 0], xy[-1, 1], "x", ms=10, mew=2.5, color=style["color"], zorder=5)
    ax.plot(*track.xy[0], "o", color="k", label="start")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or track.name)
    ax.legend(loc="best", fontsize=8)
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
