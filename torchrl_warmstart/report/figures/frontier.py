"""The effort-quality frontier figure (``python -m torchrl_warmstart.frontier``).

Four panels: closed-loop mean |xte| and laps completed against the mean time per step
(solver + policy inference, log scale), one line per warm start through its ladder of
caps; the open-loop median of best cost / reference cost against the evaluation budget;
and the More-Wild data profile, the share of states whose best cost is within
``(1 + tau)`` of the reference after ``k`` evaluations.

Examples:
    >>> table = [{"method": "zeros", "cap": c, "solve_time_ms_mean": 0.1 * c,
    ...           "xte_abs_mean": 1 / c, "laps_completed": int(c > 5), "tracks": 1}
    ...          for c in (1, 10)]
    >>> ratios = {"zeros": np.array([[3.0, 1.0], [2.0, 1.5]])}
    >>> frontier_figure(table, ratios, [1, 10], "/tmp/frontier.png")  # doctest: +SKIP
    PosixPath('/tmp/frontier.png')
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from torchrl_warmstart.infra.plotting import _order, _plt, _save, log_ticks, method_color

__all__ = ["frontier_figure"]


def frontier_figure(table: Sequence[Mapping], ratios: Mapping[str, np.ndarray],
                    budgets: Sequence[int], path: str | os.PathLike,
                    taus: Sequence[float] = (0.1,), headline: Mapping | None = None) -> Path:
    """Writes the frontier figure (PNG, atomically) and returns its path.

    Args:
        table: closed-loop rows (``method``, ``cap``, ``solve_time_ms_mean``,
            ``xte_abs_mean``, ``laps_completed``, ``tracks``).
        ratios: ``{method: (states, budgets)}`` best cost / reference cost.
        budgets: the evaluation budgets of the columns of ``ratios``.
        path: output PNG.
        taus: data-profile tolerances (one line style each).
        headline: the speed-up at equal quality (shown in the title when found).
    """
    plt = _plt()
    fig, axes = plt.subplots(1, 4, figsize=(19, 4.4))
    methods = _order({r["method"] for r in table} | set(ratios))
    for m in methods:
        rows = sorted((r for r in table if r["method"] == m), key=lambda r: r["cap"])
        if rows:
            ms = [r["solve_time_ms_mean"] for r in rows]
            for ax, key in ((axes[0], "xte_abs_mean"), (axes[1], "laps_completed")):
                ax.plot(ms, [r[key] for r in rows], "o-", color=method_color(m), label=m)
                for r, x in zip(rows, ms):
                    ax.annotate(str(r["cap"]), (x, r[key]), fontsize=7, xytext=(3, 3),
                                textcoords="offset points")
        if m in ratios:
            r = np.asarray(ratios[m])
            axes[2].plot(budgets, np.median(r, axis=0), "o-", color=method_color(m), label=m)
            for tau, style in zip(taus, ("-", "--", ":", "-.")):
                axes[3].step(budgets, (r <= 1.0 + tau).mean(axis=0), style, where="post",
                             color=method_color(m), label=f"{m}, tau={tau:g}")
    axes[0].set(xscale="log", yscale="log", xlabel="ms per step (solver + policy)",
                ylabel="mean |xte| (m)", title="closed loop: tracking vs time")
    n_tracks = max((int(r.get("tracks", 1)) for r in table), default=1)
    axes[1].set(xscale="log", xlabel="ms per step (solver + policy)",
                ylabel=f"laps completed (of {n_tracks})", title="closed loop: laps vs time",
                ylim=(-0.2, n_tracks + 0.2))
    axes[2].set(xscale="log", yscale="log", xlabel="cost evaluations k",
                ylabel="median best cost / reference", title="open loop: anytime cost")
    axes[3].set(xscale="log", xlabel="cost evaluations k", ylabel="share of states",
                title="data profile: best <= (1 + tau) reference", ylim=(-0.02, 1.02))
    for ax in axes:
        log_ticks(ax, "x")  # plain 0.2 / 0.5 / 1 labels, never overlapping
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    if headline and headline.get("speedup") is not None:
        fig.suptitle(f"speed-up at equal quality: {headline['candidate']} at cap {headline['cap']} "
                     f"vs {headline['baseline']} at cap {headline['reference_cap']}: "
                     f"{headline['speedup']:.2f}x")
    fig.tight_layout()
    return _save(fig, path)
