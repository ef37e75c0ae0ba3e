"""The verdict after a run: a short table, ``summary.md`` and one overview figure.

``train`` and ``evaluate`` end with :func:`write_verdict` (one line each): for every split
(training / zero-shot scenes) and budget it tabulates each method's successes (laps,
goals), evaluations per solve (MPPI: samples per step), ms per step with the policy's
share, and the problem's quality measure; then the ratios of the learned start to each
baseline (``previous``, ``zeros``) with paired Wilcoxon p-values when there are at least
:data:`MIN_PAIRS` (scene, seed[, start]) pairs, and a one-line verdict. Everything is read
from the problem's :class:`~torchrl_warmstart.problems.ReportSpec` and the evaluation
rows, so a new problem gets its verdict without code here.

Examples:
    >>> from torchrl_warmstart.problems import get_problem_class
    >>> spec = get_problem_class("path_tracking").report_spec()
    >>> rows = [{"track": "Sochi", "method": m, "cap": 100, "seed": 0, "lap_completed": True,
    ...          "n_evals_mean": e, "solve_time_ms_mean": 1.0, "policy_time_ms_mean": 0.1,
    ...          "xte_abs_mean": 0.03} for m, e in (("previous", 60.0), ("learned", 50.0))]
    >>> v = verdict_tables(rows, spec, {"train": ["Sochi"], "zero-shot": []})
    >>> v[0]["ratios"]["previous"]["effort"]["ratio"]
    0.8333333333333334
"""
from __future__ import annotations

import math
import os
from collections import defaultdict
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.report.stats import paired_wilcoxon

__all__ = ["MIN_PAIRS", "BASELINES", "verdict_tables", "verdict_markdown", "verdict_line",
           "overview_figure", "write_verdict", "budget_label"]

log = get_logger(__name__)

#: fewest paired episodes for which a Wilcoxon p-value is shown
MIN_PAIRS = 6
#: the baselines the learned start is compared with, in this order
BASELINES = ("previous", "zeros")
_LEARNED = ("learned", "full")


def budget_label(spec, cap: int) -> str:
    """``"evaluation cap 100"`` (COBYLA) or ``"200 samples"`` (MPPI): never "cap" for MPPI.

    Examples:
        >>> from torchrl_warmstart.problems import get_problem_class
        >>> budget_label(get_problem_class("navigation").report_spec(), 200)
        '200 samples'
    """
    word = str(getattr(spec, "cap_word", "cap"))
    if "sample" in word:
        return f"{int(cap)} samples"
    return f"{word} {int(cap)}"


def _effort_name(spec) -> str:
    return "samples" if "sample" in str(spec.cap_word) else "evaluations"


def _done(row: Mapping, spec) -> bool:
    key = spec.done_key
    if "completed" in row and row.get("completed") is not None:
        return bool(row["completed"])
    return bool(row.get(key, False))


def _pair(row: Mapping) -> tuple:
    return (row["track"], row.get("seed", 0), row.get("spawn", row.get("start", 0)))


def _ours(methods: Sequence[str]) -> str | None:
    for m in _LEARNED:
        if m in methods:
            return m
    return None


def _ratio(rows_ours: Sequence[Mapping], rows_base: Sequence[Mapping], key: str) -> dict:
    a_idx = {_pair(r): r.get(key) for r in rows_ours if r.get(key) is not None}
    b_idx = {_pair(r): r.get(key) for r in rows_base if r.get(key) is not None}
    common = sorted(set(a_idx) & set(b_idx), key=str)
    if not common:
        return {"n": 0, "ratio": math.nan, "p": math.nan}
    a = np.array([float(a_idx[k]) for k in common])
    b = np.array([float(b_idx[k]) for k in common])
    ratio = float(a.mean() / b.mean()) if b.mean() else math.nan
    p = paired_wilcoxon(a, b)["p"] if len(common) >= MIN_PAIRS else math.nan
    return {"n": len(common), "ratio": ratio, "p": float(p)}


