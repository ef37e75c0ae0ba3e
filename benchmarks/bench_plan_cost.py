"""Navigation plan cost speed (issue 19): the batched ``NavigationMPPIModel.assess_batch``
against the per-row loop of ``MPPIPlanCost`` (``solver.prepare`` + local crop per query),
forward + backward on the same batch.

The batch: ``--batch`` encoded queries on the four training maps (interleaved), half
beside an obstacle, a quarter along the road, a quarter at a spawn, random headings and
speeds, random (partly out-of-bound) plans; the solver is the training config's
(``conf/solver/mppi.yaml``, float32, CPU). Before timing, the script checks that both
paths give the same cost and gradient (it exits with status 1 if they do not).

Timing: median milliseconds of one ``cost.sum().backward()`` from the plans, in
interleaved rounds (per-row, batched, per-row, ...) so that a change of machine load hits
both alike; prints both medians and their ratio, with the load average.

Usage::

    python benchmarks/bench_plan_cost.py
    python benchmarks/bench_plan_cost.py --batch 256 --rounds 7 --json /tmp/plan_cost.json
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
import torch
from tensordict import TensorDict

from torchrl_warmstart.config import load_group
from torchrl_warmstart.mpc.plan_cost import MPPIPlanCost
from torchrl_warmstart.problems import make_problem
from torchrl_warmstart.problems.navigation.query import NavigationQuery

__all__ = ["main", "navigation_batch"]


def navigation_batch(problem, scenes, n: int, seed: int = 0) -> TensorDict:
    """``n`` encoded queries on ``scenes`` (see the module docstring)."""
    rng = np.random.default_rng(seed)
    rows = []
    for j in range(n):
        m = scenes[int(rng.integers(len(scenes)))]
        cl = m.centerline
        if j % 4 == 3:
            state = m.spawn_states(rng.uniform(0, 10))[0]
        else:
            if j % 2 == 0 and m.obstacles:
                xy = m.obstacles[int(rng.integers(len(m.obstacles)))].mean(0) + rng.normal(0, 2.5, 2)
            else:
                k = int(rng.integers(len(cl) - 1))
                xy = cl[k] + rng.random() * (cl[k + 1] - cl[k]) + rng.normal(0, 1.5, 2)
            k = int(np.argmin(((cl[:-1] - xy) ** 2).sum(-1)))
            d = cl[k + 1] - cl[k]
            state = np.r_[xy, np.arctan2(d[1], d[0]) + rng.normal(0, 0.3), rng.uniform(0, 10)]
        q = NavigationQuery.from_map(m, state, rng.uniform(-1, 1, 2) * [0.6, 5.0])
        rows.append(problem.encode_query(q, scenes))
    return TensorDict({k: torch.stack([r[k] for r in rows]) for k in rows[0]}, [n])


def _run(fn: MPPIPlanCost, td: TensorDict, plans: torch.Tensor):
    x = plans.clone().requires_grad_(True)
    t0 = time.perf_counter()
    cost, _ = fn(td, x)
    cost.sum().backward()
    return time.perf_counter() - t0, cost.detach(), x.grad


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds (per-row, batched)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", default=None, help="write the numbers here")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    problem = make_problem(load_group("env", "nav"), load_group("solver", "mppi"),
                           load_group("expert", "mppi"))
    names = problem.scene_names("train")
    scenes = problem.load_scenes(names)
    td = navigation_batch(problem, scenes, a.batch)
    solver = problem.make_solver(portfolio=None, portfolio_guard=None)
    rng = np.random.default_rng(1)
    plans = torch.tensor(rng.uniform(-1.2, 1.2, (a.batch, solver.horizon, 2)) * solver.u_scale,
                         dtype=solver.dtype)
    decode = lambda r: problem.decode_query(r, scenes)  # noqa: E731
    loop = MPPIPlanCost(solver, decode, batched=False)
    batched = MPPIPlanCost(solver, decode, batched=True)
    _, c0, g0 = _run(loop, td, plans)
    _, c1, g1 = _run(batched, td, plans)  # also warms the full-map cache
    cost_err = float(((c1 - c0).abs() / c0.abs().clamp_min(1e-6)).max())
    grad_err = float((g1 - g0).abs().max() / g0.abs().max().clamp_min(1e-12))
    print(f"parity (float32): max rel. cost error {cost_err:.2e}, max grad error / max |grad| "
          f"{grad_err:.2e}")
    if cost_err > 1e-4 or grad_err > 1e-4:
        print("the batched plan cost differs from the per-row one", file=sys.stderr)
        sys.exit(1)
    times = {"per_row": [], "batched": []}
    load0 = os.getloadavg()
    for _ in range(a.rounds):
        times["per_row"].append(_run(loop, td, plans)[0])
        times["batched"].append(_run(batched, td, plans)[0])
    load1 = os.getloadavg()
    med = {k: 1e3 * float(np.median(v)) for k, v in times.items()}
    ratio = med["per_row"] / med["batched"]
    print(f"{a.batch} states, forward + backward, median of {a.rounds} interleaved rounds, "
          f"{a.threads} thread(s):")
    print(f"  per-row loop (prepare + local crop per query): {med['per_row']:8.1f} ms")
    print(f"  batched (assess_batch, full map per group):    {med['batched']:8.1f} ms")
    print(f"  speed-up: {ratio:.1f}x   (load average before {load0[0]:.2f}, after {load1[0]:.2f})")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"batch": a.batch, "rounds": a.rounds, "threads": a.threads,
                       "median_ms": med, "ratio": ratio, "cost_rel_err": cost_err,
                       "grad_rel_err": grad_err, "loadavg": [load0[0], load1[0]],
                       "times_s": times}, f, indent=2)


if __name__ == "__main__":
    main()
