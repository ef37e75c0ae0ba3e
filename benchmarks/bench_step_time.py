"""Time per closed-loop step of each warm start, measured interleaved in one process.

The evaluation's ms per step come from separate laps run one after another (or in parallel
jobs), so on a shared machine the load changes between the rows. This benchmark runs full
laps of every method round-robin (A B C A B C ...) in one process, one torch thread, and
reports per method the median over rounds of the mean time per step (solver + the policy's
inference, as the evaluation reports it), the evaluations per solve, and the ratios to the
baseline. Methods: ``zeros``, ``previous``, ``learned`` and ``learned+portfolio`` (the
learned start with ``solver.portfolio=[guess, previous]``); every method runs the configured
solver (default stop rule, cap); ``METHOD@CAP`` runs one method at its own cap (e.g.
``learned@1 previous@100``: the frontier's equal-quality comparison, timed side by side).

Usage::

    python benchmarks/bench_step_time.py --checkpoint RUN/policy.pt \\
        --tracks Zandvoort Sochi --rounds 3
    python benchmarks/bench_step_time.py --checkpoint RUN/policy.pt --methods learned@1 previous@100
"""
from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from torchrl_warmstart.infra.config_files import load_group  # noqa: E402
from torchrl_warmstart.config.warmstarts import load_learned, make_warmstart  # noqa: E402
from torchrl_warmstart.learning.fast_policy import NumpyWarmStart  # noqa: E402
from torchrl_warmstart.mpc.portfolio import with_portfolio  # noqa: E402
from torchrl_warmstart.mpc.stop import start_solver_overrides  # noqa: E402
from torchrl_warmstart.problems import make_problem  # noqa: E402
from torchrl_warmstart.problems.runner import run_episode  # noqa: E402

METHODS = ("zeros", "previous", "learned", "learned+portfolio")


def lap(problem, scene, method: str, learned, cap: int, seed: int) -> dict:
    """One full lap of ``method``; its mean ms per step (solve + policy) and evaluations."""
    # the same solver as evaluate's (a converge rule's radius follows the start)
    solver = problem.make_solver(budget=cap, seed=seed, **start_solver_overrides(
        problem.solver_cfg.get("stop"), method.split("+")[0]))
    if method.endswith("+portfolio"):
        solver = with_portfolio(solver, ["guess", "previous"])
    env = problem.make_env([scene], seed=seed, solver=solver)
    if method.startswith("learned"):
        policy = NumpyWarmStart(learned)
    else:
        policy = make_warmstart(method, solver.horizon, control_dim=env.action_spec.shape[-1])
    t0 = time.perf_counter()
    ep = run_episode(problem, env, policy, seed)
    wall = time.perf_counter() - t0
    row = problem.summarize(ep)
    return {"ms": row["solve_time_ms_mean"], "policy_ms": row["policy_time_ms_mean"],
            "evals": row["n_evals_mean"], "lap": bool(row["lap_completed"]),
            "steps": row["steps"], "wall_ms_per_step": 1e3 * wall / max(row["steps"], 1)}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True, help="a policy.pt")
    ap.add_argument("--tracks", nargs="+", default=["Zandvoort", "Sochi"])
    ap.add_argument("--methods", nargs="+", default=list(METHODS),
                    help=f"from {list(METHODS)}, each optionally METHOD@CAP")
    ap.add_argument("--baseline", default="previous")
    ap.add_argument("--cap", type=int, default=100)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--stop", default=None, help="a conf/solver/stop name (default: the config's)")
    a = ap.parse_args(argv)
    for m in a.methods:
        if m.split("@")[0] not in METHODS:
            ap.error(f"unknown method {m!r}; choose from {list(METHODS)} (optionally METHOD@CAP)")
    torch.set_num_threads(1)
    solver_cfg = load_group("solver", "cobyla")
    if a.stop:
        solver_cfg["stop"] = load_group("solver/stop", a.stop)
    problem = make_problem(load_group("env", "f1tenth"), solver_cfg, load_group("expert", "cobyla"))
    learned = load_learned(a.checkpoint) if any(m.startswith("learned") for m in a.methods) \
        else None
    scenes = {t: problem.load_scene(t) for t in a.tracks}
    print(f"load average {os.getloadavg()[0]:.2f}; stop rule {problem.solver_cfg['stop']}; cap {a.cap}")
    rows: dict[tuple[str, str], list[dict]] = {}
    for r in range(a.rounds):
        for t in a.tracks:
            for m in a.methods:
                name, _, cap = m.partition("@")
                rows.setdefault((m, t), []).append(
                    lap(problem, scenes[t], name, learned, int(cap or a.cap), a.seed))
        print(f"round {r + 1}/{a.rounds} done (load {os.getloadavg()[0]:.2f})", flush=True)
    print(f"\n{'method':<20} {'track':<12} {'ms/step':>8} {'policy':>7} {'wall/step':>9} "
          f"{'evals':>6} lap")
    per_method: dict[str, list[float]] = {}
    for (m, t), rs in rows.items():
        ms = statistics.median(r["ms"] for r in rs)
        per_method.setdefault(m, []).append(ms)
        print(f"{m:<20} {t:<12} {ms:8.3f} {statistics.median(r['policy_ms'] for r in rs):7.3f} "
              f"{statistics.median(r['wall_ms_per_step'] for r in rs):9.3f} {rs[0]['evals']:6.1f} "
              f"{rs[0]['lap']}")
    if a.baseline in per_method:  # the baseline as written in --methods (e.g. previous@100)
        base = np.mean(per_method[a.baseline])
        for m, v in per_method.items():
            print(f"{m}: ms/step {np.mean(v) / base:.3f}x {a.baseline}")


if __name__ == "__main__":
    main()