def verdict_tables(rows: Sequence[Mapping], spec, splits: Mapping[str, Sequence[str]],
                   ours: str | None = None) -> list[dict]:
    """Per (split, budget): each method's numbers, and ours' ratios to each baseline.

    Args:
        rows: the evaluation's per-episode rows (``summary.json``'s ``runs``).
        spec: the problem's :class:`~torchrl_warmstart.problems.ReportSpec`.
        splits: split name -> scene names; scenes in no split go to ``"other"``.
        ours: the method the verdict is about (default: ``learned`` / ``full`` if present).

    Returns:
        One dict per (split, cap): ``split``, ``cap``, ``methods`` (name -> ``done``,
        ``episodes``, ``effort``, ``ms``, ``policy_ms``, ``quality``), ``ours`` and
        ``ratios`` (baseline -> metric -> ``{"n", "ratio", "p"}``) and ``verdict``.
    """
    scene_split = {s: name for name, scenes in splits.items() for s in scenes}
    groups: dict[tuple, list[Mapping]] = defaultdict(list)
    for r in rows:
        groups[(scene_split.get(r["track"], "other"), int(r["cap"]))].append(r)
    order = [*splits, "other"]
    out = []
    for (split, cap), rs in sorted(groups.items(), key=lambda kv: (order.index(kv[0][0]), kv[0][1])):
        by_m: dict[str, list[Mapping]] = defaultdict(list)
        for r in rs:
            by_m[r["method"]].append(r)
        methods = {}
        for m, mr in by_m.items():
            def mean(key: str) -> float:
                vals = [float(r[key]) for r in mr if r.get(key) is not None]
                return float(np.mean(vals)) if vals else math.nan

            methods[m] = {"done": int(sum(_done(r, spec) for r in mr)), "episodes": len(mr),
                          "effort": mean(spec.effort), "evals": mean("n_evals_mean"),
                          "ms": mean("solve_time_ms_mean"),
                          "policy_ms": mean("policy_time_ms_mean"),
                          "quality": mean(spec.quality) if spec.quality else math.nan}
        me = ours if ours in by_m else _ours(list(by_m))
        ratios = {}
        if me is not None:
            for b in [b for b in BASELINES if b in by_m]:
                ratios[b] = {name: _ratio(by_m[me], by_m[b], key) for name, key in
                             (("effort", spec.effort), ("ms", "solve_time_ms_mean"),
                              ("quality", spec.quality)) if key}
        entry = {"split": split, "cap": cap, "methods": methods, "ours": me, "ratios": ratios}
        entry["verdict"] = verdict_line(entry, spec)
        out.append(entry)
    return out


def _fmt_p(p: float) -> str:
    if not math.isfinite(p):
        return ""
    return f"p = {p:.0e}" if p < 1e-3 else f"p = {p:.3f}"


def _fmt_ratio(r: Mapping) -> str:
    if not r or not math.isfinite(r.get("ratio", math.nan)):
        return "n/a"
    p = _fmt_p(r["p"])
    return f"{r['ratio']:.3f}x" + (f" ({p})" if p else "")


def verdict_line(entry: Mapping, spec) -> str:
    """One sentence: does ours beat each baseline here (successes first, then effort)?

    A baseline is beaten when ours has at least its successes and needs less effort; with
    :data:`MIN_PAIRS` pairs or more the difference must also be significant (p < 0.05).
    """
    me, methods = entry["ours"], entry["methods"]
    done_word = spec.done_column
    effort = _effort_name(spec) if spec.effort == "n_evals_mean" else spec.effort
    if me is None:
        return f"no learned start in this evaluation: nothing to compare ({', '.join(methods)})"
    if not entry["ratios"]:
        return f"{me} alone: {methods[me]['done']}/{methods[me]['episodes']} {done_word}"
    ahead, fewer_done, more_effort, unclear = [], [], [], []
    for b, rs in entry["ratios"].items():
        d_me, d_b = methods[me]["done"], methods[b]["done"]
        r = rs.get("effort", {})
        ratio, p, n = r.get("ratio", math.nan), r.get("p", math.nan), r.get("n", 0)
        sig = n < MIN_PAIRS or p < 0.05
        detail = f"{ratio:.2f}x" + (f", {_fmt_p(p)}" if n >= MIN_PAIRS else "")
        if d_me < d_b:
            fewer_done.append(f"{b} ({d_me} vs {d_b})")
        elif math.isfinite(ratio) and ratio < 1 and sig:
            ahead.append(f"{b} ({detail})")
        elif math.isfinite(ratio) and ratio > 1 and sig:
            more_effort.append(f"{b} ({detail})")
        else:
            unclear.append(f"{b} ({detail})")
    parts = []
    if ahead:
        parts.append(f"{me} needs fewer {effort} than " + " and ".join(ahead)
                     + f" with at least as many {done_word}")
    if fewer_done:
        parts.append(f"{me} completes fewer {done_word} than " + " and ".join(fewer_done))
    if more_effort:
        parts.append(f"{me} needs more {effort} than " + " and ".join(more_effort))
    if unclear:
        parts.append(f"{me} is not significantly different in {effort} from " + " and ".join(unclear))
    n = max(r.get("effort", {}).get("n", 0) for r in entry["ratios"].values())
    line = "; ".join(parts)
    if n < MIN_PAIRS:
        line += (f" [{n} pair{'s' if n != 1 else ''}: too few for a significance test; "
                 f"run >= {MIN_PAIRS} {spec.pair_word} pairs]")
    return line


def _md(text: str) -> str:
    return str(text).replace("|", "\\|")


def _num(v: float, digits: int = 1) -> str:
    return f"{v:.{digits}f}" if isinstance(v, (int, float)) and math.isfinite(v) else "n/a"


