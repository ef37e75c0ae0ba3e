"""Stop-rule calibration, for any problem: thresholds read off the expert's attainable plans.

The expert (the problem's ``make_expert()``: zeros start, no stop rule, a high cap) solves
at states visited in closed loop by the fast MPC (previous-solution warm start) on the
TRAINING scenes; the distribution of its plans' ``(cost, quality)`` gives the stop
thresholds: a quality target that good plans meet (e.g. the median), and a cost target
(a quantile of the expert's cost), in the problem's own units.

The command line is :mod:`torchrl_warmstart.calibrate`::

    python -m torchrl_warmstart.calibrate --env f1tenth --out calibration.json
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import torch

from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.mpc.warmstart import shift_plan

__all__ = ["closed_loop_queries", "expert_plan_stats", "calibrate_stop"]

log = get_logger(__name__)


def closed_loop_queries(plant, solver, n_states: int) -> tuple[list[Any], list[np.ndarray]]:
    """MPC problems visited in closed loop on ``plant``, with the previous solution at each.

    Drives ``plant`` (an env with ``mpc_query()``, e.g. a problem's ``make_plant``; seed it
    first) with ``solver`` warm-started from its shifted previous solution for one episode,
    and returns ``n_states`` of the visited problems (evenly spaced over the steps driven)
    and the shifted previous solution at each (a realistic guess).
    """
    td = plant.reset()
    guess = np.zeros((solver.horizon, int(np.asarray(solver.u_scale).reshape(-1).shape[0])))
    queries, guesses = [], []
    while True:
        q = plant.mpc_query()
        queries.append(q)
        guesses.append(guess.copy())
        res = solver.solve(q, guess)
        guess = shift_plan(res.solution)
        td.set("action", torch.as_tensor(res.solution[0], dtype=torch.float32))
        td = plant.step(td)["next"]
        if bool(td["done"]):
            break
    idx = np.unique(np.linspace(0, len(queries) - 1, min(n_states, len(queries))).astype(int))
    return [queries[i] for i in idx], [guesses[i] for i in idx]


def expert_plan_stats(queries: Sequence, expert) -> np.ndarray:
    """``(n, 2)`` array of the expert's ``(cost, quality)`` from zeros at each query."""
    out = np.empty((len(queries), 2))
    zeros = np.zeros((expert.horizon, int(np.asarray(expert.u_scale).reshape(-1).shape[0])))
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


