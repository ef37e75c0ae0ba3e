"""MPPI fixed cost per solve, this checkout vs a baseline revision, side by side in one process.

The baseline's ``mpc/mppi.py`` and ``problems/navigation/model.py`` are read with
``git show REV:PATH`` into a temporary module pair and built with the same navigation
defaults as this checkout's :func:`~torchrl_warmstart.problems.navigation.model.navigation_mppi`
(K samples, H = 25, 1 iteration, seed 0). Both run the same calls, interleaved in
blocks, so that a change of machine load hits both alike:

- ``solve`` from a fixed guess at each K of the ladder;
- ``evaluate_plans`` of K plans (one batched rollout and cost, with the local-map crop);
- the **fixed cost** two ways: ``solve - evaluate_plans`` at K = 200 (the definition of
  ``bench_controller.py``: what a solve adds to one batched evaluation of its K plans),
  and the intercept of a least-squares line through ``solve(K)`` over the ladder (what a
  solve costs at K -> 0, the batched cost's own per-call overhead included).

States: the curved_2 spawn from rest (v = 0: the speed clamp binds for samples with
negative throttle) and the same pose at 8 m/s. Threads: 1. The clock is the thread's
CPU time by default (``--clock cpu``: on a shared, oversubscribed machine the wall time
of a 2 ms call is mostly waiting for a core); ``--clock wall`` for wall time. Prints the
medians, the ratios and ``os.getloadavg()``; ``--json`` writes them.

Usage::

    python benchmarks/bench_mppi_fixed.py                       # vs 05875f2 (before issue 26)
    python benchmarks/bench_mppi_fixed.py --baseline main --reps 60 --json out.json
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
LADDER = (10, 25, 50, 100, 200)


def _load_baseline(rev: str, tmp: Path):
    """The baseline's MPPI solver module and navigation model module."""
    def show(path: str) -> str:
        return subprocess.run(["git", "show", f"{rev}:{path}"], cwd=ROOT, check=True,
                              capture_output=True, text=True).stdout

    (tmp / "_base_mppi.py").write_text(show("torchrl_warmstart/mpc/mppi.py"))
    (tmp / "_base_model.py").write_text(show("torchrl_warmstart/problems/navigation/model.py")
                                        .replace("from torchrl_warmstart.mpc.mppi import",
                                                 "from _base_mppi import"))
    mods = []
    for name in ("_base_mppi", "_base_model"):
        spec = importlib.util.spec_from_file_location(name, tmp / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
        mods.append(mod)
    return mods


def _solvers(base_mppi, base_model, k: int):
    from torchrl_warmstart.problems.navigation.model import navigation_mppi

    new = navigation_mppi(num_samples=k, seed=0)
    old = base_mppi.MPPISolver(base_model.NavigationMPPIModel(), u_max=(0.6, 5.0),
                               noise_sigma=(0.3, 1.5), num_samples=k, seed=0)
    return old, new


#: the clock of the timings: the thread's CPU time (``cpu``, not charged with the time
#: the thread waits for a core on a loaded machine) or wall time (``wall``)
CLOCKS = {"cpu": time.thread_time, "wall": time.perf_counter}


def _median_pair(fa, fb, reps: int, block: int = 5, clock=time.thread_time
                 ) -> tuple[float, float]:
    for _ in range(3):
        fa()
        fb()
    ta, tb = [], []
    while len(ta) < reps:
        for f, out in ((fa, ta), (fb, tb)):
            for _ in range(block):
                t0 = clock()
                f()
                out.append(clock() - t0)
    return float(np.median(ta) * 1e3), float(np.median(tb) * 1e3)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", default="05875f2")
    ap.add_argument("--map", default="curved_2")
    ap.add_argument("--reps", type=int, default=40)
    ap.add_argument("--clock", choices=sorted(CLOCKS), default="cpu")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    clock = CLOCKS[args.clock]
    torch.set_num_threads(1)
    from torchrl_warmstart.problems.navigation.maps import get_map
    from torchrl_warmstart.problems.navigation.query import NavigationQuery

    nav_map = get_map(args.map)
    spawn = nav_map.spawn_states(v0=0.0)[0]
    states = {"from_rest": spawn, "at_8_m_s": np.r_[spawn[:3], 8.0]}
    rng = np.random.default_rng(0)
    guess = np.clip(rng.normal(0.0, [0.1, 0.5], (25, 2)), [-0.6, -5.0], [0.6, 5.0])
    load0 = os.getloadavg()
    report: dict = {"baseline": args.baseline, "map": args.map, "torch": torch.__version__,
                    "clock": args.clock,
                    "load_before": load0, "states": {}}
    with tempfile.TemporaryDirectory() as tmp:
        base_mppi, base_model = _load_baseline(args.baseline, Path(tmp))
        for sname, state in states.items():
            q = NavigationQuery.from_map(nav_map, state)
            rows = []
            for k in LADDER:
                old, new = _solvers(base_mppi, base_model, k)
                plans = np.zeros((k, 25, 2))
                s_old, s_new = _median_pair(lambda: old.solve(q, guess), lambda: new.solve(q, guess),
                                            args.reps, clock=clock)
                e_old, e_new = _median_pair(lambda: old.evaluate_plans(q, plans),
                                            lambda: new.evaluate_plans(q, plans), args.reps,
                                            clock=clock)
                rows.append({"K": k, "solve_ms_old": s_old, "solve_ms_new": s_new,
                             "eval_ms_old": e_old, "eval_ms_new": e_new})
            ks = np.array([r["K"] for r in rows], dtype=float)
            fit = {}
            for tag in ("old", "new"):
                slope, icpt = np.polyfit(ks, [r[f"solve_ms_{tag}"] for r in rows], 1)
                last = rows[-1]
                fit[tag] = {"intercept_ms": float(icpt), "per_sample_us": float(1e3 * slope),
                            "fixed_ms_K200": last[f"solve_ms_{tag}"] - last[f"eval_ms_{tag}"]}
            report["states"][sname] = {"ladder": rows, "fit": fit}
            print(f"\n== {sname} ({args.map}), baseline {args.baseline} vs this checkout ==")
            print("   K   solve old   solve new   ratio   eval old   eval new")
            for r in rows:
                print(f"{r['K']:4d}  {r['solve_ms_old']:9.3f}  {r['solve_ms_new']:10.3f}  "
                      f"{r['solve_ms_new'] / r['solve_ms_old']:6.3f}  {r['eval_ms_old']:9.3f}  "
                      f"{r['eval_ms_new']:9.3f}")
            for tag in ("old", "new"):
                f = fit[tag]
                print(f"{tag}: fixed (solve - eval, K=200) {f['fixed_ms_K200']:.3f} ms; "
                      f"intercept {f['intercept_ms']:.3f} ms, {f['per_sample_us']:.1f} us/sample")
    report["load_after"] = os.getloadavg()
    print(f"\nload average before {load0}, after {report['load_after']}")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
