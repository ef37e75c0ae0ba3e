"""The verdict after a run: a short table, ``summary.md`` and one overview figure.

``train`` and ``evaluate`` end with :func:`write_verdict`: for every split (training /
zero-shot scenes) and budget it tabulates each method's successes (laps, goals; a lap cut
by ``max_steps`` is a *segment*), hits where the problem has them (hit-free episodes, hit
steps), effort (evaluations per solve; MPPI: steps), ms per step with the policy's share,
and the problem's quality measure; then the ratios of the learned start to each baseline
(``previous``, ``zeros``) over paired (scene, seed[, start]) episodes, and one verdict.

The verdict ranks what decides first: successes, then hits, then effort, then quality. The
first of these where the learned start differs significantly from a baseline (p < 0.05:
exact McNemar test for counts, paired Wilcoxon for means, over at least :data:`MIN_PAIRS`
pairs) decides "more"/"fewer"; a start that has fewer successes or more hits than the
baseline (even not significantly) is never called better on a later criterion: the
verdict leads with that loss ("has more hits, not significantly, than") and names the
later gain after it ("though steps: 0.96x"). With too few
pairs the verdict gives the plain numbers and says once that there was no test. Everything
is read from the problem's :class:`~torchrl_warmstart.problems.ReportSpec` and the rows, so
a new problem gets its verdict without code here.

Examples:
    >>> from torchrl_warmstart.problems import get_problem_class
    >>> spec = get_problem_class("path_tracking").report_spec()
    >>> rows = [{"scene": "Sochi", "method": m, "cap": 100, "seed": 0, "lap_completed": True,
    ...          "n_evals_mean": e, "solve_time_ms_mean": 1.0, "policy_time_ms_mean": 0.1,
    ...          "xte_abs_mean": 0.03} for m, e in (("previous", 60.0), ("learned", 50.0))]
    >>> v = verdict_tables(rows, spec, {"train": ["Sochi"], "zero-shot": []})
    >>> v[0]["ratios"]["previous"]["effort"]["ratio"]
    0.8333333333333334
    >>> v[0]["verdict"]
    'learned vs previous: 0.83x evaluations (1 pair: no test; run >= 6 track x seed pairs)'
"""
from __future__ import annotations

import math
import os
import re
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.scene_keys import SCENE_COLUMN
from torchrl_warmstart.report.stats import paired_sign_test, paired_wilcoxon

__all__ = ["MIN_PAIRS", "ALPHA", "BASELINES", "verdict_tables", "verdict_markdown",
           "verdict_line", "overview_figure", "write_verdict", "budget_label", "done_word"]

log = get_logger(__name__)

#: fewest paired episodes for which a significance test is run
MIN_PAIRS = 6
#: the significance level of "more" / "fewer"
ALPHA = 0.05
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


def _effort_word(spec) -> str:
    """What the verdict compares as effort: evaluations, or the effort entry (steps)."""
    return _effort_name(spec) if spec.effort == "n_evals_mean" else spec.effort


def _quality_word(spec) -> str:
    """The quality's name in a sentence: its label without the unit."""
    return re.sub(r"\s*\([^)]*\)\s*$", "", spec.quality_label or spec.quality)


def _is_segment(row: Mapping, spec) -> bool:
    """A lap cut by ``max_steps`` and driven without failing: a segment, not a lap."""
    return bool(row.get("truncated")) or (bool(row.get("completed"))
                                          and not bool(row.get(spec.done_key, False)))


def done_word(rows: Sequence[Mapping], spec) -> str:
    """``spec.done_column`` ("laps"), or "segments" when an episode was cut by ``max_steps``.

    Examples:
        >>> from torchrl_warmstart.problems import get_problem_class
        >>> spec = get_problem_class("path_tracking").report_spec()
        >>> done_word([{"lap_completed": False, "completed": True}], spec)
        'segments'
        >>> done_word([{"lap_completed": True, "completed": True}], spec)
        'laps'
    """
    return "segments" if any(_is_segment(r, spec) for r in rows) else spec.done_column


def _done(row: Mapping, spec) -> bool:
    if "completed" in row and row.get("completed") is not None:
        return bool(row["completed"])
    return bool(row.get(spec.done_key, False))


def _pair(row: Mapping) -> tuple:
    return (row[SCENE_COLUMN], row.get("seed", 0), row.get("spawn", row.get("start", 0)))