def verdict_markdown(tables: Sequence[Mapping], spec, title: str = "") -> str:
    """``summary.md``: one section per (split, budget), the verdict line first."""
    from torchrl_warmstart.infra.plotting import _order

    effort = _effort_name(spec) if spec.effort == "n_evals_mean" else spec.effort
    q = _md(spec.quality_label or spec.quality)
    buf = [f"# {title or spec.title}: summary\n"]
    if tables:
        t0 = next((t for t in tables if t["split"] == spec.split_names[1]), tables[0])
        buf.append(f"\n**Verdict ({t0['split']}, {budget_label(spec, t0['cap'])}): "
                   f"{t0['verdict']}.**\n")
    for t in tables:
        buf.append(f"\n## {t['split']}, {budget_label(spec, t['cap'])}\n\n")
        head = ["method", spec.done_column, f"{_effort_name(spec)} per step"]
        if effort != _effort_name(spec):
            head.append(effort)
        head.append("ms/step (policy)")
        if spec.quality:
            head.append(q)
        buf.append("| " + " | ".join(head) + " |\n|" + "---|" * len(head) + "\n")
        for m in _order(list(t["methods"])):
            v = t["methods"][m]
            cells = [f"**{m}**" if m == t["ours"] else m, f"{v['done']}/{v['episodes']}",
                     _num(v["evals"])]
            if effort != _effort_name(spec):
                cells.append(_num(v["effort"]))
            cells.append(f"{_num(v['ms'], 2)} ({_num(v['policy_ms'], 3)})")
            if spec.quality:
                cells.append(_num(v["quality"], 3))
            buf.append("| " + " | ".join(cells) + " |\n")
        if t["ratios"]:
            head = [f"{t['ours']} / baseline", effort, "ms/step"] + ([q] if spec.quality else [])
            buf.append(f"\nRatios (lower is better; paired Wilcoxon over {spec.pair_word} when "
                       f">= {MIN_PAIRS} pairs):\n\n")
            buf.append("| " + " | ".join(head) + " |\n|" + "---|" * len(head) + "\n")
            for b, rs in t["ratios"].items():
                cells = [b, _fmt_ratio(rs.get("effort")), _fmt_ratio(rs.get("ms"))]
                if spec.quality:
                    cells.append(_fmt_ratio(rs.get("quality")))
                n = rs.get("effort", {}).get("n", 0)
                buf.append("| " + " | ".join(cells) + f" |\n")
            buf.append(f"\n({n} pairs.) Verdict: {t['verdict']}.\n")
        else:
            buf.append(f"\nVerdict: {t['verdict']}.\n")
    return "".join(buf)


def _console_table(tables: Sequence[Mapping], spec) -> str:
    effort = _effort_name(spec) if spec.effort == "n_evals_mean" else spec.effort
    lines = []
    for t in tables:
        lines.append(f"{t['split']}, {budget_label(spec, t['cap'])}:")
        extra = effort != _effort_name(spec)
        lines.append(f"  {'method':<10} {spec.done_column:>7} {_effort_name(spec):>11} "
                     + (f"{effort:>7} " if extra else "") + f"{'ms/step':>8} "
                     f"{'(policy)':>8} {(spec.quality_label or spec.quality or '')[:14]:>14}")
        from torchrl_warmstart.infra.plotting import _order

        for m in _order(list(t["methods"])):
            v = t["methods"][m]
            done = f"{v['done']}/{v['episodes']}"
            lines.append(f"  {m:<10} {done:>7} {_num(v['evals']):>11} "
                         + (f"{_num(v['effort']):>7} " if extra else "") + f"{_num(v['ms'], 2):>8} "
                         f"{_num(v['policy_ms'], 3):>8} "
                         f"{_num(v['quality'], 3) if spec.quality else '':>14}")
        for b, rs in t["ratios"].items():
            lines.append(f"  {t['ours']}/{b}: {effort} {_fmt_ratio(rs.get('effort'))}, ms "
                         f"{_fmt_ratio(rs.get('ms'))}"
                         + (f", {spec.quality_label or spec.quality} {_fmt_ratio(rs.get('quality'))}"
                            if spec.quality else ""))
        lines.append(f"  verdict: {t['verdict']}")
    return "\n".join(lines)


def _scalar_series(run_dir: Path, metric: str) -> np.ndarray:
    """``(n, 2)`` step/value of a training scalar from either dashboard layout."""
    from torchrl_warmstart.infra.dashboard import read_dashboard

    return read_dashboard(run_dir / "logs", f"train/{metric}")


