"""Tables of the issue-19 measurements from evaluation outputs (summary.json + per-step CSVs).

    python docs/results/2026-12-17_self_supervised/analyze.py NAME=EVAL_DIR[:METHOD] ... --cap 100

Per method: laps, mean evaluations per solve, |xte|, ms per step (solve + inference), the
share of steps that run to the cap and of steps whose guess alone meets the stop rule (1
evaluation; a portfolio's floor is its candidate count + 1), per zero-shot track and in
total, and paired Wilcoxon tests of evaluations per solve against ``previous``.
"""
from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

from torchrl_warmstart.report.stats import paired_wilcoxon

ZERO_SHOT = ["Nuerburgring", "BrandsHatch", "Oschersleben", "Shanghai", "Melbourne",
             "Catalunya", "IMS"]


def load(spec: str, cap: int) -> tuple[str, dict]:
    name, rest = spec.split("=", 1)
    path, _, method = rest.partition(":")
    summ = json.loads((Path(path) / "summary.json").read_text())
    out = {}
    for r in summ["runs"]:
        if int(r["cap"]) != cap or (method and r["method"] != method):
            continue
        recs = sorted((Path(path) / "laps" / r["track"]).glob(f"{r['method']}_cap{cap}_*.csv"))
        n = np.concatenate([np.loadtxt(f, delimiter=",", skiprows=1, ndmin=2)[:, 8] for f in recs])
        floor = n.min()
        out[r["track"]] = {**r, "at_cap": float(np.mean(n >= cap)),
                           "guess_meets": float(np.mean(n <= floor)), "floor": float(floor)}
    return name, out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--cap", type=int, default=100)
    ap.add_argument("--baseline", default="previous")
    a = ap.parse_args()
    data = dict(load(s, a.cap) for s in a.runs)
    print("| method | track | laps | evals/solve | mean abs xte (m) | ms/step | at cap | guess alone meets rule |")
    print("|---|---|---|---|---|---|---|---|")
    for name, rows in data.items():
        for t in [t for t in rows if t not in ZERO_SHOT] + [t for t in ZERO_SHOT if t in rows]:
            r = rows[t]
            print(f"| {name} | {t} | {int(r['lap_completed'])} | {r['n_evals_mean']:.1f} | "
                  f"{r['xte_abs_mean']:.4f} | {r['solve_time_ms_mean']:.2f} | "
                  f"{100 * r['at_cap']:.1f}% | {100 * r['guess_meets']:.1f}% |")
        zs = [rows[t] for t in ZERO_SHOT if t in rows]
        if zs:
            print(f"| **{name}** | **zero-shot mean** | {sum(int(r['lap_completed']) for r in zs)}/"
                  f"{len(zs)} | {np.mean([r['n_evals_mean'] for r in zs]):.1f} | "
                  f"{np.mean([r['xte_abs_mean'] for r in zs]):.4f} | "
                  f"{np.mean([r['solve_time_ms_mean'] for r in zs]):.2f} | "
                  f"{100 * np.mean([r['at_cap'] for r in zs]):.1f}% | "
                  f"{100 * np.mean([r['guess_meets'] for r in zs]):.1f}% |")
    base = data.get(a.baseline)
    if base:
        print(f"\nZero-shot ratios to {a.baseline} (paired over tracks; Wilcoxon two-sided):")
        for name, rows in data.items():
            if name == a.baseline:
                continue
            ts = [t for t in ZERO_SHOT if t in rows and t in base]
            x = [rows[t]["n_evals_mean"] for t in ts]
            y = [base[t]["n_evals_mean"] for t in ts]
            e = [rows[t]["xte_abs_mean"] for t in ts]
            f = [base[t]["xte_abs_mean"] for t in ts]
            ms = [rows[t]["solve_time_ms_mean"] for t in ts]
            mb = [base[t]["solve_time_ms_mean"] for t in ts]
            w = paired_wilcoxon(x, y) if len(ts) > 1 else {}
            print(f"- {name}: evals {np.mean(x) / np.mean(y):.3f}x, |xte| {np.mean(e) / np.mean(f):.3f}x, "
                  f"ms/step {np.mean(ms) / np.mean(mb):.3f}x over {len(ts)} tracks; Wilcoxon on evals {w}")


if __name__ == "__main__":
    main()