def _ours(methods: Sequence[str]) -> str | None:
    for m in _LEARNED:
        if m in methods:
            return m
    return None


def _paired(rows_ours: Sequence[Mapping], rows_base: Sequence[Mapping],
            value: Callable[[Mapping], Any]) -> tuple[np.ndarray, np.ndarray]:
    a_idx = {_pair(r): value(r) for r in rows_ours}
    b_idx = {_pair(r): value(r) for r in rows_base}
    common = sorted((k for k in set(a_idx) & set(b_idx)
                     if a_idx[k] is not None and b_idx[k] is not None), key=str)
    return (np.array([float(a_idx[k]) for k in common]),
            np.array([float(b_idx[k]) for k in common]))


def _ratio(rows_ours: Sequence[Mapping], rows_base: Sequence[Mapping], key: str) -> dict:
    """Paired means of ``key``: ``n``, ``ours``, ``base``, ``ratio`` and the Wilcoxon ``p``
    (NaN with fewer than :data:`MIN_PAIRS` pairs or fewer than two differing pairs)."""
    a, b = _paired(rows_ours, rows_base, lambda r: r.get(key))
    if not a.size:
        return {"n": 0, "ratio": math.nan, "p": math.nan, "ours": math.nan, "base": math.nan}
    ratio = float(a.mean() / b.mean()) if b.mean() else (1.0 if not a.mean() else math.inf)
    p = paired_wilcoxon(a, b)["p"] if a.size >= MIN_PAIRS else math.nan
    return {"n": int(a.size), "ratio": ratio, "p": float(p), "ours": float(a.mean()),
            "base": float(b.mean()), "differ": int(np.count_nonzero(a != b))}


def _counts(rows_ours: Sequence[Mapping], rows_base: Sequence[Mapping],
            success: Callable[[Mapping], bool]) -> dict:
    """Paired successes: ``n``, ``ours``, ``base`` (counts) and the McNemar ``p``."""
    a, b = _paired(rows_ours, rows_base, lambda r: float(success(r)))
    if not a.size:
        return {"n": 0, "ours": 0, "base": 0, "p": math.nan}
    p = paired_sign_test(a > 0.5, b > 0.5)["p"] if a.size >= MIN_PAIRS else math.nan
    return {"n": int(a.size), "ours": int(a.sum()), "base": int(b.sum()), "p": float(p)}


def _fmt_p(p: float) -> str:
    if not math.isfinite(p):
        return ""
    return f"p = {p:.0e}" if p < 1e-3 else f"p = {p:.3f}"


def _sign(ours: float, base: float, higher_is_better: bool) -> int:
    """+1: ours is better, -1: worse, 0: equal (or not comparable)."""
    if not (math.isfinite(ours) and math.isfinite(base)) or ours == base:
        return 0
    return 1 if (ours > base) == higher_is_better else -1


def _state(sign: int, p: float, n: int) -> str:
    if n < MIN_PAIRS:
        return "untested"
    if sign and math.isfinite(p) and p < ALPHA:
        return "better" if sign > 0 else "worse"
    return "same"


