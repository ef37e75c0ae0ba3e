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
    """Saves a PNG of driven paths (``{label: (T, 2)}``) over the centerline and borders."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 8), dpi=110)
    left, right = track_borders(track)
    for b in (left, right):
        ax.plot(*np.vstack([b, b[:1]]).T, color="0.55", lw=0.8)
    ax.plot(*np.vstack([track.xy, track.xy[:1]]).T, "--", color="0.3", lw=0.8, label="centerline")
    for label, xy in paths.items():
        suffix = " (failed)" if label in failed else ""
        ax.plot(xy[:, 0], xy[:, 1], lw=1.2, label=f"{label}{suffix}")
        if label in failed and len(xy):
            ax.plot(xy[-1, 0], xy[-1, 1], "x", ms=10, mew=2, color="red")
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
    """Saves a PNG histogram of cost evaluations per solve for each warm start."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    bins = np.linspace(0, cap, min(cap, 50) + 1)
    for label, n in evals.items():
        ax.hist(n, bins=bins, alpha=0.55, label=f"{label} (mean {np.mean(n):.1f})")
    ax.set_xlabel("cost evaluations per solve")
    ax.set_ylabel("solves")
    ax.set_title(title or f"evaluations per solve, cap {cap}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = atomic_write(path, lambda p: fig.savefig(p, format="png"))
    plt.close(fig)
    return out
