"""Stop rules in closed loop on the TRAINING tracks, every start under the same rule (issue 19).

Full laps from rest (plant noise on, seeded) of each (rule, start, track), cap 100, with
the solver, plant and cost of the configured problem (``conf/env/f1tenth.yaml``,
``conf/solver/cobyla.yaml``: speed profile, k = 5 blocking; the rule replaced), the same
loop as ``python -m torchrl_warmstart.evaluate`` without the TorchRL transform stack (the
numbers match it lap for lap: docs/stop_rules.md). Per (rule, start): laps, mean |xte|,
evaluations per solve, the share of solves that run to the cap, the share where the
guess alone meets the rule (one evaluation), ms per step (solve + inference; compare
ratios only, the machine is shared). Laps run in ``--jobs`` processes.

A rule is a ``conf/solver/stop/<name>.yaml`` name, optionally with ``key=value`` fields
after a colon: ``stall:window=20,rel_tol=0.001``; ``near_target`` takes ``value_head=PATH``.

Usage::

    python benchmarks/bench_stop_rules.py --rules cost paper stall --jobs 2
    python benchmarks/bench_stop_rules.py --rules "near_target:value_head=/tmp/head.pt,rel_tol=0.5" \\
        --starts previous learned --tracks Zandvoort --json out.json
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
STOP_DIR = REPO / "conf" / "solver" / "stop"
TRAIN = ["Zandvoort", "Sochi", "Hockenheim", "generated_0"]


def parse_rule(spec: str) -> tuple[str, dict]:
    """``name[:k=v,...]`` -> (label, stop config)."""
    name, _, extra = spec.partition(":")
    cfg = yaml.safe_load((STOP_DIR / f"{name}.yaml").read_text())
    for kv in filter(None, extra.split(",")):
        k, v = kv.split("=", 1)
        cfg[k] = yaml.safe_load(v)
    return spec, cfg


def run_lap(args: tuple) -> dict:
    """One lap of ``start`` under ``stop`` on ``track_name``; per-step shares included."""
    label, stop, start, track_name, cap, seed, checkpoint, env_over = args
    import torch

    torch.set_num_threads(1)
    from omegaconf import OmegaConf

    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.mpc.stop import start_solver_overrides
    from torchrl_warmstart.mpc.warmstart import shift_plan
    from torchrl_warmstart.problems import make_problem

    env_cfg = OmegaConf.to_container(load_group("env", "f1tenth"), resolve=True)
    env_cfg.update(env_over)
    solver_cfg = OmegaConf.to_container(load_group("solver", "cobyla"), resolve=True)
    solver_cfg["stop"] = stop
    problem = make_problem(env_cfg, solver_cfg, OmegaConf.to_container(load_group("expert", "cobyla")))
    solver = problem.make_solver(budget=cap, **start_solver_overrides(stop, start))
    policy = None
    if start == "learned":
        from torchrl_warmstart.learning.fast_policy import NumpyWarmStart
        from torchrl_warmstart.config.warmstarts import load_learned

        policy = NumpyWarmStart(load_learned(checkpoint))
    track = problem.load_scenes([track_name])[0]
    env = problem.make_plant([track], seed=seed)
    td = env.reset()
    guess = np.zeros((solver.horizon, solver.control_dim))
    xte, evals, ms, stops, ones = [], [], [], 0, 0
    while True:
        t0 = time.perf_counter()
        if policy is not None:
            guess = policy.forward_numpy(td["observation"].numpy()[None])[0].astype(np.float64)
        t_pol = time.perf_counter() - t0
        res = solver.solve(env.mpc_query(), guess)
        if start == "previous":
            guess = shift_plan(res.solution)
        evals.append(res.n_evals)
        ms.append((res.solve_time + t_pol) * 1e3)
        stops += res.early_stop
        ones += res.early_stop and res.n_evals == 1
        td.set("action", torch.as_tensor(res.solution[0], dtype=torch.float32))
        td = env.step(td)["next"]
        xte.append(abs(float(td["xte"])))
        if bool(td["done"]):
            break
    ev = np.asarray(evals)
    return {"rule": label, "start": start, "track": track_name, "lap": bool(td["lap_completed"]),
            "progress": float(td["progress"]), "xte": float(np.mean(xte)), "evals": float(ev.mean()),
            "ms": float(np.mean(ms)), "at_cap": float(np.mean(ev >= cap)),
            "guess_meets": ones / len(ev), "stop_rate": stops / len(ev), "steps": len(ev)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rules", nargs="+", default=["cost", "paper", "stall"])
    ap.add_argument("--starts", nargs="+", default=["zeros", "previous", "learned"])
    ap.add_argument("--tracks", nargs="+", default=TRAIN, help="TRAINING tracks only")
    ap.add_argument("--cap", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--checkpoint", default="pretrained:f1_cobyla")
    ap.add_argument("--env", nargs="*", default=[], help="env overrides key=value")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--json", default=None, help="append the per-lap rows to this JSON file")
    args = ap.parse_args(argv)
    from torchrl_warmstart.problems.path_tracking.tracks.catalog import ZERO_SHOT_TRACKS

    bad = [t for t in args.tracks if t in ZERO_SHOT_TRACKS]
    if bad:
        raise SystemExit(f"--tracks {bad} are zero-shot tracks: stop rules are chosen on training tracks only")
    env_over = {k: yaml.safe_load(v) for k, v in (kv.split("=", 1) for kv in args.env)}
    rules = [parse_rule(r) for r in args.rules]
    jobs = [(label, stop, s, t, args.cap, args.seed, args.checkpoint, env_over)
            for label, stop in rules for t in args.tracks for s in args.starts]
    t0 = time.perf_counter()
    if args.jobs > 1:
        from multiprocessing import get_context

        with get_context("spawn").Pool(args.jobs) as pool:
            rows = []
            for r in pool.imap_unordered(run_lap, jobs):
                rows.append(r)
                print(f"  {r}", flush=True)
    else:
        rows = []
        for j in jobs:
            rows.append(run_lap(j))
            print(f"  {rows[-1]}", flush=True)
    if args.json:
        p = Path(args.json)
        old = json.loads(p.read_text()) if p.is_file() else []
        p.write_text(json.dumps(old + rows, indent=1))
    print(f"\n== cap {args.cap}, full laps from rest, seed {args.seed}, tracks {args.tracks} ==")
    print(f"{'rule':44s} {'start':9s} {'laps':>5s} {'|xte| m':>8s} {'evals':>6s} {'at cap':>7s} "
          f"{'guess ok':>8s} {'ms':>6s}")
    for label, _ in rules:
        for s in args.starts:
            rs = [r for r in rows if r["rule"] == label and r["start"] == s]
            print(f"{label:44s} {s:9s} {sum(r['lap'] for r in rs):2d}/{len(rs):<2d} "
                  f"{np.mean([r['xte'] for r in rs]):8.4f} {np.mean([r['evals'] for r in rs]):6.1f} "
                  f"{100 * np.mean([r['at_cap'] for r in rs]):6.1f}% "
                  f"{100 * np.mean([r['guess_meets'] for r in rs]):7.1f}% "
                  f"{np.mean([r['ms'] for r in rs]):6.2f}")
    print(f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