def _criteria(me: str, b: str, by_m: Mapping[str, Sequence[Mapping]], spec,
              dword: str) -> list[dict]:
    """The comparisons of ``me`` with ``b`` in the order that decides: successes, hits,
    effort, quality. Each: ``key``, ``state`` (better / worse / same / untested), ``sign``
    (+1: ours is better in the raw numbers), ``n``, ``p``, ``name`` and ``value`` (the
    numbers: ``"13/13 vs 0/13"``, ``"0.83x"``) and ``fact`` (both)."""
    ours, base = by_m[me], by_m[b]
    out = []

    def add(key: str, n: int, p: float, sign: int, state: str, name: str, value: str,
            fact: str | None = None) -> None:
        out.append({"key": key, "n": n, "p": p, "sign": sign, "state": state, "name": name,
                    "value": value, "fact": fact or f"{name} {value}"})

    c = _counts(ours, base, lambda r: _done(r, spec))
    sign = _sign(c["ours"], c["base"], True)
    add("done", c["n"], c["p"], sign, _state(sign, c["p"], c["n"]), dword,
        f"{c['ours']}/{c['n']} vs {c['base']}/{c['n']}")
    if spec.hits:
        free = _counts(ours, base, lambda r: r.get(spec.hits) is not None
                       and float(r[spec.hits]) == 0)
        steps = _ratio(ours, base, spec.hits)
        s_free = _sign(free["ours"], free["base"], True)
        s_steps = _sign(steps["ours"], steps["base"], False)
        states = {_state(s_free, free["p"], free["n"]), _state(s_steps, steps["p"], steps["n"])}
        state = ("untested" if "untested" in states else "worse" if "worse" in states
                 else "better" if "better" in states else "same")
        sign = -1 if -1 in (s_free, s_steps) else 1 if 1 in (s_free, s_steps) else 0
        ps = [p for p in (free["p"], steps["p"]) if math.isfinite(p)]
        value = (f"hit-free {free['ours']}/{free['n']} vs {free['base']}/{free['n']}, "
                 f"hit steps {steps['ours']:.2f} vs {steps['base']:.2f} per episode")
        add("hits", free["n"], min(ps) if ps else math.nan, sign, state, "hits", value, value)
    for key, name in (("effort", _effort_word(spec)), ("quality", _quality_word(spec))):
        entry = spec.effort if key == "effort" else spec.quality
        if not entry:
            continue
        r = _ratio(ours, base, entry)
        if not r["n"]:
            continue
        sign = _sign(r["ours"], r["base"], False)
        value = f"{r['ratio']:.2f}x" if math.isfinite(r["ratio"]) else "n/a"
        if r["n"] >= MIN_PAIRS and not r.get("differ"):
            value += " (identical)"
        add(key, r["n"], r["p"], sign, _state(sign, r["p"], r["n"]), name, value,
            f"{value} {name}")
    return out


_PHRASES = {("done", "better"): "completes more {done} than",
            ("done", "worse"): "completes fewer {done} than",
            ("hits", "better"): "has fewer hits than",
            ("hits", "worse"): "has more hits than",
            ("effort", "better"): "needs fewer {effort} than",
            ("effort", "worse"): "needs more {effort} than",
            ("quality", "better"): "has a lower {quality} than",
            ("quality", "worse"): "has a higher {quality} than",
            ("done", "worse_ns"): "completes fewer {done}, not significantly, than",
            ("hits", "worse_ns"): "has more hits, not significantly, than",
            ("effort", "worse_ns"): "needs more {effort}, not significantly, than"}


def _with_p(text: str, p: float) -> str:
    return f"{text}, {_fmt_p(p)}" if math.isfinite(p) else text


def _named(c: Mapping) -> str:
    """``"laps: 7/7 vs 6/7, p = 1.000"``: a criterion with its name and p-value."""
    return _with_p(f"{c['name']}: {c['value']}" if c["key"] != "hits" else c["value"], c["p"])


def _clause(crit: Sequence[Mapping]) -> tuple[tuple, str]:
    """``(phrase key, detail)`` of one baseline. The first criterion that differs
    significantly decides; the earlier ones that differ in the raw numbers are named as
    not significant. Where ours is worse on an earlier criterion, even not significantly,
    that criterion leads ("has more hits, not significantly, than ...") and the later gain
    follows it ("though ..."): a gain after a loss is never the headline. A later criterion
    that goes the other way significantly is named ("though ...")."""
    for i, c in enumerate(crit):
        if c["state"] not in ("better", "worse"):
            continue
        but = [e for e in crit[:i] if e["sign"] < 0] if c["state"] == "better" else []
        if but:  # worse first, if not significantly: the gain after it is no win
            detail = "; ".join(_with_p(e["value"], e["p"]) for e in but)
            detail += f"; though {_named(c)}"
            other = [e for e in crit[:i] if e["sign"] and e not in but]
            if other:
                detail += "; no significant difference in " + "; ".join(map(_named, other))
            after = [e for e in crit[i + 1:] if e["state"] == "worse"]
            if after:
                detail += "; and " + "; ".join(map(_named, after))
            return (but[0]["key"], "worse_ns"), detail
        detail = _with_p(c["value"], c["p"])
        other = [e for e in crit[:i] if e["sign"]]
        if other:
            detail += "; no significant difference in " + "; ".join(map(_named, other))
        opposite = "worse" if c["state"] == "better" else "better"
        after = [e for e in crit[i + 1:] if e["state"] == opposite]
        if after:
            detail += "; though " + "; ".join(map(_named, after))
        return (c["key"], c["state"]), detail
    shown = [e for e in crit if e["sign"] or e["key"] == "effort"] or crit[:1]
    return ("none", "same"), "; ".join(map(_named, shown))


