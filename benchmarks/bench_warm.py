"""Is a near-answer start cheap? COBYLA formulations, backends and trust radii side by side.

On seeded states visited in closed loop on the TRAINING tracks (the paper's MPC:
previous-solution start, cap 100), every configuration solves from three starts:

- ``zeros``;
- ``previous``: the closed loop's shifted previous solution at that state;
- ``near``: a cap-1000 reference solve's plan, perturbed by N(0, 0.02) in normalized units.

Each solve runs to the cap (no stop rule: equal budgets), and the script prints, per
configuration and start, the median ms per solve, the mean evaluations, and the median
cost relative to the cap-1000 reference (25 x 2, scipy_fortran, from the previous
solution). A second table gives the evaluations to reach a stop rule. All configurations
run interleaved state by state, so the machine's load is shared evenly: compare ratios,
not absolute times. With ``--baseline ../torchrl_warmstart-main`` the ``main`` branch's solver
(``blocking=None``, cap 100) is timed in the same loop (before/after ratio).

Usage::

    python benchmarks/bench_warm.py                    # 30 states per training track
    python benchmarks/bench_warm.py --states 10 --quick
    python benchmarks/bench_warm.py --baseline ../torchrl_warmstart-main --json out.json
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

TRAIN = ("Zandvoort", "Sochi", "Hockenheim")


def configs(quick: bool) -> dict[str, dict]:
    """name -> CobylaSolver keyword arguments (cap and stop rule are set by the caller)."""
    from torchrl_warmstart.mpc import available_backends

    out = {"paper 25x2 scipy_fortran": dict()}
    for k in (3, 5, 8):
        out[f"k={k} scipy_fortran"] = dict(blocking=k)
    for rb in (0.02, 0.05, 0.3):
        out[f"25x2 scipy_fortran rhobeg={rb}"] = dict(rhobeg=rb)
        out[f"k=5 scipy_fortran rhobeg={rb}"] = dict(blocking=5, rhobeg=rb)
    if quick:
        return out
    # nlopt: COBYLA on 25 x 2 takes ~6x scipy's time and NEWUOA_BOUND on k = 5 ~1000x
    # (one probe, Sochi), so they are left out of the grid; BOBYQA needs 2n + 1 = 101
    # evaluations to start on 25 x 2, more than the cap.
    have = set(available_backends())
    grid = {"nlopt": (5,), "nlopt_bobyqa": (3, 5, 8), "nlopt_sbplx": (None, 5)}
    for be, knots in grid.items():
        if be not in have:
            continue
        for k in knots:
            out[f"{'25x2' if k is None else f'k={k}'} {be}"] = dict(backend=be, blocking=k)
    return out


def load_baseline(root: Path):
    """The ``CobylaSolver`` class of another checkout (imports resolve to this one's package)."""
    spec = importlib.util.spec_from_file_location(
        "_baseline_cobyla", root / "torchrl_warmstart" / "mpc" / "cobyla.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.CobylaSolver


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--states", type=int, default=30, help="states per training track")
    ap.add_argument("--cap", type=int, default=100)
    ap.add_argument("--ref-cap", type=int, default=1000)
    ap.add_argument("--quick", action="store_true", help="scipy_fortran configurations only")
    ap.add_argument("--baseline", default=None, help="a checkout whose solver is timed alongside")
    ap.add_argument("--stop", default=None,
                    help='stop rule for the second table, JSON, e.g. \'{"rule": "cost_below", '
                         '"f_target": 0.15}\' (default: the paper rule)')
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    from torchrl_warmstart.mpc import CobylaSolver, NoStop, make_stop_rule
    from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective
    from torchrl_warmstart.mpc.stop import QualityBelow
    from torchrl_warmstart.problems.calibration import closed_loop_queries
    from torchrl_warmstart.problems.path_tracking.env import PathTrackingEnv
    from torchrl_warmstart.problems.path_tracking.tracks import get_track

    t_start = time.perf_counter()
    rng = np.random.default_rng(0)
    driver = CobylaSolver(PathTrackingObjective(), max_evals=100, stop=QualityBelow(0.1))
    ref_solver = CobylaSolver(PathTrackingObjective(), max_evals=args.ref_cap)
    problems = []  # (query, {start: guess}, ref_cost)
    for name in TRAIN:
        track = get_track(name)
        qs, prevs = closed_loop_queries(PathTrackingEnv(track, seed=0, v0=0.0), driver,
                                        args.states)
        for q, prev in zip(qs, prevs):
            ref = ref_solver.solve(q, prev)
            near = np.clip(ref.solution + rng.normal(0, 0.02, ref.solution.shape) * driver.u_scale,
                           -driver.u_scale, driver.u_scale)
            problems.append((q, {"zeros": np.zeros_like(prev), "previous": prev, "near": near},
                             ref.cost))
    print(f"{len(problems)} states on {', '.join(TRAIN)}; cap-{args.ref_cap} references in "
          f"{time.perf_counter() - t_start:.0f} s", flush=True)

    cfgs = configs(args.quick)
    stop = make_stop_rule(json.loads(args.stop)) if args.stop else QualityBelow(0.1)
    solvers = {n: CobylaSolver(PathTrackingObjective(),
                               max_evals=args.cap, stop=NoStop(), **kw) for n, kw in cfgs.items()}
    stoppers = {n: CobylaSolver(PathTrackingObjective(),
                                max_evals=args.cap, stop=stop, **kw) for n, kw in cfgs.items()
                if "rhobeg" not in kw and "backend" not in kw}  # formulations only
    if args.baseline:
        Old = load_baseline(Path(args.baseline))
        solvers["before: main 25x2 scipy_fortran"] = Old(max_evals=args.cap, early_stop=False)
    starts = ("zeros", "previous", "near")
    res = {n: {s: {"ms": [], "evals": [], "ratio": []} for s in starts} for n in solvers}
    res_stop = {n: {s: {"ms": [], "evals": [], "ratio": []} for s in starts} for n in stoppers}
    for tab, pool in ((res, solvers), (res_stop, stoppers)):  # warm-up: JIT of every kernel
        for sv in pool.values():
            sv.solve(problems[0][0], problems[0][1]["zeros"])
    for i, (q, guesses, ref_cost) in enumerate(problems):
        if i % 10 == 0:
            print(f"state {i}/{len(problems)} ({time.perf_counter() - t_start:.0f} s)", flush=True)
        for tab, pool in ((res, solvers), (res_stop, stoppers)):
            for n, sv in pool.items():
                for s in starts:
                    r = sv.solve(q, guesses[s])
                    d = tab[n][s]
                    d["ms"].append(r.solve_time * 1e3)
                    d["evals"].append(r.n_evals)
                    d["ratio"].append(r.cost / ref_cost if ref_cost > 0 else np.nan)

    def table(tab, title):
        print(f"\n== {title} ==")
        print(f"{'configuration':36s}" + "".join(f"{s + ' ms':>11s}{'evals':>7s}{'cost/ref':>9s}"
                                               for s in starts))
        for n, per in tab.items():
            line = f"{n:36s}"
            for s in starts:
                d = per[s]
                line += (f"{np.median(d['ms']):11.2f}{np.mean(d['evals']):7.1f}"
                         f"{np.nanmedian(d['ratio']):9.2f}")
            print(line)

    table(res, f"cap {args.cap}, no stop rule, {len(problems)} states: median ms, mean evals, "
               f"median cost / cap-{args.ref_cap} cost")
    table(res_stop, f"cap {args.cap}, stop rule {stop or 'paper QualityBelow(0.1)'}")
    paper = "paper 25x2 scipy_fortran"
    print("\nms per solve relative to the paper formulation (same loop; <1 is faster):")
    for n in res:
        print(f"{n:36s}" + "".join(
            f"{s:>10s} {np.median(res[n][s]['ms']) / np.median(res[paper][s]['ms']):5.2f}"
            for s in starts))
    if args.baseline:
        b = "before: main 25x2 scipy_fortran"
        rat = [np.median(res[paper][s]["ms"]) / np.median(res[b][s]["ms"]) for s in starts]
        print(f"\nbefore/after: this branch's blocking=None cap {args.cap} takes "
              + ", ".join(f"{s} {r:.2f}x" for s, r in zip(starts, rat)) + " the time of main's")
    print(f"({time.perf_counter() - t_start:.0f} s in all)")
    if args.json:
        summary = {t: {n: {s: {"median_ms": float(np.median(d["ms"])),
                               "mean_evals": float(np.mean(d["evals"])),
                               "median_cost_ratio": float(np.nanmedian(d["ratio"]))}
                           for s, d in per.items()} for n, per in tab.items()}
                   for t, tab in (("no_stop", res), ("stop", res_stop))}
        Path(args.json).write_text(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
