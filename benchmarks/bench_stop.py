"""Stop rules in closed loop on the TRAINING tracks: what picks ``conf/solver/stop``'s default.

Full laps from rest (plant noise on, seed 0), cap 100, for each rule of
``conf/solver/stop/*.yaml`` and each classical warm start (previous solution, zeros);
optionally with move blocking. Prints, per configuration: laps completed (or the share of
the lap driven), mean |xte| of the car, mean evaluations and ms per step, and how often
the rule fired. Everything runs in one process, interleaved track by track: compare
ratios, not absolute times.

Usage::

    python benchmarks/bench_stop.py
    python benchmarks/bench_stop.py --rules paper cost --blocking 5 --tracks Zandvoort
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
STOP_DIR = REPO / "conf" / "solver" / "stop"


def run_lap(track, solver, start: str, seed: int = 0) -> dict:
    """One closed-loop lap with the ``start`` warm start (``previous`` | ``zeros``)."""
    import torch

    from torchrl_warmstart.mpc.warmstart import shift_plan
    from torchrl_warmstart.problems.path_tracking.env import PathTrackingEnv

    env = PathTrackingEnv(track, seed=seed, v0=0.0)
    td = env.reset()
    guess = np.zeros((solver.horizon, solver.control_dim))
    xte, evals, ms, stops = [], [], [], 0
    while True:
        res = solver.solve(env.mpc_query(), guess)
        if start == "previous":
            guess = shift_plan(res.solution)
        evals.append(res.n_evals)
        ms.append(res.solve_time * 1e3)
        stops += res.early_stop
        td.set("action", torch.as_tensor(res.solution[0], dtype=torch.float32))
        td = env.step(td)["next"]
        xte.append(abs(float(td["xte"])))
        if bool(td["done"]):
            break
    return {"lap": bool(td["lap_completed"]), "progress": float(td["progress"]),
            "xte": float(np.mean(xte)), "evals": float(np.mean(evals)), "ms": float(np.mean(ms)),
            "stop_rate": stops / len(evals), "steps": len(evals)}


def main(argv=None) -> int:
    from torchrl_warmstart.mpc import CobylaSolver, make_stop_rule
    from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective
    from torchrl_warmstart.problems.path_tracking.tracks import get_track

    ap = argparse.ArgumentParser()
    ap.add_argument("--tracks", nargs="+", default=["Zandvoort", "Sochi", "Hockenheim"])
    ap.add_argument("--rules", nargs="+", default=["paper", "quality", "cost", "quality_and_cost"])
    ap.add_argument("--starts", nargs="+", default=["previous", "zeros"])
    ap.add_argument("--blocking", type=int, nargs="+", default=[0], help="0: no blocking")
    ap.add_argument("--cap", type=int, default=100)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rules = {r: make_stop_rule(yaml.safe_load((STOP_DIR / f"{r}.yaml").read_text()))
             for r in args.rules}
    rows = {}
    for name in args.tracks:
        track = get_track(name)
        for k in args.blocking:
            for r, rule in rules.items():
                solver = CobylaSolver(PathTrackingObjective(),
                                      max_evals=args.cap, stop=rule, blocking=k or None)
                for s in args.starts:
                    d = rows.setdefault((k, r, s), {})[name] = run_lap(track, solver, s)
                    print(f"  {name} k={k} {r} {s}: {d}", flush=True)
        print(f"{name} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    print(f"\n== closed loop, cap {args.cap}, laps from rest, seed 0: lap (or share driven) | "
          "mean |xte| m | evals/step | ms/step | rule fired ==")
    print(f"{'blocking rule start':32s}" + "".join(f"{t:>38s}" for t in args.tracks)
          + f"{'mean evals':>12s}{'mean ms':>9s}")
    for (k, r, s), per in rows.items():
        line = f"{('k=' + str(k)) if k else '25x2':6s} {r:9s} {s:15s}"
        for t in args.tracks:
            d = per[t]
            lap = "lap " if d["lap"] else f"{100 * d['progress']:3.0f}%"
            line += (f"  {lap:>4s} {d['xte']:6.3f} {d['evals']:6.1f} {d['ms']:6.2f} "
                     f"{100 * d['stop_rate']:4.0f}%")
        line += (f"{np.mean([d['evals'] for d in per.values()]):12.1f}"
                 f"{np.mean([d['ms'] for d in per.values()]):9.2f}")
        print(line)
    print(f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