def _join(items: Sequence[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def verdict_line(entry: Mapping, spec) -> str:
    """One sentence per table: what decides first (successes, hits, effort, quality).

    Examples:
        >>> from torchrl_warmstart.problems import get_problem_class
        >>> spec = get_problem_class("path_tracking").report_spec()
        >>> rows = [{"scene": f"T{i}", "method": m, "cap": 1, "seed": 0, "lap_completed": ok,
        ...          "n_evals_mean": 1.0} for i in range(13)
        ...         for m, ok in (("learned", True), ("previous", False))]
        >>> verdict_tables(rows, spec, {"train": [], "zero-shot": []})[0]["verdict"]
        'learned completes more laps than previous (13/13 vs 0/13, p = 2e-04)'
    """
    me, methods = entry["ours"], entry["methods"]
    dword = entry.get("done_word", spec.done_column)
    if me is None:
        return f"no learned start in this evaluation: nothing to compare ({', '.join(methods)})"
    if not entry.get("criteria"):
        return f"{me} alone: {dword} {methods[me]['done']}/{methods[me]['episodes']}"
    words = {"done": dword, "effort": _effort_word(spec), "quality": _quality_word(spec)}
    n = max(c[0]["n"] for c in entry["criteria"].values())
    if n < MIN_PAIRS:  # the plain numbers, one note on the missing test
        parts = []
        for b, crit in entry["criteria"].items():
            facts = [c["fact"] for c in crit if c["key"] == "effort" or c["sign"]]
            parts.append(f"{me} vs {b}: " + ", ".join(facts or [crit[0]["fact"]]))
        return ("; ".join(parts) + f" ({n} pair{'s' if n != 1 else ''}: no test; "
                f"run >= {MIN_PAIRS} {spec.pair_word} pairs)")
    groups: dict[tuple, list[str]] = defaultdict(list)
    for b, crit in entry["criteria"].items():
        key, detail = _clause(crit)
        groups[key].append(f"{b} ({detail})")
    order = [(k, s) for k in ("done", "hits", "effort", "quality")
             for s in ("better", "worse", "worse_ns")]  # quality is last: never "worse_ns"
    parts = []
    for key in sorted(groups, key=lambda k: order.index(k) if k in order else len(order)):
        if key == ("none", "same"):
            what = ", ".join(w for w in (dword, "hits" if spec.hits else "", words["effort"],
                                         words["quality"]) if w)
            parts.append(f"{me} shows no significant difference in {what} from "
                         + _join(groups[key]))
        else:
            parts.append(f"{me} " + _PHRASES[key].format(**words) + " " + _join(groups[key]))
    return "; ".join(parts)


def verdict_tables(rows: Sequence[Mapping], spec, splits: Mapping[str, Sequence[str]],
                   ours: str | None = None) -> list[dict]:
    """Per (split, budget): each method's numbers, and ours' comparisons with each baseline.

    Args:
        rows: the evaluation's per-episode rows (``summary.json``'s ``runs``).
        spec: the problem's :class:`~torchrl_warmstart.problems.ReportSpec`.
        splits: split name -> scene names; scenes in no split go to ``"other"``.
        ours: the method the verdict is about (default: ``learned`` / ``full`` if present).

    Returns:
        One dict per (split, cap): ``split``, ``cap``, ``done_word`` ("laps", or "segments"
        for laps cut by ``max_steps``), ``methods`` (name -> ``done``, ``episodes``,
        ``hit_free``, ``hits``, ``effort``, ``evals``, ``ms``, ``policy_ms``, ``quality``),
        ``ours``, ``ratios`` (baseline -> metric -> ``{"n", "ratio", "p"}``), ``criteria``
        (baseline -> the ranked comparisons) and ``verdict``.
    """
    scene_split = {s: name for name, scenes in splits.items() for s in scenes}
    groups: dict[tuple, list[Mapping]] = defaultdict(list)
    for r in rows:
        groups[(scene_split.get(r[SCENE_COLUMN], "other"), int(r["cap"]))].append(r)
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
            if spec.hits:
                methods[m]["hit_free"] = int(sum(r.get(spec.hits) is not None
                                                 and float(r[spec.hits]) == 0 for r in mr))
                methods[m]["hits"] = mean(spec.hits)
        dword = done_word(rs, spec)
        me = ours if ours in by_m else _ours(list(by_m))
        ratios, criteria = {}, {}
        if me is not None:
            for b in [b for b in BASELINES if b in by_m and b != me]:
                ratios[b] = {name: _ratio(by_m[me], by_m[b], key) for name, key in
                             (("effort", spec.effort), ("ms", "solve_time_ms_mean"),
                              ("quality", spec.quality), ("hits", spec.hits)) if key}
                criteria[b] = _criteria(me, b, by_m, spec, dword)
        entry = {"split": split, "cap": cap, "done_word": dword, "methods": methods, "ours": me,
                 "ratios": ratios, "criteria": criteria}
        entry["verdict"] = verdict_line(entry, spec)
        out.append(entry)
    return out


def _fmt_ratio(r: Mapping | None) -> str:
    if not r or not math.isfinite(r.get("ratio", math.nan)):
        return "n/a"
    p = _fmt_p(r["p"])
    return f"{r['ratio']:.3f}x" + (f" ({p})" if p else "")


def _md(text: str) -> str:
    return str(text).replace("|", "\\|")


#: what the tables' time column is (the time a deployment pays per step)
STEP_MS_NOTE = ("step ms: the controller's whole step (observation, warm start, query, solve), "
                "as a deployed WarmStartedMPC pays it; (policy): its warm start's share")


def _num(v: float, digits: int = 1) -> str:
    return f"{v:.{digits}f}" if isinstance(v, (int, float)) and math.isfinite(v) else "n/a"


def _method_rows(t: Mapping, spec) -> tuple[list[str], list[list[str]]]:
    """The per-method table of one (split, budget): header and cells."""
    from torchrl_warmstart.infra.plotting import _order

    effort = _effort_word(spec)
    head = ["method", t.get("done_word", spec.done_column)]
    if spec.hits:
        head += ["hit-free", "hit steps"]
    head.append(f"{_effort_name(spec)} per step")
    if effort != _effort_name(spec):
        head.append(effort)
    head += ["step ms", "(policy)"]  # the controller's whole step, its policy share
    if spec.quality:
        head.append(spec.quality_label or spec.quality)
    cells = []
    for m in _order(list(t["methods"])):
        v = t["methods"][m]
        row = [m, f"{v['done']}/{v['episodes']}"]
        if spec.hits:
            row += [f"{v['hit_free']}/{v['episodes']}", _num(v["hits"], 2)]
        row.append(_num(v["evals"]))
        if effort != _effort_name(spec):
            row.append(_num(v["effort"]))
        row += [_num(v["ms"], 2), _num(v["policy_ms"], 3)]
        if spec.quality:
            row.append(_num(v["quality"], 3))
        cells.append(row)
    return head, cells


def _ratio_rows(t: Mapping, spec) -> tuple[list[str], list[list[str]]]:
    head = [f"{t['ours']} / baseline", "pairs", _effort_word(spec), "ms/step"]
    if spec.hits:
        head.append("hit steps")
    if spec.quality:
        head.append(spec.quality_label or spec.quality)
    cells = []
    for b, rs in t["ratios"].items():
        row = [b, str(rs.get("effort", {}).get("n", 0)), _fmt_ratio(rs.get("effort")),
               _fmt_ratio(rs.get("ms"))]
        if spec.hits:
            row.append(_fmt_ratio(rs.get("hits")))
        if spec.quality:
            row.append(_fmt_ratio(rs.get("quality")))
        cells.append(row)
    return head, cells


def _md_table(head: Sequence[str], cells: Sequence[Sequence[str]], bold: str | None = None) -> str:
    out = "| " + " | ".join(_md(h) for h in head) + " |\n|" + "---|" * len(head) + "\n"
    for row in cells:
        row = [f"**{row[0]}**" if row[0] == bold else row[0], *row[1:]]
        out += "| " + " | ".join(_md(c) for c in row) + " |\n"
    return out


def verdict_markdown(tables: Sequence[Mapping], spec, title: str = "") -> str:
    """``summary.md``: the verdicts first (one line per split and budget, each once), then
    one section per (split, budget) with the methods' numbers and the ratios.

    Examples:
        >>> from torchrl_warmstart.problems import get_problem_class
        >>> spec = get_problem_class("pendulum").report_spec()
        >>> rows = [{"scene": "long", "method": m, "cap": 64, "seed": 0, "swung_up": True,
        ...          "steps": 90, "angle_error_mean": 0.5} for m in ("previous", "learned")]
        >>> md = verdict_markdown(verdict_tables(rows, spec, {"train": [], "test": []}), spec)
        >>> md.count("learned vs previous"), "| mean \\\\|angle error\\\\| (rad) |" in md
        (1, True)
    """
    buf = [f"# {title or spec.title}: summary\n\n"]
    test = spec.split_names[1]
    lead = sorted(tables, key=lambda t: (t["split"] != test,))
    for t in lead:
        buf.append(f"**Verdict ({t['split']}, {budget_label(spec, t['cap'])}):** "
                   f"{_md(t['verdict'])}.\n\n")
    for t in tables:
        buf.append(f"## {t['split']}, {budget_label(spec, t['cap'])}\n\n")
        buf.append(_md_table(*_method_rows(t, spec), bold=t["ours"]))
        if t["ratios"]:
            buf.append(f"\nRatios (lower is better; p: paired Wilcoxon over {spec.pair_word} "
                       f"pairs, when >= {MIN_PAIRS}):\n\n")
            buf.append(_md_table(*_ratio_rows(t, spec)))
        buf.append("\n")
    buf.append(f"{STEP_MS_NOTE}\n")
    return "".join(buf)


def _console_table(tables: Sequence[Mapping], spec) -> str:
    """The verdict tables as aligned text (no header is ever cut)."""
    lines = []
    for t in tables:
        lines.append(f"{t['split']}, {budget_label(spec, t['cap'])}:")
        for head, cells in (_method_rows(t, spec), _ratio_rows(t, spec) if t["ratios"] else ([], [])):
            if not head:
                continue
            widths = [max(len(str(x)) for x in col) for col in zip(head, *cells)]
            for row in (head, *cells):
                lines.append("  " + " ".join(f"{c:<{w}}" if i == 0 else f"{c:>{w}}"
                                             for i, (c, w) in enumerate(zip(row, widths))))
        lines.append(f"  verdict: {t['verdict']}")
    lines.append(STEP_MS_NOTE)
    return "\n".join(lines)


def _scalar_series(run_dir: Path, metric: str) -> np.ndarray:
    """``(n, 2)`` step/value of a training scalar from either dashboard layout."""
    from torchrl_warmstart.infra.dashboard import read_dashboard

    return read_dashboard(run_dir / "logs", f"train/{metric}")


#: what a failed episode missed, per ``done_column`` (the overview's cross marker)
_MISSED = {"laps": "lap not completed", "goals": "goal not reached",
           "upright": "not swung up", "successes": "episode failed"}
#: the y label of an effort that is not a per-step count
_EFFORT_LABELS = {"steps": "steps per episode (fewer: sooner done)"}


def _effort_label(spec) -> str:
    """The overview's effort axis: ``"evaluations per step"``, ``"steps per episode ..."``.

    Examples:
        >>> from types import SimpleNamespace as S
        >>> _effort_label(S(effort="n_evals_mean", cap_word="evaluation cap"))
        'evaluations per step'
        >>> _effort_label(S(effort="steps", cap_word="samples"))
        'steps per episode (fewer: sooner done)'
    """
    if spec.effort == "n_evals_mean":
        return f"{_effort_name(spec)} per step"
    return _EFFORT_LABELS.get(spec.effort, spec.effort)


def _varying(data: np.ndarray) -> bool:
    """A training curve worth a panel: finite values that change (MPPI's evaluations per
    step are its fixed samples: a flat line says nothing)."""
    v = data[:, 1][np.isfinite(data[:, 1])] if len(data) else data
    return len(v) > 1 and float(np.ptp(v)) > 1e-9 * max(1.0, float(np.abs(v).max()))


def overview_figure(rows: Sequence[Mapping], spec, path: str | os.PathLike,
                    run_dir: str | os.PathLike | None = None,
                    curves: Sequence[str] = ("bc_val_loss", "reward", "n_evals")) -> Path | None:
    """Effort and quality per scene per method (two panels per budget: e.g. evaluations per
    step and mean |xte|; a cross above a bar marks a scene where not every episode
    succeeded) and, when ``run_dir`` holds a training dashboard, its training curves (a
    constant curve is left out).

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
            if len(data) and _varying(data):
                series[m] = data
    metrics = [(spec.effort, _effort_label(spec))]
    if spec.quality and any(r.get(spec.quality) is not None for r in rows):
        metrics.append((spec.quality, spec.quality_label or spec.quality))
    n = len(caps) * len(metrics) + len(series)
    plt = _plt()
    n_scenes = len({r[SCENE_COLUMN] for r in rows})
    cell = max(4.2, 0.45 * n_scenes + 1.8)
    fig, axes = plt.subplots(1, n, figsize=(cell * len(caps) * len(metrics) + 3.4 * len(series),
                                            4.0), squeeze=False)
    axes = list(axes[0])
    missed = _MISSED.get(spec.done_column, "episode failed")
    panels = [(cap, key, label) for cap in caps for key, label in metrics]
    for ax, (cap, key, label) in zip(axes, panels):
        rs = [r for r in rows if int(r["cap"]) == cap]
        scenes = list(dict.fromkeys(r[SCENE_COLUMN] for r in rs))
        methods = _order(list(dict.fromkeys(r["method"] for r in rs)))
        width = 0.8 / max(len(methods), 1)
        any_failed, top = False, 0.0
        for i, m in enumerate(methods):
            xs, ys, failed = [], [], []
            for j, s in enumerate(scenes):
                mr = [r for r in rs if r[SCENE_COLUMN] == s and r["method"] == m]
                vals = [float(r[key]) for r in mr if r.get(key) is not None]
                if not vals:
                    continue
                xs.append(j + (i - (len(methods) - 1) / 2) * width)
                ys.append(float(np.mean(vals)))
                failed.append(not all(_done(r, spec) for r in mr))
            ax.bar(xs, ys, width=width, color=method_color(m), label=m)
            top = max([top, *ys])
            fx = [x for x, f in zip(xs, failed) if f]
            fy = [y for y, f in zip(ys, failed) if f]
            if fx:
                any_failed = True
                ax.plot(fx, fy, "x", color="black", ms=7, mew=2, linestyle="none")
        if any_failed:
            ax.plot([], [], "x", color="black", ms=7, mew=2, linestyle="none",
                    label=missed)
        if top <= 0:  # e.g. no hit steps at all: say so instead of an empty, negative axis
            ax.set_ylim(0, 1)
            ax.text(0.5, 0.5, "0 for every method", transform=ax.transAxes, ha="center",
                    fontsize=8, color="0.35")
        else:
            ax.set_ylim(bottom=0)
        ax.set_xticks(range(len(scenes)))
        ax.set_xticklabels(scenes, rotation=45, ha="right", fontsize=7)
        ax.set_ylabel(label, fontsize=8)
        ax.set_title(f"{budget_label(spec, cap)}: {label.split(' (')[0]}", fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    for ax, (m, data) in zip(axes[len(panels):], series.items()):
        ax.plot(data[:, 0], data[:, 1], color=method_color("learned"), lw=1.1)
        ax.set_title(f"training: {m}", fontsize=9)
        ax.set_xlabel("epoch" if m.startswith("bc_") else "frames", fontsize=8)
        if m.startswith("bc_") and np.all(data[:, 1] > 0):
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    legend: dict = {}  # one legend for every panel, above them: it never hides a bar
    for ax in axes[:len(panels)]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            legend.setdefault(lab, h)
    fig.suptitle(spec.title, fontsize=10, y=0.99)
    if legend:
        fig.legend(list(legend.values()), list(legend), loc="upper center", ncol=len(legend),
                   fontsize=8, frameon=False, bbox_to_anchor=(0.5, 0.94))
    fig.tight_layout(rect=(0, 0, 1, 0.88))
    return _save(fig, path)


def write_verdict(summary: Mapping[str, Any], problem, out_dir: str | os.PathLike,
                  run_dir: str | os.PathLike | None = None, figure: bool = True) -> Path | None:
    """Prints the verdict table, writes ``summary.md`` and ``overview.png`` into ``out_dir``.

    Args:
        summary: an evaluation summary (``runs`` rows), as :func:`~torchrl_warmstart.evaluate.evaluate`
            returns it.
        problem: the run's :class:`~torchrl_warmstart.problems.Problem`: its reporting half
            (:class:`~torchrl_warmstart.problems.ProblemReporting`: ``report_spec``,
            ``name``) and, for the splits, its ``scene_names`` (the defining half's).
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
