"""The MPPI frontier: a sample ladder for every warm start, closed loop on navigation maps.

For MPPI the budget is the number of samples ``K``, so "a start needs fewer samples"
means: at a smaller ``K`` it is as safe and as good as the baseline at a large one. For
every (method, K) of the ladder (default K = 10, 25, 50, 100, 200), every map, spawn and
seed, one closed-loop episode from rest to the goal; per (method, K) the table
(:data:`LADDER_FIELDS`) holds goals, hit-free episodes, hit steps, steps (to the goal or
the step limit), steering std, ms per step (solve + policy) and the share of solves that
returned the fallback's previous plan (``solver.fallback=previous``).

The headline (:func:`smallest_matching_k`): the smallest K at which the candidate
(``learned``) matches the baseline (``previous``) at the reference K (200): at least as
many goals and hit-free episodes, and no more mean steps; with the sample and time ratios.

``python -m torchrl_warmstart.frontier env=nav solver=mppi warmstart=all
warmstart.checkpoint=pretrained:nav_mppi`` runs it (:func:`run_navigation_frontier`);
the maps are ``nav_maps`` (default: ``env.test_maps``), the seeds ``seeds``.

Examples:
    >>> table = [{"method": "previous", "K": 200, "goals": 12, "hit_free": 12, "steps_mean": 90.0,
    ...           "ms_per_step": 8.0},
    ...          {"method": "learned", "K": 25, "goals": 12, "hit_free": 11, "steps_mean": 85.0,
    ...           "ms_per_step": 3.0},
    ...          {"method": "learned", "K": 50, "goals": 12, "hit_free": 12, "steps_mean": 88.0,
    ...           "ms_per_step": 4.0}]
    >>> h = smallest_matching_k(table, "previous", "learned", 200)
    >>> h["K"], h["sample_ratio"], h["time_ratio"]
    (50, 4.0, 2.0)
"""
from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from torchrl_warmstart.infra.io import atomic_write, write_csv
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.scene_keys import SCENE_COLUMN

__all__ = ["LADDER", "LADDER_FIELDS", "navigation_ladder", "ladder_table", "smallest_matching_k",
           "run_navigation_frontier", "format_ladder"]

log = get_logger(__name__)

#: the default sample ladder
LADDER = (10, 25, 50, 100, 200)
#: columns of ``frontier_mppi.csv`` (one row per method and K)
LADDER_FIELDS = ("method", "K", "episodes", "goals", "hit_free", "hit_steps",
                 "hit_steps_per_episode", "steps_mean", "steer_std", "ms_per_step",
                 "solver_ms_per_step", "evals_mean", "fallback_share")


def navigation_ladder(problem, scene_names: Sequence[str], policies: Mapping[str, Any],
                      ks: Sequence[int] = LADDER, seeds: Sequence[int] = (0,),
                      max_steps: int | None = None, on_episode: Callable | None = None,
                      **solver_overrides: Any) -> tuple[list[dict], list[dict]]:
    """Closed-loop episodes of every (map, spawn, seed, method, K); ``(episodes, table)``.

    Every method runs the same solver config (``problem``'s solver group with
    ``solver_overrides`` and ``num_samples = K``); the solver's generator and the plant's
    noise are seeded per episode (``problem.begin_episode``), so counts are deterministic
    per seed.

    Args:
        problem: a navigation :class:`~torchrl_warmstart.problems.base.Problem`.
        scene_names: maps to drive.
        policies: warm-start modules by method name.
        ks: the sample ladder.
        seeds: episode seeds.
        max_steps: hard stop per episode (``None``: the env's own limit).
        on_episode: called with each episode's row (progress).
        **solver_overrides: solver keys for every solve (e.g. ``fallback="previous"``).
    """
    from torchrl_warmstart.problems.runner import run_episode

    rows = []
    for scene in problem.load_scenes(list(scene_names)):
        for seed in seeds:
            for spawn in range(problem.num_starts(scene)):
                for method, policy in policies.items():
                    for k in ks:
                        solver = problem.make_solver(budget=int(k), **solver_overrides)
                        env = problem.make_env([scene], seed=int(seed), solver=solver)
                        ep = run_episode(problem, env, policy, int(seed), start=spawn,
                                         max_steps=max_steps,
                                         meta={SCENE_COLUMN: scene.name, "method": method,
                                               "cap": int(k), "seed": int(seed)})
                        row = problem.summarize(ep)
                        counts = getattr(solver, "start_counts", None) or {}
                        n = sum(counts.values())
                        row["fallback_share"] = counts.get("previous", 0) / n if n else 0.0
                        rows.append(row)
                        if on_episode is not None:
                            on_episode(row)
    return rows, ladder_table(rows, order=list(policies))


