"""Solve time (thread CPU time) of the frontier's headline configs side by side in one process.

Previous at K = 200 (plain), learned + split at K = 100 and 50, plain at K = 100, on the
spawn of three test maps at 8 m/s, interleaved, medians of 40 solves per map. The
guesses are fixed (the previous-start row gets its own shifted plan), so this measures
the solver's time per step, not the policy's inference.

Usage::

    python benchmarks/bench_mppi_time_at_k.py
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np
import torch


torch.set_num_threads(1)
from torchrl_warmstart.problems.navigation.model import navigation_mppi
from torchrl_warmstart.problems.navigation.maps import get_map
from torchrl_warmstart.problems.navigation.query import NavigationQuery
print("load", os.getloadavg())
res = {}
for name in ["straight_100","curved_103","curved_105"]:
    m = get_map(name); s = m.spawn_states(v0=8.0)[0]; q = NavigationQuery.from_map(m, s)
    cfgs = {"previous K=200 plain": navigation_mppi(num_samples=200, seed=0),
            "learned+split K=100": navigation_mppi(num_samples=100, seed=0, fallback="split"),
            "learned+split K=50": navigation_mppi(num_samples=50, seed=0, fallback="split"),
            "plain K=100": navigation_mppi(num_samples=100, seed=0)}
    rng = np.random.default_rng(0)
    guess = np.clip(rng.normal(0, [0.1, 0.5], (25, 2)), -0.6, 0.6)
    prev = {k: s_.solve(q, np.zeros((25, 2))).solution for k, s_ in cfgs.items()}
    t = {k: [] for k in cfgs}
    for _ in range(40):
        for k, sv in cfgs.items():
            g = np.concatenate([prev[k][1:], prev[k][-1:]]) if "previous" in k else guess
            sv._previous = torch.as_tensor(prev[k], dtype=torch.float32) if sv.fallback else None
            t0 = time.thread_time(); sv.solve(q, g); t[k].append(time.thread_time() - t0)
    for k in cfgs: res.setdefault(k, []).append(np.median(t[k]) * 1e3)
for k, v in res.items(): print(f"{k:24s} " + " ".join(f"{x:.3f}" for x in v) + f"  mean {np.mean(v):.3f} ms")
b = np.mean(res["previous K=200 plain"])
for k in res: print(k, "ratio previous@200 / this", round(b / np.mean(res[k]), 3))
print("load", os.getloadavg())
