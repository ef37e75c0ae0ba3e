"""Stop-rule calibration: thresholds read off the expert's attainable plans on training tracks.

The expert (COBYLA, cap 400, zeros start, no early stop) solves at states visited in
closed loop by the project's standard MPC (previous-solution warm start, cap 100) on the
TRAINING tracks; the distribution of its plans' ``(cost, quality)`` gives the stop
thresholds: a quality target that good plans meet (e.g. the median accumulated |xte|),
and a cost target (a quantile of the expert's cost) that a plan standing still cannot
meet (from rest its ``(v - v_ref)^2`` term alone costs ``25 * w_speed * v_ref^2``).

Usage::

    python -m torchrl_warmstart.mpc.calibration --out calibration.json
    python -m torchrl_warmstart.mpc.calibration --blocking 5   # the blocked formulation
    python -m torchrl_warmstart.mpc.calibration --tracks Zandvoort Sochi --states 50
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Sequence

import numpy as np

from torchrl_warmstart._logging import atomic_write, get_logger
from torchrl_warmstart.mpc.problem import PathTrackingQuery

__all__ = ["closed_loop_queries", "expert_plan_stats", "calibrate_stop", "TRAIN_TRACKS"]

log = get_logger(__name__)

#: the training tracks (thresholds are never read off zero-shot tracks)
TRAIN_TRACKS = ("Zandvoort", "Sochi", "Hockenheim")


def closed_loop_queries(track, solver, n_states: int, seed: int = 0, v0: float = 0.0,
                        max_steps: int | None = None
                        ) -> tuple[list[PathTrackingQuery], list[np.ndarray]]:
    """MPC problems visited in closed loop on ``track``, with the previous solution at each.

    Drives :class:`~torchrl_warmstart.envs.PathTrackingEnv` (plant noise on, seeded) with
    ``solver`` warm-started from its shifted previous solution, for one lap or until the
    car leaves the track, and returns ``n_states`` of the visited problems (evenly spaced
    over the steps driven) and the shifted previous solution at each (a realistic guess).
    """
    import torch

    from torchrl_warmstart.envs import PathTrackingEnv

    env = PathTrackingEnv(track, seed=seed, v0=v0, max_steps=max_steps)
    td = env.reset()
    guess = np.zeros((solver.horizon, solver.control_dim))
    queries, guesses = [], []
    while True:
        q = env.mpc_query()
        queries.append(q)
        guesses.append(guess.copy())
        res = solver.solve(q, guess)
        guess = np.concatenate([res.solution[1:], res.solution[-1:]])
        td.set("action", torch.as_tensor(res.solution[0], dtype=torch.float32))
        td = env.step(td)["next"]
        if bool(td["done"]):
            break
    idx = np.unique(np.linspace(0, len(queries) - 1, min(n_states, len(queries))).astype(int))
    return [queries[i] for i in idx], [guesses[i] for i in idx]


def expert_plan_stats(queries: Sequence, expert) -> np.ndarray:
    """``(n, 2)`` array of the expert's ``(cost, quality)`` from zeros at each query."""
    out = np.empty((len(queries), 2))
    zeros = np.zeros((expert.horizon, expert.control_dim))
    for i, q in enumerate(queries):
        r = expert.solve(q, zeros)
        out[i] = r.cost, r.quality
    return out


def calibrate_stop(stats: np.ndarray, quality_quantile: float = 0.5,
                   cost_quantile: float = 0.5) -> dict:
    """Stop thresholds from the expert's ``(cost, quality)`` rows.

    Returns:
        ``{"quality_max", "cost_max", "quality_quantile", "cost_quantile", "n"}``, plus the
        share of expert plans that meet each target and both (``pass_quality``,
        ``pass_cost``, ``pass_both``), to be saved with a run.

    Examples:
        >>> stats = np.c_[np.linspace(0.1, 1.0, 10), np.linspace(0.2, 2.0, 10)]
        >>> c = calibrate_stop(stats)
        >>> round(c["quality_max"], 2), round(c["cost_max"], 2), c["pass_cost"]
        (1.1, 0.55, 0.5)
    """
    stats = np.asarray(stats, dtype=np.float64)
    ok = np.isfinite(stats).all(axis=1)
    if not ok.any():
        raise ValueError("no finite expert (cost, quality) rows to calibrate the stop rule on")
    cost, qual = stats[ok, 0], stats[ok, 1]
    q_max = float(np.quantile(qual, quality_quantile))
    c_max = float(np.quantile(cost, cost_quantile))
    return {"quality_max": q_max, "cost_max": c_max, "quality_quantile": float(quality_quantile),
            "cost_quantile": float(cost_quantile), "n": int(ok.sum()),
            "pass_quality": float(np.mean(qual < q_max)), "pass_cost": float(np.mean(cost <= c_max)),
            "pass_both": float(np.mean((qual < q_max) & (cost <= c_max)))}


def main(argv: Sequence[str] | None = None) -> int:
    from torchrl_warmstart.mpc.cobyla import CobylaSolver
    from torchrl_warmstart.tracks import get_track

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tracks", nargs="+", default=list(TRAIN_TRACKS))
    ap.add_argument("--track-dir", default=None)
    ap.add_argument("--states", type=int, default=100, help="states per track")
    ap.add_argument("--expert-cap", type=int, default=400)
    ap.add_argument("--quality-quantile", type=float, default=0.5)
    ap.add_argument("--cost-quantile", type=float, default=0.5)
    ap.add_argument("--blocking", type=int, default=None,
                    help="move-blocking knots of the driver and the expert (default: 25 x 2)")
    ap.add_argument("--backend", default="scipy_fortran", help="the expert's backend")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="write the calibration (JSON) here")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    # the paper's MPC (cap 100, its stop rule), previous-solution start
    driver = CobylaSolver(max_evals=100, blocking=args.blocking)
    expert = CobylaSolver(max_evals=args.expert_cap, early_stop=False, blocking=args.blocking,
                          backend=args.backend)
    rows = []
    for name in args.tracks:
        track = get_track(name, args.track_dir)
        queries, _ = closed_loop_queries(track, driver, args.states, seed=args.seed)
        st = expert_plan_stats(queries, expert)
        rows.append(st)
        print(f"{name:12s} {len(queries):4d} states  expert quality median {np.median(st[:, 1]):.3f} m"
              f"  cost median {np.median(st[:, 0]):.3f}  (q10 {np.quantile(st[:, 0], .1):.3f},"
              f" q90 {np.quantile(st[:, 0], .9):.3f})", flush=True)
    stats = np.concatenate(rows)
    cal = calibrate_stop(stats, args.quality_quantile, args.cost_quantile)
    cal.update(tracks=list(args.tracks), states_per_track=args.states, expert_cap=args.expert_cap,
               blocking=args.blocking, backend=args.backend, seed=args.seed)
    print("cost quantiles:", {q: round(float(np.quantile(stats[:, 0], q)), 4)
                              for q in (0.25, 0.5, 0.75, 0.9)})
    print("quality quantiles:", {q: round(float(np.quantile(stats[:, 1], q)), 4)
                                 for q in (0.25, 0.5, 0.75, 0.9)})
    print(json.dumps(cal, indent=2))
    print(f"({time.perf_counter() - t0:.0f} s)")
    if args.out:
        atomic_write(args.out, lambda p: p.write_text(json.dumps(cal, indent=2)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
