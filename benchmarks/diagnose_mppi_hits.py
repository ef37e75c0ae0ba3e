"""Why MPPI hits obstacles at a small sample count: the solves before every hit.

The frontier (`frontier env=nav`) finds that no start is as safe at K = 50 as previous is at
K = 200. This script drives the navigation maps closed loop (the same episodes as the
frontier: every map, spawn and seed) and, for every solve, scores the batch of samples MPPI
drew once more (one batched rollout, outside the timed solve) to record:

- how many of the K sampled plans touch no obstacle or border (quality below the contact
  penalty, ``solver.weights.collision``);
- whether the returned plan predicts contact;
- a braking plan: the returned plan's steering with full brake on every step. Its quality
  says whether stopping short was open to the solver, its cost what the objective thinks of
  stopping.

For every hit event (the first step of a run of hit steps) it prints the solve that led
into it and the run of solves before it whose returned plan predicted contact (the trap),
and sums up per start: hit events, collision-free samples at the hit and in the 10 solves
before it (medians), the trap's
length, and in how many traps a braking plan was contact-free at the trap's first solve and
cheaper or dearer than the returned plan.

Usage::

    python benchmarks/diagnose_mppi_hits.py --k 50 --methods previous learned
    python benchmarks/diagnose_mppi_hits.py --k 50 --methods learned \\
        --checkpoint pretrained:nav_mppi_residual --json hits.json
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np
import torch


def _recording(solver, log: list) -> None:
    """Wraps ``solver.solve`` so that every solve appends its sample and braking statistics
    to ``log`` (scored after the solve: the solve's own timing and numbers are untouched)."""
    solve = solver.solve
    contact = float(solver.model.weights.collision)
    brake = float(-solver.u_scale[-1])

    def recorded(query, guess):
        res = solve(query, guess)
        ctx = solver.prepare(query)
        samples = solver._batch[: solver.num_samples].clone()
        _, quality, _ = solver.model.rollout_assess(ctx, samples)
        plan = torch.as_tensor(res.solution, dtype=samples.dtype)
        braking = plan.clone()
        braking[:, -1] = brake
        b_cost, b_quality, _ = solver.model.rollout_assess(ctx, braking[None])
        log.append({"query": query, "free_samples": int((quality < contact).sum()),
                    "plan_contact": bool(res.quality >= contact), "plan_cost": float(res.cost),
                    "braking_free": bool(float(b_quality[0]) < contact),
                    "braking_cost": float(b_cost[0]), "v": float(query.state[3])})
        return res

    solver.solve = recorded


def _cloud_around(solver, query, centre: np.ndarray, seed: int) -> tuple[int, float]:
    """``(contact-free samples, the centre's quality)`` of ``solver.num_samples`` samples drawn
    as the solver draws them (its noise, clipped to the bounds) around ``centre``."""
    contact = float(solver.model.weights.collision)
    ctx = solver.prepare(query)
    solver.reseed(seed)
    u = torch.as_tensor(centre, dtype=solver.dtype)
    batch = torch.clamp(u + solver.sample_noise(), solver._neg_u_max, solver._u_max)
    _, quality, _ = solver.model.rollout_assess(ctx, torch.cat([batch, u[None]]))
    return int((quality[:-1] < contact).sum()), float(quality[-1])


def _events(hit: np.ndarray, log: list, solver=None, expert=None) -> list[dict]:
    """One row per hit event: the solve that led into it and the trap before it; with an
    ``expert``, the cloud of K samples around the expert's plan at the trap's first state."""
    out = []
    for t in np.flatnonzero(hit & ~np.r_[False, hit[:-1]]):
        first = t
        while first > 0 and log[first - 1]["plan_contact"]:
            first -= 1
        before = [log[j]["free_samples"] for j in range(max(0, t - 10), t)]
        out.append({"step": int(t), "free_samples": log[t]["free_samples"],
                    "free_samples_at_trap_start": log[first]["free_samples"],
                    "free_samples_10_before": float(np.median(before)) if before else None,
                    "plan_contact": log[t]["plan_contact"], "trap_solves": int(t - first + 1),
                    "braking_free_at_trap_start": log[first]["braking_free"],
                    "braking_cheaper_at_trap_start":
                        log[first]["braking_cost"] < log[first]["plan_cost"],
                    "v_at_trap_start": log[first]["v"], "v_at_hit": log[t]["v"]})
        if expert is not None:
            q = log[first]["query"]
            plan = expert.solve(q, np.zeros((solver.horizon, solver.u_scale.size))).solution
            free, q_plan = _cloud_around(solver, q, plan, seed=t)
            out[-1].update(expert_plan_contact=bool(q_plan >= float(solver.model.weights.collision)),
                           free_samples_around_expert=free)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--k", type=int, default=50, help="MPPI samples K")
    ap.add_argument("--methods", nargs="+", default=["previous", "learned"])
    ap.add_argument("--checkpoint", default="pretrained:nav_mppi")
    ap.add_argument("--maps", nargs="*", default=None, help="default: env.train_maps")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--fallback", default=None, choices=[None, "split", "previous"])
    ap.add_argument("--expert-centre", action="store_true",
                    help="also count the contact-free samples of a K-sample cloud around the "
                         "expert's plan (the problem's make_expert, from zeros) at each trap's "
                         "first state: could a better centre have found a way out?")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.config.warmstarts import make_warmstart
    from torchrl_warmstart.learning.checkpoint import load_policy
    from torchrl_warmstart.learning.fast_policy import NumpyWarmStart
    from torchrl_warmstart.problems import make_problem
    from torchrl_warmstart.problems.runner import run_episode

    problem = make_problem(load_group("env", "nav"), load_group("solver", "mppi"))
    maps = args.maps or problem.scene_names("train")
    learned = NumpyWarmStart(load_policy(args.checkpoint)) if "learned" in args.methods else None
    out = {"k": args.k, "maps": maps, "seeds": args.seeds, "checkpoint": args.checkpoint,
           "fallback": args.fallback, "methods": {}}
    for method in args.methods:
        policy = make_warmstart(method, 25, policy=learned)
        events, episodes = [], 0
        for scene in problem.load_scenes(maps):
            for seed in args.seeds:
                for spawn in range(problem.num_starts(scene)):
                    solver = problem.make_solver(budget=args.k, device="cpu",
                                                 fallback=args.fallback)
                    log: list = []
                    _recording(solver, log)
                    env = problem.make_env([scene], seed=seed, solver=solver)
                    ep = run_episode(problem, env, policy, seed, start=spawn)
                    episodes += 1
                    expert = problem.make_expert(seed=seed) if args.expert_centre else None
                    for e in _events(np.asarray(ep.records["hit"]) > 0.5, log, solver, expert):
                        e.update(scene=scene.name, seed=seed, spawn=spawn)
                        events.append(e)
                        print(f"{method:9s} {scene.name} seed {seed} spawn {spawn}: hit at step "
                              f"{e['step']}, {e['free_samples']}/{args.k} samples contact-free "
                              f"({e['free_samples_10_before']} in the 10 solves before), "
                              f"trap {e['trap_solves']} solves (v {e['v_at_trap_start']:.1f} -> "
                              f"{e['v_at_hit']:.1f} m/s), braking contact-free at its start: "
                              f"{e['braking_free_at_trap_start']} (cheaper: "
                              f"{e['braking_cheaper_at_trap_start']})", flush=True)
        n = len(events)
        summary = {"episodes": episodes, "hit_events": n,
                   "free_samples_at_hit_median": float(np.median([e["free_samples"] for e in events])) if n else None,
                   "free_samples_10_before_median": float(np.median([e["free_samples_10_before"] for e in events if e["free_samples_10_before"] is not None])) if n else None,
                   "plan_contact_at_hit": sum(e["plan_contact"] for e in events),
                   "trap_solves_median": float(np.median([e["trap_solves"] for e in events])) if n else None,
                   "braking_free_at_trap_start": sum(e["braking_free_at_trap_start"] for e in events),
                   "braking_cheaper_at_trap_start": sum(e["braking_cheaper_at_trap_start"] for e in events)}
        if args.expert_centre and n:
            summary["expert_plan_contact_at_trap_start"] = sum(e["expert_plan_contact"] for e in events)
            summary["free_samples_around_expert_median"] = float(np.median(
                [e["free_samples_around_expert"] for e in events]))
            summary["free_samples_at_trap_start_median"] = float(np.median(
                [e["free_samples_at_trap_start"] for e in events]))
        out["methods"][method] = {"summary": summary, "events": events}
        print(f"== {method}, K = {args.k}: {json.dumps(summary)}", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
