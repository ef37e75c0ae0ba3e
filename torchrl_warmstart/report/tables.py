"""The report's tables for any problem: per scene and method, mean +- std over seeds, with
totals and "compared with" rows (relative improvement, paired Wilcoxon signed-rank test,
stars). What a table shows comes from the problem's
:class:`~torchrl_warmstart.problems.reporting.ReportSpec`."""
from __future__ import annotations

from collections import defaultdict
from typing import Mapping, Sequence

import numpy as np

from torchrl_warmstart.infra.scene_keys import SCENE_COLUMN
from torchrl_warmstart.problems.reporting import ReportSpec
from torchrl_warmstart.report.stats import paired_wilcoxon, relative_improvement

__all__ = ["METHOD_ORDER", "episode_table", "spec_table", "compare", "comparisons", "markdown"]

METHOD_ORDER = ("zeros", "previous", "no_bc", "no_rl", "no_dagger", "full")


def _fmt(values: Sequence[float], digits: int = 2) -> str:
    return f"{np.mean(values):.{digits}f} +- {np.std(values):.{digits}f}"


def _methods(keys) -> list[str]:
    present = {m for _, m in keys}
    return [m for m in METHOD_ORDER if m in present] + sorted(present - set(METHOD_ORDER))


def _table(rows: list[dict], cap: int, splits: Sequence[tuple[str, Sequence[str]]],
           metrics: Sequence[str], done_key: str, done_name: str,
           digits: Mapping[str, int]) -> list[dict]:
    by = defaultdict(list)
    for r in rows:
        if r["cap"] == cap:
            by[(r[SCENE_COLUMN], r["method"])].append(r)
    out = []
    for split, tracks in splits:
        for t in list(tracks) + ["total"]:
            for m in _methods(by):
                rs = [r for (tt, mm), v in by.items() if mm == m and (tt == t or (
                    t == "total" and tt in tracks)) for r in v]
                if not rs:
                    continue
                done = sum(bool(r.get("completed", r[done_key])) for r in rs)
                row = {"split": split, SCENE_COLUMN: t, "method": m, done_name: f"{done}/{len(rs)}"}
                for k in metrics:
                    vals = [r[k] for r in rs if r.get(k) is not None]
                    row[k] = _fmt(vals, digits.get(k, 2)) if vals else "n/a"
                row["status"] = "ok" if done == len(rs) else f"Failed ({len(rs) - done}/{len(rs)})"
                out.append(row)
    return out


def episode_table(metrics: Sequence[str], done_key: str, done_name: str,
                  split_names: tuple[str, str] = ("train", "test"),
                  digits: Mapping[str, int] | None = None):
    """A report table for any problem: ``table(rows, cap, train, test)`` with one row per
    (split, scene, method), mean +- std of ``metrics``, successes ``done_key`` counted as
    ``done_name`` and ``Failed (k/n)`` where an episode did not complete; ``"total"`` rows
    pool each split.

    Examples:
        >>> t = episode_table(("steps",), "swung_up", "upright")
        >>> t([{"scene": "long", "method": "zeros", "cap": 64, "swung_up": True, "steps": 9}],
        ...   64, [], ["long"])[0]["upright"]
        '1/1'
        >>> t([{"scene": "long", "method": "zeros", "cap": 64, "swung_up": False, "steps": 9}],
        ...   64, [], ["long"])[0]["status"]
        'Failed (1/1)'
    """
    digits = dict(digits or {})

    def table(rows: list[dict], cap: int, train: Sequence[str], test: Sequence[str]) -> list[dict]:
        return _table(rows, cap, ((split_names[0], train), (split_names[1], test)), metrics,
                      done_key, done_name, digits)

    return table


def spec_table(spec: ReportSpec):
    """The :func:`episode_table` a problem's
    :class:`~torchrl_warmstart.problems.reporting.ReportSpec` describes.

    Examples:
        >>> t = spec_table(ReportSpec(title="demo", table_prefix="demo"))
        >>> t([{"scene": "a", "method": "zeros", "cap": 10, "success": True,
        ...     "solve_time_ms_mean": 1.0, "n_evals_mean": 10.0}], 10, ["a"], [])[0]["successes"]
        '1/1'
    """
    return episode_table(spec.metrics, spec.done_key, spec.done_column, spec.split_names,
                         spec.digits)


def _pair_key(r: dict) -> tuple:
    return (r[SCENE_COLUMN], r["seed"], r.get("spawn", 0))


def compare(rows: list[dict], cap: int, ours: str, baseline: str, metric: str,
            tracks: Sequence[str]) -> dict:
    """Relative improvement of ``ours`` over ``baseline`` on ``metric`` (lower is better)
    and the paired Wilcoxon signed-rank test over the (track, seed[, spawn]) episodes that
    both have.

    Examples:
        >>> rows = [{"scene": "A", "seed": s, "cap": 1, "method": m, "x": v + s}
        ...         for s in range(6) for m, v in (("full", 1.0), ("zeros", 2.0))]
        >>> c = compare(rows, 1, "full", "zeros", "x", ["A"])
        >>> c["n"], c["ratio"] < 1
        (6, True)
    """
    idx = {(*_pair_key(r), r["method"]): r[metric] for r in rows
           if r["cap"] == cap and r.get(metric) is not None}
    pairs = [(v, idx[(*k[:-1], baseline)]) for k, v in idx.items()
             if k[-1] == ours and k[0] in tracks and (*k[:-1], baseline) in idx]
    if not pairs:
        return {"ours": ours, "baseline": baseline, "metric": metric, "n": 0}
    a, b = map(np.asarray, zip(*pairs))
    w = paired_wilcoxon(a, b)
    return {"ours": ours, "baseline": baseline, "metric": metric, "n": w["n"],
            "ours_mean": float(a.mean()), "baseline_mean": float(b.mean()),
            "ratio": float(a.mean() / b.mean()) if b.mean() else float("nan"),
            "improvement": relative_improvement(float(a.mean()), float(b.mean())),
            "p": w["p"], "stars": w["stars"]}


def comparisons(rows: list[dict], cap: int, ours: str,
                splits: Sequence[tuple[str, Sequence[str]]], metrics: Sequence[str]) -> list[dict]:
    """:func:`compare` of ``ours`` against every other method, per split and metric."""
    present = {r["method"] for r in rows if r["cap"] == cap}
    if ours not in present:
        return []
    out = []
    for base in _methods({(None, m) for m in present if m != ours}):
        for split, tracks in splits:
            for metric in metrics:
                c = compare(rows, cap, ours, base, metric, tracks)
                if c["n"]:
                    out.append({"split": split, **c})
    return out


def markdown(rows: list[dict], cols: Sequence[str]) -> str:
    """A GitHub markdown table of ``rows`` restricted to ``cols`` (floats to 3 digits)."""
    def cell(v) -> str:
        return f"{v:.3g}" if isinstance(v, float) else str(v)

    head = "| " + " | ".join(cols) + " |\n|" + "---|" * len(cols) + "\n"
    return head + "".join("| " + " | ".join(cell(r.get(c, "")) for c in cols) + " |\n"
                          for r in rows)
