"""COBYLA MPC speed: cost kernels, backends at equal evaluation counts, warm starts.

Everything is measured in one run on the same states (seeded), and printed as ratios:

1. one cost evaluation: numpy reference vs the numba kernel;
2. one cap-bound solve (early stop off, so every backend does exactly ``cap``
   evaluations) per backend, including scipy 1.17's pure-Python COBYLA, which runs in a
   subprocess with scipy 1.17.1 installed on the side (``.bench/``; installed on first use);
3. closed-loop solve time per step for the zeros and previous-solution warm starts.

Usage::

    python benchmarks/bench_cobyla.py                 # everything
    python benchmarks/bench_cobyla.py --no-scipy117   # skip the side install
    python benchmarks/bench_cobyla.py --json out.json
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SIDE_SCIPY = "1.17.1"
SIDE_DIR = REPO / ".bench" / f"scipy-{SIDE_SCIPY}"


def _track():
    from torchrl_warmstart.problems.path_tracking.tracks import get_track

    shared = REPO.parent / "shared" / "tracks" / "f1tenth"
    return get_track("Zandvoort", shared if shared.is_dir() else None)


def _states(track, n: int, seed: int = 0):
    """Perturbed poses spread along the lap (the solver has work to do at every one)."""
    rng = np.random.default_rng(seed)
    out = []
    for s in np.linspace(0, track.length, n, endpoint=False):
        pose = track.pose_at(s)
        out.append(np.r_[pose[:2] + rng.normal(0, 0.15, 2), pose[2] + rng.normal(0, 0.05),
                         rng.uniform(6.0, 10.0)])
    return out


def bench_solves(backend: str, caps, n_states: int, reps: int) -> dict:
    """Median ms per cap-bound solve, per cap."""
    from torchrl_warmstart.mpc import CobylaSolver
    from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective
    from torchrl_warmstart.mpc.stop import QualityBelow
    from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery

    track = _track()
    states = _states(track, n_states)
    out = {}
    for cap in caps:
        solver = CobylaSolver(PathTrackingObjective(), max_evals=cap, backend=backend)
        guess = np.zeros((25, 2))
        solver.solve(PathTrackingQuery(track, states[0], np.zeros(2)), guess)  # warm-up / JIT
        times, evals = [], []
        for _ in range(reps):
            for st in states:
                r = solver.solve(PathTrackingQuery(track, st, np.zeros(2)), guess)
                times.append(r.solve_time)
                evals.append(r.n_evals)
        out[str(cap)] = {"median_ms": float(np.median(times) * 1e3),
                         "mean_ms": float(np.mean(times) * 1e3), "evals": float(np.mean(evals)),
                         "n": len(times)}
    return out


def bench_cost_eval(n: int = 3000) -> dict:
    from torchrl_warmstart.problems.path_tracking.cost import (PathTrackingCost,
                                                               path_tracking_cost_reference)

    track = _track()
    cost = PathTrackingCost(track)
    st = _states(track, 1)[0]
    q = cost.query(st, np.zeros(2))
    u = np.zeros((25, 2))
    z = np.zeros(50)
    kernel, args = q.kernel_args()
    kernel(z, *args)
    t0 = time.perf_counter()
    for _ in range(n):
        kernel(z, *args)
    t_nb = (time.perf_counter() - t0) / n
    m = max(n // 100, 10)
    t0 = time.perf_counter()
    for _ in range(m):
        path_tracking_cost_reference(u, st, np.zeros(2), track)
    t_np_global = (time.perf_counter() - t0) / m
    # numpy with a local waypoint window (what a careful numpy implementation would do)
    t_np_local = _numpy_local_cost_time(track, st, m * 10)
    return {"numba_us": t_nb * 1e6, "numpy_local_window_us": t_np_local * 1e6,
            "numpy_global_projection_us": t_np_global * 1e6}


def _numpy_local_cost_time(track, state, n):
    """A vectorized-per-step numpy cost with a local waypoint window (no numba)."""
    from torchrl_warmstart.problems.vehicle.dynamics import bicycle_rollout_np

    xy, d, il2 = track.xy, track.seg_d, track.seg_inv_len2
    seg0 = track.frame(state).segment
    idx = (seg0 + np.arange(-2, 40)) % track.num_points
    A, D, IL = xy[idx], d[idx], il2[idx]
    u = np.zeros((25, 2))

    def cost():
        traj = bicycle_rollout_np(state, u)
        p = traj[:, None, :2] - A[None]
        t = np.clip((p * D[None]).sum(-1) * IL[None], 0, 1)
        q = p - t[..., None] * D[None]
        dist = np.sqrt((q**2).sum(-1))
        j = dist.argmin(1)
        xte = dist[np.arange(25), j]
        return float((10 * xte**2).sum() + ((traj[:, 3] - 10) ** 2).sum())

    cost()
    t0 = time.perf_counter()
    for _ in range(n):
        cost()
    return (time.perf_counter() - t0) / n


def bench_warmstarts(cap: int, steps: int) -> dict:
    import torch
    from torchrl.envs import TransformedEnv

    from torchrl_warmstart.envs import MPCTransform
    from torchrl_warmstart.problems.path_tracking.env import PathTrackingEnv
    from torchrl_warmstart.mpc import CobylaSolver, PreviousSolutionWarmStart, ZerosWarmStart
    from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective
    from torchrl_warmstart.mpc.stop import QualityBelow

    track = _track()
    out = {}
    for name, pol in (("zeros", ZerosWarmStart(25)), ("previous", PreviousSolutionWarmStart())):
        env = TransformedEnv(PathTrackingEnv(track, seed=0, v0=10.0),
                             MPCTransform(CobylaSolver(PathTrackingObjective(), max_evals=cap,
                                                       stop=QualityBelow(0.1)), tracking_key="xte"))
        with torch.no_grad():
            r = env.rollout(steps, pol, break_when_any_done=True)
        out[name] = {"ms_per_step": float(r["next", "mpc", "solve_time"].mean() * 1e3),
                     "evals": float(r["next", "mpc", "n_evals"].float().mean()),
                     "early_stop_rate": float(r["next", "mpc", "early_stop"].float().mean()),
                     "steps": int(r.shape[0])}
    return out


def _side_scipy(caps, n_states, reps) -> dict | None:
    if not (SIDE_DIR / "scipy").is_dir():
        print(f"installing scipy {SIDE_SCIPY} into {SIDE_DIR} (once) ...", flush=True)
        rc = subprocess.call([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                              "--target", str(SIDE_DIR), f"scipy=={SIDE_SCIPY}"])
        if rc != 0:
            print(f"could not install scipy {SIDE_SCIPY}; skipping that comparison")
            return None
    env = dict(os.environ, PYTHONPATH=str(SIDE_DIR) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = [sys.executable, __file__, "--worker", "scipy", "--caps", *map(str, caps),
           "--states", str(n_states), "--reps", str(reps)]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if res.returncode != 0:
        print(res.stderr[-2000:])
        return None
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--caps", type=int, nargs="+", default=[100, 200])
    ap.add_argument("--states", type=int, default=40)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--steps", type=int, default=600, help="closed-loop steps per warm start")
    ap.add_argument("--no-scipy117", action="store_true")
    ap.add_argument("--json", default=None)
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        import scipy

        res = bench_solves(args.worker, args.caps, args.states, args.reps)
        print(json.dumps({"scipy": scipy.__version__, "solves": res}))
        return 0

    import scipy

    from torchrl_warmstart.mpc import available_backends

    report: dict = {"scipy": scipy.__version__, "backends": {}}
    ce = bench_cost_eval()
    report["cost_eval"] = ce
    print("\n== one cost evaluation (H = 25, Zandvoort) ==")
    print(f"numba kernel                 {ce['numba_us']:8.2f} us")
    print(f"numpy, local window          {ce['numpy_local_window_us']:8.2f} us   "
          f"({ce['numpy_local_window_us'] / ce['numba_us']:.1f}x the numba time)")
    print(f"numpy, global projection     {ce['numpy_global_projection_us']:8.2f} us   "
          f"({ce['numpy_global_projection_us'] / ce['numba_us']:.0f}x)")

    for be in available_backends():
        report["backends"][f"{be} (scipy {scipy.__version__})" if be.startswith("scipy") else be] = \
            bench_solves(be, args.caps, args.states, args.reps)
    if not args.no_scipy117:
        side = _side_scipy(args.caps, args.states, args.reps)
        if side:
            report["backends"][f"scipy (scipy {side['scipy']}, PRIMA Python)"] = side["solves"]
    print(f"\n== one cap-bound solve (early stop off), median of {args.states * args.reps} "
          "states ==")
    ref_name = next((k for k in report["backends"] if "PRIMA" in k), None)
    default = next(k for k in report["backends"] if k.startswith("scipy_fortran")) \
        if any(k.startswith("scipy_fortran") for k in report["backends"]) else None
    header = f"{'backend':40s}" + "".join(f"{'cap ' + str(c):>12s}" for c in args.caps)
    if ref_name:
        header += "".join(f"{'vs 1.17 @' + str(c):>14s}" for c in args.caps)
    print(header)
    for name, res in report["backends"].items():
        line = f"{name:40s}" + "".join(f"{res[str(c)]['median_ms']:9.2f} ms" for c in args.caps)
        if ref_name:
            line += "".join(
                f"{report['backends'][ref_name][str(c)]['median_ms'] / res[str(c)]['median_ms']:13.1f}x"
                for c in args.caps)
        print(line)

    ws = bench_warmstarts(args.caps[0], args.steps)
    report["warmstarts"] = ws
    print(f"\n== closed loop, cap {args.caps[0]}, early stop on, {args.steps} steps on Zandvoort ==")
    for name, r in ws.items():
        print(f"{name:10s} {r['ms_per_step']:7.2f} ms/step  {r['evals']:6.1f} evals/step  "
              f"early stop {100 * r['early_stop_rate']:5.1f}%")
    print(f"previous / zeros solve time: {ws['previous']['ms_per_step'] / ws['zeros']['ms_per_step']:.2f}")

    if default:
        med = report["backends"][default][str(args.caps[0])]["median_ms"]
        print(f"\ntarget 1: default backend cap-{args.caps[0]} median {med:.2f} ms <= 10 ms: "
              f"{'PASS' if med <= 10 else 'FAIL'}")
        if ref_name:
            ratio = report["backends"][ref_name][str(args.caps[0])]["median_ms"] / med
            print(f"target 2: >= 5x faster than scipy 1.17 at equal evaluations: {ratio:.1f}x "
                  f"{'PASS' if ratio >= 5 else 'FAIL'}")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
