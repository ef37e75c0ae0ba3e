"""MPPI fixed cost per solve, this checkout vs a baseline revision, measured side by side.

The baseline revision is checked out into a temporary git worktree; one measuring
process per checkout (``--worker``, started once, each importing its own
``torchrl_warmstart``) runs the same calls in rounds that alternate between the two, so
that a change of machine load hits both alike:

- ``solve`` from a fixed guess at each K of the ladder (navigation defaults of
  :func:`~torchrl_warmstart.problems.navigation.model.navigation_mppi`: H = 25, one
  iteration, seed 0);
- ``evaluate_plans`` of K plans (one batched rollout and cost, with the local-map crop).

The **fixed cost** is the intercept ``a`` of the least-squares line ``t(K) = a + b K``
through the medians of ``solve(K)`` over the ladder (what a solve costs at K -> 0: the
per-solve Python, allocation and op dispatch; ``b`` is the cost per sample). Also
printed: ``solve - evaluate_plans`` at K = 200 (the definition of
``bench_controller.py``: what a solve adds to one batched evaluation of its K plans).

States: the map's first spawn from rest (v = 0: the speed clamp binds for the samples
with negative throttle) and the same pose at 8 m/s. Threads: 1. The clock is the
thread's CPU time by default (on a shared, oversubscribed machine the wall time of a
1 ms call is mostly waiting for a core); ``--clock wall`` for wall time. Prints the
medians, the fits and ``os.getloadavg()`` before and after; ``--json`` writes them.

Usage::

    python benchmarks/bench_mppi_fixed.py                    # vs main
    python benchmarks/bench_mppi_fixed.py --baseline 05875f2 --rounds 6 --reps 30 --json out.json
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LADDER = (1, 10, 25, 50, 100, 200)
#: the clock of the timings: the thread's CPU time (not charged with the time the thread
#: waits for a core on a loaded machine) or wall time
CLOCKS = {"cpu": time.thread_time, "wall": time.perf_counter}


# ---------------------------------------------------------------------- worker
def _worker(args) -> int:
    """Builds the solvers of this checkout, then measures one round per line on stdin."""
    import torch

    torch.set_num_threads(1)
    from torchrl_warmstart.problems.navigation.maps import get_map
    from torchrl_warmstart.problems.navigation.model import navigation_mppi
    from torchrl_warmstart.problems.navigation.query import NavigationQuery

    clock = CLOCKS[args.clock]
    nav_map = get_map(args.map)
    spawn = nav_map.spawn_states(v0=0.0)[0]
    queries = {"from_rest": NavigationQuery.from_map(nav_map, spawn),
               "at_8_m_s": NavigationQuery.from_map(nav_map, np.r_[spawn[:3], 8.0])}
    rng = np.random.default_rng(0)
    guess = np.clip(rng.normal(0.0, [0.1, 0.5], (25, 2)), [-0.6, -5.0], [0.6, 5.0])
    solvers = {k: navigation_mppi(num_samples=k, seed=0) for k in args.ladder}
    plans = {k: np.zeros((k, 25, 2)) for k in args.ladder}
    for q in queries.values():  # warm up (numba caches, buffers)
        for k, s in solvers.items():
            for _ in range(3):
                s.solve(q, guess)
                s.evaluate_plans(q, plans[k])
    print("ready", flush=True)
    for line in sys.stdin:
        if line.strip() != "round":
            break
        out = {}
        for name, q in queries.items():
            for k, s in solvers.items():
                ts, te = [], []
                for _ in range(args.reps):
                    t0 = clock()
                    s.solve(q, guess)
                    ts.append(clock() - t0)
                for _ in range(max(1, args.reps // 2)):
                    t0 = clock()
                    s.evaluate_plans(q, plans[k])
                    te.append(clock() - t0)
                out[f"{name}/{k}"] = {"solve": ts, "eval": te}
        print(json.dumps(out), flush=True)
    return 0


# ---------------------------------------------------------------------- driver
def _start(root: Path, args) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(root), OMP_NUM_THREADS="1")
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--map", args.map,
           "--reps", str(args.reps), "--clock", args.clock,
           "--ladder", *[str(k) for k in args.ladder]]
    proc = subprocess.Popen(cmd, cwd=root, env=env, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    if proc.stdout.readline().strip() != "ready":
        raise RuntimeError(f"the worker in {root} did not start (rc {proc.wait()})")
    return proc


def _round(proc: subprocess.Popen) -> dict:
    proc.stdin.write("round\n")
    proc.stdin.flush()
    return json.loads(proc.stdout.readline())


def _summary(times: dict, ladder) -> dict:
    """Medians (ms) per state and K, and the line ``a + b K`` through the solve medians."""
    out = {}
    for name in ("from_rest", "at_8_m_s"):
        rows = [{"K": k, "solve_ms": 1e3 * float(np.median(times[f"{name}/{k}"]["solve"])),
                 "eval_ms": 1e3 * float(np.median(times[f"{name}/{k}"]["eval"]))}
                for k in ladder]
        b, a = np.polyfit([r["K"] for r in rows], [r["solve_ms"] for r in rows], 1)
        last = rows[-1]
        out[name] = {"ladder": rows, "fixed_ms": float(a), "per_sample_us": float(1e3 * b),
                     f"solve_minus_eval_ms_K{last['K']}": last["solve_ms"] - last["eval_ms"]}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", default="main", help="git revision of the old path")
    ap.add_argument("--map", default="curved_2")
    ap.add_argument("--reps", type=int, default=20, help="solves per K and round")
    ap.add_argument("--rounds", type=int, default=4, help="alternating old/new rounds")
    ap.add_argument("--ladder", type=int, nargs="+", default=list(LADDER))
    ap.add_argument("--clock", choices=sorted(CLOCKS), default="cpu")
    ap.add_argument("--json", default=None)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return _worker(args)
    load0 = os.getloadavg()
    times: dict[str, dict] = {"old": {}, "new": {}}
    with tempfile.TemporaryDirectory(prefix="bench_mppi_fixed_") as tmp:
        wt = Path(tmp) / "old"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(wt),
                        args.baseline], check=True, capture_output=True)
        procs = {}
        try:
            procs = {"old": _start(wt, args), "new": _start(ROOT, args)}
            for i in range(args.rounds):
                for tag in ("old", "new") if i % 2 == 0 else ("new", "old"):
                    for key, v in _round(procs[tag]).items():
                        acc = times[tag].setdefault(key, {"solve": [], "eval": []})
                        acc["solve"] += v["solve"]
                        acc["eval"] += v["eval"]
                print(f"round {i + 1}/{args.rounds} done", file=sys.stderr)
        finally:
            for p in procs.values():
                p.stdin.close()
                p.wait()
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(wt)],
                           capture_output=True)
    report = {"baseline": args.baseline, "map": args.map, "clock": args.clock,
              "load_before": load0, "old": _summary(times["old"], args.ladder),
              "new": _summary(times["new"], args.ladder), "load_after": os.getloadavg()}
    for name in ("from_rest", "at_8_m_s"):
        o, n = report["old"][name], report["new"][name]
        print(f"\n== {name} ({args.map}): {args.baseline} (old) vs this checkout (new), "
              f"{args.clock} time ==")
        print("   K   solve old   solve new   ratio   eval old   eval new   (ms)")
        for ro, rn in zip(o["ladder"], n["ladder"]):
            print(f"{ro['K']:4d}  {ro['solve_ms']:9.3f}  {rn['solve_ms']:10.3f}  "
                  f"{rn['solve_ms'] / ro['solve_ms']:6.3f}  {ro['eval_ms']:9.3f}  "
                  f"{rn['eval_ms']:9.3f}")
        for tag, f in (("old", o), ("new", n)):
            extra = [k for k in f if k.startswith("solve_minus_eval")][0]
            print(f"{tag}: t(K) = a + b K with a = {f['fixed_ms']:.3f} ms (fixed cost), "
                  f"b = {f['per_sample_us']:.2f} us/sample; {extra} {f[extra]:.3f} ms")
    print(f"\nload average before {load0}, after {report['load_after']}")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
