"""Paired significance tests across seeds/tracks (scipy.stats.wilcoxon) and star notation."""
from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["paired_wilcoxon", "paired_sign_test", "stars", "relative_improvement"]


def stars(p: float) -> str:
    """The paper's notation: ``***`` p < 0.001, ``**`` p < 0.01, ``*`` p < 0.05, else ``n.s.``.

    Examples:
        >>> stars(0.003)
        '**'
    """
    if not np.isfinite(p):
        return "n/a"
    return "***" if p < 1e-3 else "**" if p < 1e-2 else "*" if p < 0.05 else "n.s."


def paired_wilcoxon(a: Sequence[float], b: Sequence[float]) -> dict:
    """Two-sided paired Wilcoxon signed-rank test of ``a`` vs ``b`` (same pairing order).

    Returns ``{"n", "statistic", "p", "stars", "median_diff"}``; with fewer than two
    non-zero differences the p-value is NaN (the test is undefined).

    Examples:
        >>> r = paired_wilcoxon([1, 2, 3, 4, 5, 6], [2, 3, 4, 5, 6, 8])
        >>> r["n"], r["p"] < 0.05
        (6, True)
    """
    from scipy.stats import wilcoxon

    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"paired samples differ in length: {a.shape} vs {b.shape}")
    d = a - b
    out = {"n": int(a.size), "median_diff": float(np.median(d)) if a.size else float("nan")}
    if np.count_nonzero(d) < 2:
        return {**out, "statistic": float("nan"), "p": float("nan"), "stars": "n/a"}
    res = wilcoxon(a, b)
    return {**out, "statistic": float(res.statistic), "p": float(res.pvalue),
            "stars": stars(float(res.pvalue))}


def relative_improvement(ours: float, baseline: float) -> float:
    """``(baseline - ours) / baseline``: positive when ours is lower (better for costs)."""
    return float((baseline - ours) / baseline) if baseline else float("nan")


def paired_sign_test(a: Sequence[bool], b: Sequence[bool]) -> dict:
    """Exact McNemar test of paired successes: is ``a`` a success more (or less) often than
    ``b`` over the same episodes? Two-sided binomial test on the discordant pairs.

    Returns ``{"n", "a_only", "b_only", "p"}``; ``p`` is 1.0 when no pair differs.

    Examples:
        >>> r = paired_sign_test([True] * 13, [False] * 13)
        >>> r["a_only"], r["b_only"], r["p"] < 0.001
        (13, 0, True)
        >>> paired_sign_test([True, False], [True, False])["p"]
        1.0
    """
    from scipy.stats import binomtest

    a = np.asarray(a, dtype=bool)
    b = np.asarray(b, dtype=bool)
    if a.shape != b.shape:
        raise ValueError(f"paired samples differ in length: {a.shape} vs {b.shape}")
    a_only, b_only = int(np.sum(a & ~b)), int(np.sum(b & ~a))
    p = float(binomtest(a_only, a_only + b_only, 0.5).pvalue) if a_only + b_only else 1.0
    return {"n": int(a.size), "a_only": a_only, "b_only": b_only, "p": p}