def ladder_table(rows: Sequence[Mapping], order: Sequence[str] | None = None) -> list[dict]:
    """One row per (method, K) from episode rows (:data:`LADDER_FIELDS`).

    Examples:
        >>> eps = [{"method": "zeros", "cap": 10, "goal_reached": True, "hit_steps": 0,
        ...         "steps": 90, "steer_std": 0.2, "solve_time_ms_mean": 2.0,
        ...         "solver_time_ms_mean": 2.0, "n_evals_mean": 10.0},
        ...        {"method": "zeros", "cap": 10, "goal_reached": False, "hit_steps": 3,
        ...         "steps": 200, "steer_std": 0.4, "solve_time_ms_mean": 4.0,
        ...         "solver_time_ms_mean": 4.0, "n_evals_mean": 10.0}]
        >>> r = ladder_table(eps)[0]
        >>> r["goals"], r["hit_free"], r["hit_steps"], r["steps_mean"], r["ms_per_step"]
        (1, 1, 3, 145.0, 3.0)
    """
    groups: dict[tuple, list[Mapping]] = defaultdict(list)
    for r in rows:
        groups[(r["method"], int(r["cap"]))].append(r)
    rank = {m: i for i, m in enumerate(order or [])}
    table = []
    for (method, k), rs in sorted(groups.items(), key=lambda kv: (rank.get(kv[0][0], len(rank)),
                                                                   kv[0][0], kv[0][1])):
        hits = [int(r["hit_steps"]) for r in rs]
        table.append({
            "method": method, "K": k, "episodes": len(rs),
            "goals": int(sum(bool(r["goal_reached"]) for r in rs)),
            "hit_free": int(sum(h == 0 for h in hits)), "hit_steps": int(sum(hits)),
            "hit_steps_per_episode": float(np.mean(hits)),
            "steps_mean": float(np.mean([r["steps"] for r in rs])),
            "steer_std": float(np.mean([r["steer_std"] for r in rs])),
            "ms_per_step": float(np.mean([r["solve_time_ms_mean"] for r in rs])),
            "solver_ms_per_step": float(np.mean([r["solver_time_ms_mean"] for r in rs])),
            "evals_mean": float(np.mean([r["n_evals_mean"] for r in rs])),
            "fallback_share": float(np.mean([r.get("fallback_share", 0.0) for r in rs])),
        })
    return table


def smallest_matching_k(table: Sequence[Mapping], baseline: str = "previous",
                        candidate: str = "learned", reference_k: int = 200) -> dict[str, Any]:
    """The smallest K at which ``candidate`` matches ``baseline`` at ``reference_k``.

    "Matches": at least as many goals and hit-free episodes, and a mean step count no
    larger. ``sample_ratio`` is ``reference_k / K``, ``time_ratio`` the baseline's ms per
    step over the candidate's; ``K`` and both ratios are ``None`` when no rung matches
    (or a method or the reference rung is missing).
    """
    out: dict[str, Any] = {"baseline": baseline, "candidate": candidate,
                           "reference_k": int(reference_k), "baseline_row": None, "K": None,
                           "candidate_row": None, "sample_ratio": None, "time_ratio": None}
    base = [r for r in table if r["method"] == baseline and int(r["K"]) == int(reference_k)]
    if not base:
        return out
    b = out["baseline_row"] = dict(base[0])
    for r in sorted((r for r in table if r["method"] == candidate), key=lambda r: int(r["K"])):
        if (r["goals"] >= b["goals"] and r["hit_free"] >= b["hit_free"]
                and r["steps_mean"] <= b["steps_mean"]):
            out.update(K=int(r["K"]), candidate_row=dict(r),
                       sample_ratio=float(reference_k) / float(r["K"]),
                       time_ratio=float(b["ms_per_step"]) / float(r["ms_per_step"]))
            break
    return out


