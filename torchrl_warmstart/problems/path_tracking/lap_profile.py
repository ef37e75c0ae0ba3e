"""Where along a lap the warm starts differ: |xte| and evaluations per solve vs progress.

The driven paths of the three starts lie within centimetres of each other, so a map of
the track cannot tell them apart; :func:`plot_lap_profile` plots, against the lap
fraction, the tracking error and the solver's evaluations of each start (a moving mean
over about a metre of track), with the track's tightest corners shaded, so that where a
start saves effort or loses the line is visible. Written by the path-tracking problem's
evaluation figures as ``lap_profile_<track>_cap<cap>.png``.

Examples:
    >>> import numpy as np, tempfile, os
    >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
    >>> rec = {"progress": np.linspace(0, 1, 50), "xte": np.full(50, 0.02),
    ...        "n_evals": np.full(50, 60.0)}
    >>> p = plot_lap_profile(generate_track(0), {"zeros": rec},
    ...                      os.path.join(tempfile.mkdtemp(), "p.png"), cap=100)
    >>> p.name
    'p.png'
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from torchrl_warmstart.infra.io import atomic_write

__all__ = ["plot_lap_profile", "tightest_corners"]



def tightest_corners(track, n: int = 3, min_gap: float = 0.05) -> list[tuple[float, float]]:
    """The lap fractions ``(where, radius)`` of the ``n`` tightest corners, at least
    ``min_gap`` of a lap apart."""
    radius = np.abs(track.curvature_radius())
    frac = track.s_start / track.length
    out: list[tuple[float, float]] = []
    for i in np.argsort(radius):
        if all(abs(frac[i] - f) > min_gap and abs(abs(frac[i] - f) - 1) > min_gap for f, _ in out):
            out.append((float(frac[i]), float(radius[i])))
        if len(out) == n:
            break
    return out


def _smooth(x: np.ndarray, w: int) -> np.ndarray:
    if len(x) < 2 or w <= 1:
        return x
    w = min(w, len(x))
    k = np.ones(w) / w
    return np.convolve(np.pad(x, (w // 2, w - 1 - w // 2), mode="edge"), k, mode="valid")


def plot_lap_profile(track, records: Mapping[str, Mapping[str, np.ndarray]],
                     path: str | os.PathLike, cap: int, title: str = "",
                     failed: Sequence[str] = (), window_steps: int = 25) -> Path:
    """Saves |xte| and evaluations per solve along the lap, one line per start.

    Args:
        track: the :class:`~torchrl_warmstart.problems.path_tracking.tracks.Track`.
        records: per method, the episode's records (``progress``, ``xte``, ``n_evals``).
        path: the PNG to write.
        cap: the evaluation cap (a dotted line on the lower panel).
        title: figure title.
        failed: methods whose lap failed (marked where they stopped).
        window_steps: the moving mean's window, in steps.
    """
    from torchrl_warmstart.problems.path_tracking.plots import _pyplot

    plt = _pyplot()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 5.4), sharex=True)
    for where, radius in tightest_corners(track):
        for ax in (ax1, ax2):
            ax.axvspan(100 * where - 1.0, 100 * where + 1.0, color="0.88", lw=0)
        ax1.annotate(f"R {radius:.1f} m", (100 * where, 1.0), xycoords=("data", "axes fraction"),
                     ha="center", va="bottom", fontsize=7, color="0.35")
    from torchrl_warmstart.infra.plotting import _order, method_style

    for m in _order(records):
        r = records[m]
        prog = 100 * np.asarray(r["progress"], dtype=float)
        style = method_style(m)
        color = style["color"]
        xte = _smooth(np.abs(np.asarray(r["xte"], dtype=float)), window_steps)
        ev = _smooth(np.asarray(r["n_evals"], dtype=float), window_steps)
        label = f"{m} (mean |xte| {np.abs(r['xte']).mean():.3f} m, {np.mean(r['n_evals']):.1f} evals)"
        ax1.plot(prog, xte, lw=1.0, label=label + (" failed" if m in failed else ""), **style)
        ax2.plot(prog, ev, lw=1.0, **style)
        if m in failed and len(prog):
            ax1.plot(prog[-1], xte[-1], "x", ms=9, mew=2, color=color)
    ax1.set_ylabel("|xte| (m), moving mean")
    ax1.set_yscale("log")
    ax1.legend(fontsize=7, loc="upper left")
    ax2.axhline(cap, ls=":", color="k", lw=0.8)
    ax2.set_ylabel("evaluations per solve")
    ax2.set_xlabel("lap progress (%); shaded: the three tightest corners")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    fig.suptitle(title or track.name, fontsize=10)
    fig.tight_layout()
    out = atomic_write(path, lambda p: fig.savefig(p, format="png", dpi=110))
    plt.close(fig)
    return out
