"""``python -m torchrl_warmstart.calibrate``: stop-rule thresholds from the expert's plans.

The expert (the configured problem's ``make_expert()``: the expert group's cap and trust
radius, zeros start, no stop rule) solves at states visited in closed loop on the TRAINING tracks by the
fast MPC (cap 100, the paper's stop rule, previous-solution start); the quantiles of the
expert's ``(cost, quality)`` give the thresholds of ``conf/solver/stop/*.yaml``
(:func:`torchrl_warmstart.problems.path_tracking.calibration.calibrate_stop`). The solvers are
built from
``conf/env/<env>.yaml`` and ``conf/solver/<solver>.yaml`` through the problem, so the
calibration follows the configured cost (weights, speed profile, move blocking).

Examples::

    python -m torchrl_warmstart.calibrate --out calibration.json
    python -m torchrl_warmstart.calibrate --tracks Zandvoort Sochi --states 50
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Sequence

import numpy as np

from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.problems.path_tracking.calibration import (TRAIN_TRACKS, calibrate_stop,
                                                                  closed_loop_queries,
                                                                  expert_plan_stats)

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point (prints the per-track statistics and the thresholds)."""
    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.problems import make_problem

    ap = argparse.ArgumentParser(
        prog="python -m torchrl_warmstart.calibrate",
        description="Stop-rule thresholds from the expert's plans: the expert solves at "
                    "states the fast MPC visits on the training tracks; the quantiles of its "
                    "plans' cost and quality give conf/solver/stop/*.yaml's targets.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
               "  python -m torchrl_warmstart.calibrate --out calibration.json\n"
               "  python -m torchrl_warmstart.calibrate --tracks Zandvoort Sochi --states 50\n"
               "\nconfig groups it reads: --env (conf/env), --solver (conf/solver), "
               "--expert (conf/expert)")
    ap.add_argument("--env", default="f1tenth", help="conf/env option")
    ap.add_argument("--solver", default="cobyla", help="conf/solver option")
    ap.add_argument("--expert", default="cobyla", help="conf/expert option")
    ap.add_argument("--tracks", nargs="+", default=list(TRAIN_TRACKS),
                    help="training tracks to sample states on (default: %(default)s)")
    ap.add_argument("--states", type=int, default=100, help="states per track")
    ap.add_argument("--expert-cap", type=int, default=None,
                    help="the expert's evaluation cap (default: the expert group's)")
    ap.add_argument("--quality-quantile", type=float, default=0.5,
                    help="quantile of the expert's plan quality that becomes the quality target")
    ap.add_argument("--cost-quantile", type=float, default=0.5,
                    help="quantile of the expert's plan cost that becomes f_target")
    ap.add_argument("--seed", type=int, default=0, help="seed of the sampled states")
    ap.add_argument("--out", default=None, help="write the calibration (JSON) here")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    expert_cfg = load_group("expert", args.expert)
    if args.expert_cap is not None:
        expert_cfg.max_evals = int(args.expert_cap)
    problem = make_problem(load_group("env", args.env), load_group("solver", args.solver),
                           expert_cfg)
    driver = problem.make_solver(budget=100, stop={"rule": "quality_below", "threshold": 0.1})
    expert = problem.make_expert()
    rows = []
    for track in problem.load_scenes(args.tracks):
        queries, _ = closed_loop_queries(track, driver, args.states, seed=args.seed)
        st = expert_plan_stats(queries, expert)
        rows.append(st)
        print(f"{track.name:12s} {len(queries):4d} states  expert quality median "
              f"{np.median(st[:, 1]):.3f}  cost median {np.median(st[:, 0]):.3f}", flush=True)
    stats = np.concatenate(rows)
    cal = calibrate_stop(stats, args.quality_quantile, args.cost_quantile)
    cal.update(tracks=list(args.tracks), states_per_track=args.states, env=args.env,
               solver=problem.solver_cfg, expert=problem.expert_cfg, seed=args.seed)
    print("cost quantiles:", {q: round(float(np.quantile(stats[:, 0], q)), 4)
                              for q in (0.25, 0.5, 0.75, 0.9)})
    print("quality quantiles:", {q: round(float(np.quantile(stats[:, 1], q)), 4)
                                 for q in (0.25, 0.5, 0.75, 0.9)})
    print(json.dumps(cal, indent=2, default=str))
    print(f"({time.perf_counter() - t0:.0f} s)")
    if args.out:
        atomic_write(args.out, lambda p: p.write_text(json.dumps(cal, indent=2, default=str)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
