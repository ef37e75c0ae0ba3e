"""Safety variants of the learned MPPI start, closed loop on the TRAIN maps (choices only).

Every variant is a solver config run for every start (zeros, previous, learned), the
same config for all of them: ``plain`` (no fallback), ``split`` (half the samples around
the guess, half around the shifted previous plan, one weighted update), ``fallback`` (the shifted previous
plan scored in the samples' rollout, returned when the plan from the guess costs more),
``fallback_q0`` (the same, but the plan from the guess is kept while its quality is 0:
no margin touched) and ``portfolio`` (the existing ``[guess, previous]`` portfolio: the
candidates scored in a separate small rollout before the solve). Per (variant, start,
K): goals, hit-free episodes, hit steps, steps, steering std, ms/step, fallback share.

Usage::

    python benchmarks/bench_mppi_safety.py --ks 200 50 --seeds 0 --json out.json
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import torch

VARIANTS = {"plain": {}, "split": {"fallback": "split"}, "fallback": {"fallback": "previous"},
            "fallback_q0": {"fallback": "previous", "fallback_guard": 0.0},
            "portfolio": {"portfolio": ["guess", "previous"]}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--maps", nargs="*", default=None, help="default: env.train_maps")
    ap.add_argument("--ks", nargs="*", type=int, default=[200])
    ap.add_argument("--seeds", nargs="*", type=int, default=[0])
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS))
    ap.add_argument("--methods", nargs="*", default=["zeros", "previous", "learned"])
    ap.add_argument("--checkpoint", default="pretrained:nav_mppi")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.config.warmstarts import make_warmstart
    from torchrl_warmstart.learning.checkpoint import load_policy
    from torchrl_warmstart.learning.fast_policy import NumpyWarmStart
    from torchrl_warmstart.mppi_frontier import format_ladder, navigation_ladder
    from torchrl_warmstart.problems import make_problem

    problem = make_problem(load_group("env", "nav"), load_group("solver", "mppi"))
    maps = args.maps or problem.scene_names("train")
    learned = NumpyWarmStart(load_policy(args.checkpoint)) if "learned" in args.methods else None
    policies = {m: make_warmstart(m, 25, policy=learned) for m in args.methods}
    out = {"maps": maps, "seeds": args.seeds, "ks": args.ks, "load_before": os.getloadavg(),
           "variants": {}}
    for name in args.variants:
        t0 = time.time()
        episodes, table = navigation_ladder(problem, maps, policies, args.ks, args.seeds,
                                            device="cpu", **VARIANTS[name])
        out["variants"][name] = {"table": table, "episodes": episodes}
        print(f"\n== {name} ({time.time() - t0:.0f} s, load {os.getloadavg()[0]:.1f}) ==")
        print(format_ladder(table), flush=True)
        if args.json:
            with open(args.json, "w", encoding="utf-8") as f:
                json.dump(out, f, indent=1, default=str)
    return 0


if __name__ == "__main__":
    sys.exit(main())
