"""Issue-19 tables over seeds: per method, pooled over (zero-shot track, seed) pairs.

    python docs/results/2026-12-17_three_seeds/analyze_seeds.py \\
        learned=RUN0/eval:learned,RUN1/eval:learned,RUN2/eval:learned \\
        previous=RUN0/eval:previous,... --cap 100 --baseline previous

Each ``NAME=DIR[:METHOD],DIR[:METHOD],...`` lists one evaluation directory per seed
(``summary.json`` and ``laps/<track>/<method>_cap<cap>_*.csv``). Per method: laps, mean
evaluations per solve, mean |xte|, ms per step (solve + the policy's inference), the share
of steps that run to the cap and of steps whose guess alone meets the stop rule (one
evaluation; a portfolio's floor is its candidate count + 1). Ratios to the baseline are
ratios of means over the pooled pairs, with paired two-sided Wilcoxon signed-rank tests.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from torchrl_warmstart.report.stats import paired_wilcoxon

ZERO_SHOT = ["Nuerburgring", "BrandsHatch", "Oschersleben", "Shanghai", "Melbourne",
             "Catalunya", "IMS"]
TRAIN = ["Zandvoort", "Sochi", "Hockenheim", "generated_0", "generated_1", "generated_2"]


def load_dir(path: str, method: str, cap: int) -> dict:
    summ = json.loads((Path(path) / "summary.json").read_text())
    out = {}
    for r in summ["runs"]:
        if int(r["cap"]) != cap or (method and r["method"] != method):
            continue
        recs = sorted((Path(path) / "laps" / r["track"]).glob(f"{r['method']}_cap{cap}_seed{r['seed']}*.csv")) \
            or sorted((Path(path) / "laps" / r["track"]).glob(f"{r['method']}_cap{cap}_*.csv"))
        n = np.concatenate([np.loadtxt(f, delimiter=",", skiprows=1, ndmin=2)[:, 8] for f in recs])
        out[(r["track"], int(r["seed"]))] = {**r, "at_cap": float(np.mean(n >= cap)),
                                             "guess_meets": float(np.mean(n <= n.min()))}
    return out


def load(spec: str, cap: int) -> tuple[str, dict]:
    name, rest = spec.split("=", 1)
    rows = {}
    for part in rest.split(","):
        path, _, method = part.partition(":")
        rows.update(load_dir(path, method, cap))
    return name, rows


def table(data: dict, tracks: list[str], title: str) -> None:
    print(f"\n### {title}\n")
    print("| method | pairs | laps | evals/solve | mean abs xte (m) | ms/step (incl. policy) | "
          "at cap | guess alone meets rule |")
    print("|---|---|---|---|---|---|---|---|")
    for name, rows in data.items():
        zs = [r for (t, _), r in rows.items() if t in tracks]
        if not zs:
            continue
        print(f"| {name} | {len(zs)} | {sum(int(r['lap_completed']) for r in zs)}/{len(zs)} | "
              f"{np.mean([r['n_evals_mean'] for r in zs]):.1f} | "
              f"{np.mean([r['xte_abs_mean'] for r in zs]):.4f} | "
              f"{np.mean([r['solve_time_ms_mean'] for r in zs]):.3f} | "
              f"{100 * np.mean([r['at_cap'] for r in zs]):.1f}% | "
              f"{100 * np.mean([r['guess_meets'] for r in zs]):.1f}% |")


def ratios(data: dict, base_name: str, tracks: list[str], title: str) -> None:
    base = data.get(base_name)
    if not base:
        return
    print(f"\n{title}: ratios to {base_name} over paired (track, seed); Wilcoxon two-sided\n")
    for name, rows in data.items():
        if name == base_name:
            continue
        keys = sorted(k for k in rows if k in base and k[0] in tracks)
        if len(keys) < 2:
            continue
        out = []
        for col, label in (("n_evals_mean", "evals"), ("xte_abs_mean", "|xte|"),
                           ("solve_time_ms_mean", "ms/step")):
            x = [rows[k][col] for k in keys]
            y = [base[k][col] for k in keys]
            p = paired_wilcoxon(x, y)["p"]
            lower = sum(a < b for a, b in zip(x, y))
            out.append(f"{label} {np.mean(x) / np.mean(y):.3f}x (p = {p:.2g}, lower on "
                       f"{lower}/{len(keys)})")
        gm = np.mean([rows[k]["guess_meets"] for k in keys])
        gb = np.mean([base[k]["guess_meets"] for k in keys])
        print(f"- {name}: " + "; ".join(out) + f"; guess-alone share {gm / max(gb, 1e-9):.2f}x")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--cap", type=int, default=100)
    ap.add_argument("--baseline", default="previous")
    ap.add_argument("--also", default=None, help="a second baseline for the ratios (e.g. bc_only)")
    a = ap.parse_args()
    data = dict(load(s, a.cap) for s in a.runs)
    table(data, ZERO_SHOT, f"Zero-shot tracks, cap {a.cap}")
    table(data, TRAIN, f"Training tracks, cap {a.cap}")
    ratios(data, a.baseline, ZERO_SHOT, "Zero-shot")
    if a.also:
        ratios({k: v for k, v in data.items() if k != a.baseline}, a.also, ZERO_SHOT, "Zero-shot")
    ratios(data, a.baseline, TRAIN, "Training")


if __name__ == "__main__":
    main()
