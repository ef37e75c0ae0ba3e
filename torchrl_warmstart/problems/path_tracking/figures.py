"""Path-tracking figures: the track overview, the driven paths on the tightest corner of a
track (:func:`corner_window`, :func:`segment_paths`), and histograms of the cost
evaluations per solve (:func:`evals_histograms`).

Examples:
    >>> from torchrl_warmstart.problems.path_tracking.tracks import TRAIN_TRACKS, ZERO_SHOT_TRACKS
    >>> track_overview(TRAIN_TRACKS, ZERO_SHOT_TRACKS, "/tmp/tracks.png")  # doctest: +SKIP
    PosixPath('/tmp/tracks.png')
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.plotting import (RecordSource, _grid_figure, _order, _plt, _records,
                                              _save, _save_xy_grid, method_color)
from torchrl_warmstart.problems.path_tracking.tracks.track import Track

__all__ = ["track_overview", "corner_window", "segment_paths", "evals_histograms"]

log = get_logger(__name__)


def _draw_track(ax, track: Track, lw: float = 0.8, center: bool = True) -> None:
    from torchrl_warmstart.problems.path_tracking.plots import track_borders

    left, right = track_borders(track)
    for b in (left, right):
        ax.plot(*np.vstack([b, b[:1]]).T, color="0.35", lw=lw)
    if center:
        ax.plot(*np.vstack([track.xy, track.xy[:1]]).T, "--", color="0.55", lw=0.6 * lw,
                label="centerline")



def track_overview(train_tracks: Sequence[str | Track], test_tracks: Sequence[str | Track],
                   path: str | os.PathLike, track_dir: str | os.PathLike | None = None,
                   max_cols: int = 5) -> Path | None:
    """Saves a grid of every track (centerline, borders, start), titled with name and split.

    Tracks are names resolved with
    :func:`torchrl_warmstart.problems.path_tracking.tracks.get_track` (searching
    ``track_dir`` first) or :class:`Track` objects. A track that cannot be loaded is
    skipped with a warning.

    Args:
        train_tracks: tracks used for training (titled "train").
        test_tracks: held-out tracks (titled "zero-shot").
        path: PNG to write.
        track_dir: extra directory searched for track files.
        max_cols: subplots per row.

    Returns:
        The written path, or ``None`` when no track could be loaded.

    Examples:
        >>> from torchrl_warmstart.problems.path_tracking.tracks import (TRAIN_TRACKS,
        ...                                                              ZERO_SHOT_TRACKS)
        >>> track_overview(TRAIN_TRACKS, ZERO_SHOT_TRACKS, "/tmp/tracks.png")  # doctest: +SKIP
        PosixPath('/tmp/tracks.png')
    """
    from torchrl_warmstart.problems.path_tracking.tracks.registry import get_track

    loaded: list[tuple[Track, str]] = []
    for split, tracks in (("train", train_tracks), ("zero-shot", test_tracks)):
        for t in tracks:
            if isinstance(t, Track):
                loaded.append((t, split))
                continue
            try:
                loaded.append((get_track(str(t), track_dir), split))
            except (OSError, ValueError) as err:
                log.warning("track overview: track %r skipped (%s)", t, err)
    if not loaded:
        log.warning("track overview: no track could be loaded; %s not written", path)
        return None
    fig, axes = _grid_figure(len(loaded), max_cols, (3.6, 3.6))
    for ax, (track, split) in zip(axes, loaded):
        _draw_track(ax, track, lw=0.7)
        ax.plot(*track.xy[0], "o", color="tab:red", ms=4, label="start")
        d = track.xy[1] - track.xy[0]
        ax.annotate("", xy=track.xy[0] + 8 * d / np.hypot(*d), xytext=track.xy[0],
                    arrowprops=dict(arrowstyle="->", color="tab:red", lw=1.2))
        ax.set_aspect("equal")
        ax.set_title(f"{track.name} ({split})\n{track.length:.0f} m", fontsize=10,
                     color="black" if split == "train" else "tab:blue")
        ax.tick_params(labelsize=7)
    axes[0].legend(loc="best", fontsize=7)
    return _save_xy_grid(fig, path)


def corner_window(track: Track, half_size: float = 10.0, smooth_m: float = 10.0,
                  s_max: float | None = None) -> tuple[tuple[float, float, float, float], float]:
    """The box around the tightest corner of a track, and that corner's arc length.

    The curvature at each waypoint is the heading change over ``smooth_m`` metres of
    centerline centred on it, divided by that length (robust to waypoint noise); the
    tightest corner is its maximum magnitude. The box is ``2 * half_size`` metres wide
    and high, centred on the bounding box of the centerline within ``half_size`` metres
    of arc length of that waypoint (so the whole turn, not just its apex, is in view).
    With ``s_max`` (m), only corners within the first ``s_max`` metres of the lap count:
    the part a segment evaluation (``eval.max_steps``) drove.

    Returns:
        ``((xmin, xmax, ymin, ymax), s_corner)``.

    Examples:
        >>> th = np.linspace(0, 2 * np.pi, 400, endpoint=False)  # an ellipse: tightest at x = +-20
        >>> t = Track("oval", np.c_[20 * np.cos(th), 8 * np.sin(th)], np.ones(400), np.ones(400))
        >>> (xmin, xmax, ymin, ymax), s = corner_window(t, half_size=5.0)
        >>> float(xmax - xmin), bool(xmin < 20 < xmax or xmin < -20 < xmax), bool(ymin < 0 < ymax)
        (10.0, True, True)
    """
    n = track.num_points
    k = max(1, min(n // 4, int(round(0.5 * smooth_m / track.mean_spacing))))
    h = track.seg_heading
    idx = np.arange(n)
    dh = np.angle(np.exp(1j * (h[(idx + k) % n] - h[(idx - k) % n])))
    ds = (track.s_start[(idx + k) % n] - track.s_start[(idx - k) % n]) % track.length
    kappa = np.abs(dh) / np.maximum(ds, 1e-9)
    if s_max is not None and s_max < track.length:
        kappa = np.where(track.s_start <= max(s_max, half_size), kappa, -1.0)
    i = int(np.argmax(kappa))
    s_c = float(track.s_start[i])
    # centre the box on the corner itself (the centerline within half_size of arc around
    # the apex), not on the apex, which lies on the corner's outside edge
    near = np.abs((track.s_start - s_c + track.length / 2) % track.length - track.length / 2)
    pts = track.xy[near <= half_size]
    cx, cy = 0.5 * (pts.min(0) + pts.max(0))
    return (cx - half_size, cx + half_size, cy - half_size, cy + half_size), s_c


def segment_paths(rows_by_method: Mapping[str, RecordSource], track: Track,
                  path: str | os.PathLike,
                  window: tuple[float, float, float, float] | None = None,
                  half_size: float = 10.0, failed: Sequence[str] = (),
                  title: str = "", s_max: float | None = None) -> Path:
    """Saves the driven paths of every method on one segment of a track.

    Three panels: the zoom on the segment (paths over the centerline and borders), the
    whole track with the segment boxed, and the signed cross-track error along the
    segment (positive left of the driving direction), where differences of a few
    centimetres are visible. The default segment is the box of :func:`corner_window`
    (``2 * half_size`` metres around the tightest corner of the centerline).

    Args:
        rows_by_method: ``{method: lap record CSV path or records}``, with columns ``x``,
            ``y`` (and ``xte`` for the third panel). An unreadable one is skipped with a
            warning.
        track: the reference track.
        path: PNG to write.
        window: ``(xmin, xmax, ymin, ymax)`` of the zoom, or ``None`` for the corner.
        half_size: half-size (m) of the default window.
        failed: methods whose lap was not completed; their last position is marked.
        title: figure title (default: track name).
        s_max: with the default window, the tightest corner within the first ``s_max``
            metres of the lap (see :func:`corner_window`).

    Examples:
        >>> segment_paths({"full": "runs/f1_cobyla/full/seed0/eval/laps/Nuerburgring/"
        ...                "learned_cap100_seed0.csv"}, get_track("Nuerburgring"),
        ...               "/tmp/seg.png")  # doctest: +SKIP
        PosixPath('/tmp/seg.png')
    """
    if window is None:
        window, s_c = corner_window(track, half_size, s_max=s_max)
    else:
        cx, cy = (window[0] + window[1]) / 2, (window[2] + window[3]) / 2
        seg, t = track.project(np.array([[cx, cy]]))
        s_c = float(track.arc_length(seg, t)[0])
    xmin, xmax, ymin, ymax = window
    recs = {m: r for m in _order(rows_by_method)
            if (r := _records(rows_by_method[m], f"segment {track.name}/{m}", ("x", "y")))
            is not None}
    if not recs:
        log.warning("segment %s: no readable records; drawing the track only", track.name)

    plt = _plt()
    fig = plt.figure(figsize=(13, 7.5))
    gs = fig.add_gridspec(2, 2, width_ratios=(1.25, 1), height_ratios=(1, 1))
    ax = fig.add_subplot(gs[:, 0])
    ax_all, ax_xte = fig.add_subplot(gs[0, 1]), fig.add_subplot(gs[1, 1])
    _draw_track(ax, track, lw=1.2)
    _draw_track(ax_all, track, lw=0.6, center=False)
    from matplotlib.patches import Rectangle

    ax_all.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, fill=False, ec="tab:red",
                               lw=1.5))
    ax_all.plot(*track.xy[0], "o", color="k", ms=3)
    ax_all.set_aspect("equal")
    ax_all.set_title("whole track (segment boxed)", fontsize=9)
    ax_all.tick_params(labelsize=7)
    any_xte = False
    for m, r in recs.items():
        c = method_color(m)
        xy = np.c_[r["x"], r["y"]]
        inside = (xy[:, 0] >= xmin) & (xy[:, 0] <= xmax) & (xy[:, 1] >= ymin) & (xy[:, 1] <= ymax)
        label = m
        if m in failed:
            label += " (failed)" if inside.any() else " (failed before the segment)"
        ax.plot(xy[:, 0], xy[:, 1], lw=1.4, color=c, label=label)
        ax_all.plot(xy[:, 0], xy[:, 1], lw=0.6, color=c)
        if m in failed:
            for a in (ax, ax_all):
                a.plot(*xy[-1], "x", ms=9, mew=2, color=c)
        if "xte" in r and inside.any():
            seg, t = track.project(xy[inside])
            half = track.length / 2
            ds = (track.arc_length(seg, t) - s_c + half) % track.length - half
            near = np.abs(ds) <= 4 * max(xmax - xmin, ymax - ymin)  # not another part of the track
            order = np.argsort(ds[near], kind="stable")
            ax_xte.plot(ds[near][order], r["xte"][inside][near][order], lw=1.2, color=c, label=m)
            any_xte = True
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"segment ({xmax - xmin:.0f} m x {ymax - ymin:.0f} m box)", fontsize=10)
    if recs:
        ax.legend(loc="best", fontsize=8)
    ax_xte.axhline(0, color="0.55", lw=0.8, ls="--")
    ax_xte.set_xlabel("distance along the centerline from the corner (m)", fontsize=9)
    ax_xte.set_ylabel("cross-track error (m)", fontsize=9)
    ax_xte.set_title("cross-track error in the segment", fontsize=9)
    ax_xte.tick_params(labelsize=8)
    if not any_xte:
        ax_xte.text(0.5, 0.5, "no records in the segment", ha="center", va="center",
                    transform=ax_xte.transAxes, color="0.4")
    ax_xte.grid(alpha=0.3)
    fig.suptitle(title or track.name)
    fig.tight_layout()
    return _save(fig, path)


def _values(src: Any, field: str, what: str) -> np.ndarray | None:
    """The ``field`` column of one record source, or pooled over a list of them."""
    if isinstance(src, np.ndarray):
        return src.astype(np.float64).ravel()
    if isinstance(src, (list, tuple)):
        if src and all(isinstance(v, (int, float, np.number)) for v in src):
            return np.asarray(src, dtype=np.float64)
        parts = [v for v in (_values(s, field, what) for s in src) if v is not None]
        return np.concatenate(parts) if parts else None
    rec = _records(src, what, (field,))
    return None if rec is None else rec[field]


def evals_histograms(records_by_method: Mapping[str, Any], path: str | os.PathLike,
                     field: str = "n_evals", title: str = "",
                     cap: int | None = None, log_y: bool = True) -> Path | None:
    """Saves histograms of a per-solve quantity (default evaluations) for each warm start.

    Small multiples, one row per method with a shared x axis, each annotated with the
    mean, median and number of solves; the y axis is logarithmic by default because the
    counts pile up at the cap.

    Args:
        records_by_method: ``{method: source}`` where a source is a record CSV path, a
            records mapping, an array of values, or a list of those (pooled, e.g. every
            track and seed). An unreadable source is skipped with a warning.
        path: PNG to write.
        field: record column to histogram.
        title: figure title (default: "<field> per solve").
        cap: the evaluation cap (drawn as a line; sets the x range).
        log_y: logarithmic counts.

    Returns:
        The written path, or ``None`` when no method has values.

    Examples:
        >>> import tempfile, pathlib
        >>> p = evals_histograms({"zeros": np.array([100, 100, 60]), "full": np.array([1, 2, 100])},
        ...                      pathlib.Path(tempfile.mkdtemp()) / "h.png", cap=100)
        >>> p.stat().st_size > 0
        True
    """
    values = {}
    for m in _order(records_by_method):
        v = _values(records_by_method[m], field, f"histogram {field}/{m}")
        if v is not None:
            v = v[np.isfinite(v)]
            if len(v):
                values[m] = v
            else:
                log.warning("histogram %s/%s: skipped, no finite values", field, m)
    if not values:
        log.warning("histogram %s: no values for any method; %s not written", field, path)
        return None
    allv = np.concatenate(list(values.values()))
    hi = max(float(allv.max()), float(cap or 0))
    lo = min(float(allv.min()), 0.0)
    if np.all(allv == np.round(allv)) and hi - lo <= 400:
        bins = np.arange(np.floor(lo), np.ceil(hi) + 2) - 0.5
    else:
        bins = np.linspace(lo, hi, 51)
    plt = _plt()
    n = len(values)
    fig, axes = plt.subplots(n, 1, figsize=(8, 1.25 + 1.35 * n), sharex=True, squeeze=False)
    for ax, (m, v) in zip(axes[:, 0], values.items()):
        c = method_color(m)
        ax.hist(v, bins=bins, color=c, alpha=0.8, log=log_y)
        mean, med = float(np.mean(v)), float(np.median(v))
        ax.axvline(mean, color="k", lw=1.0, ls="--")
        if cap:
            ax.axvline(cap, color="tab:red", lw=0.8, ls=":")
        ax.text(0.01, 0.92, f"{m}: mean {mean:.1f}, median {med:.0f}, {len(v)} solves",
                transform=ax.transAxes, va="top", fontsize=9,
                bbox=dict(fc="white", ec="none", alpha=0.8))
        ax.set_ylabel("solves", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3, axis="x")
    axes[-1, 0].set_xlabel(f"{field} per solve" + (" (dashed: mean, dotted: cap)" if cap else
                                                   " (dashed: mean)"))
    fig.suptitle(title or f"{field} per solve")
    fig.tight_layout()
    return _save(fig, path)