def format_ladder(table: Sequence[Mapping], headline: Mapping | None = None) -> str:
    """The ladder as a markdown table, and the headline's sentence.

    Examples:
        >>> print(format_ladder([{"method": "zeros", "K": 10, "episodes": 2, "goals": 1,
        ...     "hit_free": 1, "hit_steps": 3, "hit_steps_per_episode": 1.5, "steps_mean": 145.0,
        ...     "steer_std": 0.3, "ms_per_step": 3.0, "fallback_share": 0.0}]).splitlines()[2])
        | zeros | 10 | 1/2 | 1/2 | 1.50 | 145.0 | 0.300 | 3.00 | 0.0% |
    """
    lines = ["| start | K | goals | hit-free | hit steps / ep. | steps | steer std | ms/step | "
             "fallback |", "|---|---|---|---|---|---|---|---|---|"]
    for r in table:
        lines.append(f"| {r['method']} | {r['K']} | {r['goals']}/{r['episodes']} | "
                     f"{r['hit_free']}/{r['episodes']} | {r['hit_steps_per_episode']:.2f} | "
                     f"{r['steps_mean']:.1f} | {r['steer_std']:.3f} | {r['ms_per_step']:.2f} | "
                     f"{100 * r['fallback_share']:.1f}% |")
    if headline is not None:
        h = headline
        if h["baseline_row"] is None:
            lines.append(f"\nheadline: {h['baseline']} at K={h['reference_k']} is not in the table")
        elif h["K"] is None:
            lines.append(f"\nheadline: {h['candidate']} matches {h['baseline']} at "
                         f"K={h['reference_k']} at no K of the ladder")
        else:
            lines.append(f"\nheadline: {h['candidate']} at K={h['K']} matches {h['baseline']} at "
                         f"K={h['reference_k']}: {h['sample_ratio']:.1f}x fewer samples, "
                         f"{h['time_ratio']:.2f}x less time per step")
    return "\n".join(lines)


def run_navigation_frontier(c: Mapping[str, Any], policies: Mapping[str, Any],
                            output_dir: str | Path, bar=None, problem: Any = None) -> dict:
    """The ladder of a resolved ``frontier`` config on navigation; writes JSON and CSV.

    Reads ``caps`` (the ladder), ``nav_maps`` (``None``: ``env.test_maps``), ``seeds``
    (``None``: ``[seed]``), ``max_steps``, ``baseline``, ``candidate`` and
    ``reference_cap``. Writes ``frontier_mppi.json`` (table, headline, episodes, config)
    and ``frontier_mppi.csv`` into ``output_dir``. ``problem``: the run's
    :class:`~torchrl_warmstart.problems.Problem` (``frontier`` passes the one it validated
    with); default: built from ``c``'s ``env`` and ``solver`` groups.
    """
    from torchrl_warmstart.infra.run_info import run_metadata
    from torchrl_warmstart.problems import make_problem

    if problem is None:
        problem = make_problem(c["env"], c["solver"])
    maps = c.get("nav_maps") or problem.scene_names("test")
    seeds = c.get("seeds") or [int(c["seed"])]
    episodes, table = navigation_ladder(
        problem, maps, policies, [int(k) for k in c["caps"]], [int(s) for s in seeds],
        max_steps=c.get("max_steps"),
        on_episode=None if bar is None else (lambda _row: bar.update(1)))
    headline = smallest_matching_k(table, str(c["baseline"]), str(c["candidate"]),
                                   int(c["reference_cap"]))
    out = Path(output_dir)
    result = {"headline": headline, "table": table, "episodes": episodes, "config": dict(c),
              "meta": run_metadata(c, seed=int(c["seed"]))}
    atomic_write(out / "frontier_mppi.json",
                 lambda p: p.write_text(json.dumps(result, indent=2, default=str)))
    write_csv(out / "frontier_mppi.csv", table, LADDER_FIELDS)
    log.info("MPPI frontier:\n%s", format_ladder(table, headline))
    return result