def overview_figure(rows: Sequence[Mapping], spec, path: str | os.PathLike,
                    run_dir: str | os.PathLike | None = None,
                    curves: Sequence[str] = ("bc_val_loss", "reward", "n_evals")) -> Path | None:
    """Effort per scene per method (one panel per budget; failed episodes hatched) and,
    when ``run_dir`` holds a training dashboard, its training curves.

    Returns:
        The written PNG, or ``None`` when there is nothing to draw.
    """
    from torchrl_warmstart.infra.plotting import _order, _plt, _save, method_color

    if not rows:
        return None
    caps = sorted({int(r["cap"]) for r in rows})
    series = {}
    if run_dir is not None:
        for m in curves:
            data = _scalar_series(Path(run_dir), m)
            if len(data):
                series[m] = data
    n = len(caps) + len(series)
    plt = _plt()
    fig, axes = plt.subplots(1, n, figsize=(max(5.0, 4.8 * len(caps)) + 3.4 * len(series), 3.8),
                             squeeze=False)
    axes = list(axes[0])
    effort = _effort_name(spec) if spec.effort == "n_evals_mean" else spec.effort
    for ax, cap in zip(axes, caps):
        rs = [r for r in rows if int(r["cap"]) == cap]
        scenes = list(dict.fromkeys(r["track"] for r in rs))
        methods = _order(list(dict.fromkeys(r["method"] for r in rs)))
        width = 0.8 / max(len(methods), 1)
        for i, m in enumerate(methods):
            xs, ys, failed = [], [], []
            for j, s in enumerate(scenes):
                mr = [r for r in rs if r["track"] == s and r["method"] == m]
                vals = [float(r[spec.effort]) for r in mr if r.get(spec.effort) is not None]
                if not vals:
                    continue
                xs.append(j + (i - (len(methods) - 1) / 2) * width)
                ys.append(float(np.mean(vals)))
                failed.append(not all(_done(r, spec) for r in mr))
            bars = ax.bar(xs, ys, width=width, color=method_color(m), label=m)
            for b, f in zip(bars, failed):
                if f:
                    b.set_hatch("xx")
                    b.set_edgecolor("black")
        ax.set_xticks(range(len(scenes)))
        ax.set_xticklabels(scenes, rotation=45, ha="right", fontsize=7)
        ax.set_ylabel(f"{effort} per step", fontsize=8)
        ax.set_title(f"{budget_label(spec, cap)} (hatched: not every {spec.done_column[:-1]} done)",
                     fontsize=8)
        ax.legend(fontsize=7)
        ax.grid(axis="y", alpha=0.3)
    for ax, (m, data) in zip(axes[len(caps):], series.items()):
        ax.plot(data[:, 0], data[:, 1], color="tab:blue", lw=1.1)
        ax.set_title(f"training: {m}", fontsize=9)
        ax.set_xlabel("epoch" if m.startswith("bc_") else "frames", fontsize=8)
        if m.startswith("bc_") and np.all(data[:, 1] > 0):
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    fig.suptitle(spec.title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def write_verdict(summary: Mapping[str, Any], problem, out_dir: str | os.PathLike,
                  run_dir: str | os.PathLike | None = None, figure: bool = True) -> Path | None:
    """Prints the verdict table, writes ``summary.md`` and ``overview.png`` into ``out_dir``.

    Args:
        summary: an evaluation summary (``runs`` rows), as :func:`~torchrl_warmstart.evaluate.evaluate`
            returns it.
        problem: the run's :class:`~torchrl_warmstart.problems.Problem`.
        out_dir: where ``summary.md`` and ``overview.png`` go.
        run_dir: a training run directory whose dashboard's curves join the figure.
        figure: also draw ``overview.png``.

    Returns:
        The path of ``summary.md`` (``None`` when the problem has no report spec).
    """
    spec = problem.report_spec()
    if spec is None:
        log.info("no report spec for %s: no summary.md", problem.name)
        return None
    names = spec.split_names
    splits = {names[0]: problem.scene_names("train"), names[1]: problem.scene_names("test")}
    rows = list(summary.get("runs") or [])
    tables = verdict_tables(rows, spec, splits)
    out = Path(out_dir)
    md = verdict_markdown(tables, spec)
    notes = [str(n) for n in summary.get("notes") or []]
    if notes:  # e.g. a portfolio on every method's solver: the rows are not the plain starts
        md = "".join(f"> **Note:** {n}\n\n" for n in notes) + md
    fig_path = None
    if figure:
        try:
            fig_path = overview_figure(rows, spec, out / "overview.png", run_dir=run_dir)
        except Exception as err:  # a figure must never cost the verdict
            log.warning("overview figure failed: %s", err)
    if fig_path is not None:
        md += f"\n![overview]({Path(fig_path).name})\n"
    path = atomic_write(out / "summary.md", lambda p: p.write_text(md))
    log.info("summary (%s):\n%s\nwritten: %s%s", spec.title, _console_table(tables, spec), path,
             f", {fig_path}" if fig_path else "")
    return Path(path)
