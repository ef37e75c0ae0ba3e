"""MPPI scaling with the number of samples K, on CPU and (when present) CUDA.

One ``MPPISolver.solve`` (``iterations`` MPPI iterations, H = 25, the navigation cost on
the ``straight_1`` map, a state 5 m before an obstacle) at K = 200 (the fast MPC), 2000
(the paper's expert) and 10 000 samples, on every device that exists here. Prints the
median milliseconds per solve, microseconds per sampled trajectory, the ratio to K = 200
on the same device and, with a GPU, the CPU / GPU ratio at each K. ``device="auto"`` in
``conf/solver/mppi.yaml`` / ``conf/expert/mppi.yaml`` picks CUDA when it exists.

Devices are timed one after the other in interleaved blocks (so a change of machine load
hits them alike); CUDA timings synchronize after every solve (``solve`` returns host
arrays). Threads default to 1.

Usage::

    python benchmarks/bench_mppi_scaling.py
    python benchmarks/bench_mppi_scaling.py --samples 200 2000 10000 --iterations 10 --json out.json
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import torch


def _solvers(samples, iterations, devices):
    from torchrl_warmstart.problems.navigation.model import navigation_mppi

    return {(d, k): navigation_mppi(horizon=25, num_samples=k, iterations=iterations, seed=0,
                               device=d)
            for d in devices for k in samples}


def _query():
    from torchrl_warmstart.problems.navigation.maps import get_map
    from torchrl_warmstart.problems.navigation.query import NavigationQuery

    sys.path.insert(0, __file__.rsplit("/", 1)[0])
    from bench_mppi import _scenes  # the same scene as the MPPI speed benchmark

    nav_map = get_map("straight_1")
    return NavigationQuery.from_map(nav_map, _scenes(nav_map)["obstacles_ahead"])


def _time(solver, query, guess, seconds: float, block: int) -> list[float]:
    out: list[float] = []
    t_end = time.perf_counter() + seconds
    while time.perf_counter() < t_end or len(out) < 3:
        for _ in range(block):
            t0 = time.perf_counter()
            solver.solve(query, guess)
            if solver.device.type == "cuda":
                torch.cuda.synchronize()
            out.append(time.perf_counter() - t0)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, nargs="+", default=[200, 2000, 10000])
    ap.add_argument("--iterations", type=int, default=1)
    ap.add_argument("--seconds", type=float, default=2.0,
                    help="timed seconds per (device, K) per round")
    ap.add_argument("--rounds", type=int, default=2, help="interleaved rounds")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--cpu-only", action="store_true")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() and not args.cpu_only else [])
    solvers = _solvers(args.samples, args.iterations, devices)
    query = _query()
    guess = np.zeros((25, 2))
    for s in solvers.values():  # warm-up (CUDA context, kernels, caches)
        for _ in range(3):
            s.solve(query, guess)
    times: dict = {key: [] for key in solvers}
    for _ in range(args.rounds):
        for key, s in solvers.items():
            times[key] += _time(s, query, guess, args.seconds / args.rounds, block=3)
    gpu = torch.cuda.get_device_name(0) if "cuda" in devices else None
    print(f"MPPISolver.solve, H = 25, {args.iterations} iteration(s), torch {torch.__version__}, "
          f"{args.threads} CPU thread(s){', GPU ' + gpu if gpu else ', no GPU'}")
    print(f"{'device':6} {'K':>6} {'ms/solve':>10} {'us/sample':>10} {'vs K=%d' % args.samples[0]:>9}"
          f"{'  CPU/GPU':>9}")
    report = {"torch": torch.__version__, "threads": args.threads, "iterations": args.iterations,
              "gpu": gpu, "results": []}
    for d in devices:
        base = float(np.median(times[(d, args.samples[0])]))
        for k in args.samples:
            med = float(np.median(times[(d, k)]))
            row = {"device": d, "K": k, "ms": med * 1e3,
                   "us_per_sample": med * 1e6 / (k * args.iterations), "vs_first": med / base,
                   "n": len(times[(d, k)])}
            extra = ""
            if d == "cuda":
                row["cpu_over_gpu"] = float(np.median(times[("cpu", k)])) / med
                extra = f"{row['cpu_over_gpu']:9.2f}"
            report["results"].append(row)
            print(f"{d:6} {k:6d} {row['ms']:10.3f} {row['us_per_sample']:10.3f} "
                  f"{row['vs_first']:9.2f}{extra}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(report, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
