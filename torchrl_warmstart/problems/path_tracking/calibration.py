"""Stop-rule calibration: thresholds read off the expert's attainable plans on training tracks.

The expert (COBYLA, cap 400, zeros start, no early stop) solves at states visited in
closed loop by the project's standard MPC (previous-solution warm start, cap 100) on the
TRAINING tracks; the distribution of its plans' ``(cost, quality)`` gives the stop
thresholds: a quality target that good plans meet (e.g. the median accumulated |xte|),
and a cost target (a quantile of the expert's cost) that a plan standing still cannot
meet (from rest its ``(v - v_ref)^2`` term alone costs ``25 * w_speed * v_ref^2``).

The command line is :mod:`torchrl_warmstart.calibrate` (it builds the solvers of the
configured problem)::

    python -m torchrl_warmstart.calibrate --out calibration.json
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery

__all__ = ["closed_loop_queries", "expert_plan_stats", "calibrate_stop", "TRAIN_TRACKS"]

log = get_logger(__name__)

#: the training tracks (thresholds are never read off zero-shot tracks)
TRAIN_TRACKS = ("Zandvoort", "Sochi", "Hockenheim")


def closed_loop_queries(track, solver, n_states: int, seed: int = 0, v0: float = 0.0,
                        max_steps: int | None = None
                        ) -> tuple[list[PathTrackingQuery], list[np.ndarray]]:
    """MPC problems visited in closed loop on ``track``, with the previous solution at each.

    Drives :class:`~torchrl_warmstart.problems.path_tracking.env.PathTrackingEnv` (plant noise on,
    seeded) with
    ``solver`` warm-started from its shifted previous solution, for one lap or until the
    car leaves the track, and returns ``n_states`` of the visited problems (evenly spaced
    over the steps driven) and the shifted previous solution at each (a realistic guess).
    """
    import torch

    from torchrl_warmstart.problems.path_tracking.env import PathTrackingEnv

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


