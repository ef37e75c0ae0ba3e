"""MPPI speed: one MPPI iteration (K = 200 by default, H = 25), ours vs ``pytorch_mppi``, same problem.

Both controllers get the same problem: the same kinematic bicycle, the same
navigation cost (``navigation_step_cost`` per step for ``pytorch_mppi``, the batched
``navigation_cost`` for ours, both on the same ``local_map`` crop, which each
command recomputes inside its timed region), the same noise, bounds, temperature and
the same information-theoretic perturbation cost (``perturbation_cost=True`` on ours;
``pytorch_mppi`` always adds it). Before timing, both run one update on identical
perturbations, and the script checks that they compute the same sample costs and the
same updated control sequence (it exits with status 1 if they do not). The update may
differ by what the costs' float32 rounding moves the softmax weights, at most
``1e-4 + 2 max|dc| / lambda * max|eps|`` (a few 1e-4 at K = 1000, 0 to 6e-6 at K = 200).

``--device cuda`` puts both on the GPU (timings synchronize after every command) and
``--samples 1000 10000`` runs each K in turn: issue 26's GPU comparison, one command.

Timing: median milliseconds per command (one MPPI iteration from the same nominal
sequence), in interleaved blocks so that a change of machine load hits both alike,
for a state next to obstacles and one on open road. Threads default to 1: at K = 200
the tensors are small, and extra threads only add contention.

The script also times the portfolio start (:class:`~torchrl_warmstart.mpc.portfolio.
PortfolioSolver`: three candidate starts evaluated in one batched rollout before the
solve) against the plain solve, interleaved the same way, and prints the ratio.

Usage::

    pip install -c constraints.txt pytorch-mppi    # once (it does not touch torch)
    python benchmarks/bench_mppi.py
    python benchmarks/bench_mppi.py --reps 400 --threads 2 --json out.json
    python benchmarks/bench_mppi.py --device cuda --samples 1000 10000   # issue 26.6, on a GPU
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
import time

import numpy as np
import torch


def _require_pytorch_mppi() -> None:
    if importlib.util.find_spec("pytorch_mppi") is None:
        print("pytorch_mppi is not installed; install it with\n"
              "    pip install -c constraints.txt pytorch-mppi\n"
              "(it depends only on torch, arm-pytorch-utilities and pytorch-seed; the "
              "constraints keep the CPU torch in place)", file=sys.stderr)
        raise SystemExit(2)


def _scenes(nav_map) -> dict[str, np.ndarray]:
    """A state 5 m before the obstacle closest to the centerline, and the left spawn."""
    from torchrl_warmstart.problems.navigation.maps.geometry import road_offset

    t = nav_map.to_tensors(dtype=torch.float64)
    centers = torch.as_tensor(np.array([p.mean(0) for p in nav_map.obstacles]))
    lat, arc = road_offset(centers, t["centerline"])
    ok = arc > 15.0
    i = int(torch.where(ok, lat.abs(), torch.full_like(lat, math.inf)).argmin())
    cl = nav_map.centerline
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(cl, axis=0).T))])
    s0 = float(arc[i]) - 5.0
    j = int(np.clip(np.searchsorted(s, s0) - 1, 0, len(cl) - 2))
    f = (s0 - s[j]) / (s[j + 1] - s[j])
    p = cl[j] + f * (cl[j + 1] - cl[j])
    yaw = math.atan2(*(cl[j + 1] - cl[j])[::-1])
    return {"obstacles_ahead": np.array([p[0], p[1], yaw, 8.0]),
            "open_road": nav_map.spawn_states(v0=8.0)[0]}


def _make(args, nav_map):
    from pytorch_mppi import MPPI

    from torchrl_warmstart.problems.vehicle.dynamics import BicycleParams, bicycle_step_torch
    from torchrl_warmstart.problems.navigation.model import navigation_mppi
    from torchrl_warmstart.problems.navigation.cost import navigation_step_cost

    sigma = (0.3, 1.5)
    dev = torch.device(args.device)
    ours = navigation_mppi(horizon=args.horizon, num_samples=args.samples, iterations=1,
                      temperature=args.temperature, noise_sigma=sigma, perturbation_cost=True,
                      seed=0, device=dev)
    params, weights, v_ref, h = BicycleParams(), ours.model.weights, ours.model.v_ref, args.horizon
    g0 = h - weights.goal_steps
    ctx: dict = {}

    def dynamics(s, u, t):
        return bicycle_step_torch(s, u, params)

    def running_cost(s, u, t):
        return navigation_step_cost(s, u, ctx["local"], weights, v_ref, goal=t >= g0)

    u_max = torch.tensor(ours.u_scale, dtype=torch.float32, device=dev)
    theirs = MPPI(dynamics, running_cost, nx=4,
                  noise_sigma=torch.diag(torch.tensor(sigma, dtype=torch.float32, device=dev) ** 2),
                  num_samples=args.samples, horizon=h, lambda_=args.temperature,
                  u_min=-u_max, u_max=u_max, U_init=torch.zeros(h, 2, device=dev),
                  step_dependent_dynamics=True, device=dev)
    return ours, theirs, ctx


def _their_command(ours, theirs, ctx, query, guess_t):
    """One pytorch_mppi command from ``guess_t`` on a fresh local-map crop."""
    state, ctx["local"] = ours.prepare(query)
    theirs.U = guess_t.clone()
    theirs.command(state, shift_nominal_trajectory=False)
    if theirs.U.device.type == "cuda":  # ours.solve synchronizes; time theirs the same way
        torch.cuda.synchronize(theirs.U.device)
    return theirs.U


def check_equal(ours, theirs, ctx, query, guess_t) -> dict:
    """Identical perturbations in, identical sample costs and update out (max differences)."""
    context = ours.prepare(query)
    noise = ours.sample_noise()
    orig = theirs._sample_noise
    theirs._sample_noise = lambda shape: noise.clone()
    try:
        u_theirs = _their_command(ours, theirs, ctx, query, guess_t)
    finally:
        theirs._sample_noise = orig
    u_ours, c_ours, _ = ours.iterate(context, guess_t, noise)
    c_theirs = theirs.cost_total
    dc = float((c_ours - c_theirs).abs().max())
    # float32 costs of a few hundred differ by ~1e-4 between the two; the softmax weights move
    # by at most 2 dc / lambda relative, so the update by that times the largest perturbation
    update_tol = 1e-4 + 2.0 * dc / ours.temperature * float(noise.abs().max())
    return {"cost_max_abs_diff": dc, "update_tol": update_tol,
            "cost_max_rel_diff": float(((c_ours - c_theirs).abs()
                                        / c_theirs.abs().clamp_min(1.0)).max()),
            "update_max_abs_diff": float((u_ours - u_theirs).abs().max()),
            "cost_range": [float(c_theirs.min()), float(c_theirs.max())]}


def time_both(ours, theirs, ctx, query, guess, reps: int, block: int = 20) -> dict:
    guess_t = torch.as_tensor(guess, dtype=torch.float32, device=ours.device)
    for _ in range(10):  # warm-up
        ours.solve(query, guess)
        _their_command(ours, theirs, ctx, query, guess_t)
    t_ours, t_theirs = [], []
    while len(t_ours) < reps:
        for _ in range(block):
            t0 = time.perf_counter()
            ours.solve(query, guess)
            t_ours.append(time.perf_counter() - t0)
        for _ in range(block):
            t0 = time.perf_counter()
            _their_command(ours, theirs, ctx, query, guess_t)
            t_theirs.append(time.perf_counter() - t0)
    mo, mt = float(np.median(t_ours) * 1e3), float(np.median(t_theirs) * 1e3)
    return {"ours_ms": mo, "pytorch_mppi_ms": mt, "ratio": mo / mt, "n": len(t_ours)}


def time_portfolio(ours, query, guess, reps: int, block: int = 20) -> dict:
    """Median ms of a plain solve and of a portfolio solve (three candidates) from ``guess``."""
    from torchrl_warmstart.mpc.portfolio import PortfolioSolver

    portfolio = PortfolioSolver(ours)
    for _ in range(10):  # warm-up; from the second solve on there is a previous solution
        ours.solve(query, guess)
        portfolio.solve(query, guess)
    t_plain, t_port = [], []
    while len(t_plain) < reps:
        for solve, out in ((ours.solve, t_plain), (portfolio.solve, t_port)):
            for _ in range(block):
                t0 = time.perf_counter()
                solve(query, guess)
                out.append(time.perf_counter() - t0)
    mp, mq = float(np.median(t_plain) * 1e3), float(np.median(t_port) * 1e3)
    return {"plain_ms": mp, "portfolio_ms": mq, "ratio": mq / mp, "n": len(t_plain)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--map", default="straight_1")
    ap.add_argument("--samples", type=int, nargs="+", default=[200],
                    help="K, one or more (e.g. 1000 10000 on a GPU)")
    ap.add_argument("--device", default="cpu", help="cpu or cuda (both controllers on it)")
    ap.add_argument("--horizon", type=int, default=25)
    ap.add_argument("--temperature", type=float, default=1.0)
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    _require_pytorch_mppi()
    import pytorch_mppi

    from torchrl_warmstart.problems.navigation.maps import get_map

    torch.set_num_threads(args.threads)
    nav_map = get_map(args.map)
    report = {"torch": torch.__version__, "threads": args.threads, "device": args.device,
              "horizon": args.horizon, "map": args.map,
              "pytorch_mppi": getattr(pytorch_mppi, "__version__", "?"), "samples": {}}
    ok = True
    for k in args.samples:
        ok &= _one_k(args, k, nav_map, report["samples"].setdefault(str(k), {"scenes": {}}))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(report, f, indent=1)
    return 0 if ok else 1


def _one_k(args, k: int, nav_map, report: dict) -> bool:
    """Checks and times both controllers at ``K = k``; fills ``report``; ``True`` if they agree."""
    from torchrl_warmstart.problems.navigation.query import NavigationQuery

    args = argparse.Namespace(**{**vars(args), "samples": k})
    ours, theirs, ctx = _make(args, nav_map)
    rng = np.random.default_rng(0)
    guess = np.clip(rng.normal(0.0, [0.1, 0.5], (args.horizon, 2)), ours.u_low, ours.u_high)
    ok = True
    print(f"one MPPI iteration, K = {k}, H = {args.horizon}, map {args.map}, "
          f"torch {torch.__version__}, {args.threads} thread(s), device {args.device}")
    for name, state in _scenes(nav_map).items():
        q = NavigationQuery.from_map(nav_map, state)
        eq = check_equal(ours, theirs, ctx, q, torch.as_tensor(guess, dtype=torch.float32,
                                                                device=ours.device))
        same = eq["cost_max_rel_diff"] < 1e-4 and eq["update_max_abs_diff"] <= eq["update_tol"]
        ok &= same
        tm = time_both(ours, theirs, ctx, q, guess, args.reps)
        tp = time_portfolio(ours, q, guess, args.reps)
        report["scenes"][name] = {"check": eq, "timing": tm, "portfolio": tp,
                                  "local_obstacles": int(ours.prepare(q)[1]["obstacles"].shape[0])}
        print(f"\n== {name} ({report['scenes'][name]['local_obstacles']} obstacles in reach) ==")
        print(f"same costs on identical perturbations: {'yes' if same else 'NO'} "
              f"(max rel diff {eq['cost_max_rel_diff']:.2e}, update max diff "
              f"{eq['update_max_abs_diff']:.2e} of {eq['update_tol']:.1e} allowed, costs "
              f"{eq['cost_range'][0]:.1f}.."
              f"{eq['cost_range'][1]:.1f})")
        print(f"ours          {tm['ours_ms']:7.3f} ms per command")
        print(f"pytorch_mppi  {tm['pytorch_mppi_ms']:7.3f} ms per command")
        print(f"ratio         {tm['ratio']:7.3f}  (target <= 0.333)")
        print(f"portfolio     {tp['portfolio_ms']:7.3f} ms vs plain {tp['plain_ms']:.3f} ms "
              f"(x{tp['ratio']:.2f}, three candidates)")
    return ok


if __name__ == "__main__":
    sys.exit(main())
