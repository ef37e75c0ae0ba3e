"""How far each start is from the plan COBYLA converges to from it: the ``converge`` rule's ``rhobeg``.

A cap-100 previous-solution MPC (the configured problem, the ``cost`` rule) drives
``--max-steps`` steps from rest on each TRAINING track; at ``--states`` of its steps each
start's guess (zeros, the shifted previous solution, a learned policy) is solved to
convergence (cap 400, rhoend 1e-3, no early stop, rhobeg of the solver group) and the
distance between the guess and the converged plan is measured in the solver's scaled
move-blocking knots (RMS and max norm). The median max-norm distance is the start's
``rhobeg_by_start`` in ``conf/solver/stop/converge.yaml``.

Usage::

    python benchmarks/bench_start_distance.py --tracks Zandvoort Hockenheim generated_0
    python benchmarks/bench_start_distance.py --checkpoint runs/.../policy.pt
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def main(argv=None) -> int:
    import torch
    from omegaconf import OmegaConf

    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.learning.fast_policy import NumpyWarmStart
    from torchrl_warmstart.mpc.warmstart import shift_plan
    from torchrl_warmstart.problems import make_problem
    from torchrl_warmstart.problems.path_tracking.value import query_observation
    from torchrl_warmstart.problems.path_tracking.tracks.catalog import ZERO_SHOT_TRACKS
    from torchrl_warmstart.config.warmstarts import load_learned

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tracks", nargs="+", default=["Zandvoort", "Hockenheim", "generated_0"])
    ap.add_argument("--states", type=int, default=40, help="states per track")
    ap.add_argument("--max-steps", type=int, default=1500)
    ap.add_argument("--checkpoint", default="pretrained:f1_cobyla")
    args = ap.parse_args(argv)
    if any(t in ZERO_SHOT_TRACKS for t in args.tracks):
        raise SystemExit("measure on TRAINING tracks only")
    torch.set_num_threads(1)
    solver_cfg = OmegaConf.to_container(load_group("solver", "cobyla"), resolve=True)
    solver_cfg["stop"] = OmegaConf.to_container(load_group("solver/stop", "cost"), resolve=True)
    problem = make_problem(load_group("env", "f1tenth"), solver_cfg, load_group("expert", "cobyla"))
    driver = problem.make_solver(budget=100)
    longsolver = problem.make_solver(budget=400, stop={"rule": "none"}, rhoend=1e-3)
    blk, scale = longsolver.blocking, longsolver.u_scale
    policy = NumpyWarmStart(load_learned(args.checkpoint)) if args.checkpoint else None
    e = problem.env_cfg
    out: dict[str, list] = {"zeros": [], "previous": [], "learned": []}
    for name in args.tracks:
        track = problem.load_scenes([name])[0]
        env = problem.make_plant([track], seed=0, max_steps=args.max_steps)
        td = env.reset()
        guess = np.zeros((driver.horizon, driver.control_dim))
        visited = []
        while True:
            q = env.mpc_query()
            visited.append((q, guess.copy()))
            res = driver.solve(q, guess)
            guess = shift_plan(res.solution)
            td.set("action", torch.as_tensor(res.solution[0], dtype=torch.float32))
            td = env.step(td)["next"]
            if bool(td["done"]):
                break
        for i in np.linspace(min(50, len(visited) - 1), len(visited) - 1, args.states).astype(int):
            q, prev = visited[i]
            starts = {"zeros": np.zeros_like(prev), "previous": prev}
            if policy is not None:
                obs = query_observation(q, int(e["lookahead_points"]), float(e["lookahead_spacing"]))
                starts["learned"] = policy.forward_numpy(obs[None])[0].astype(np.float64)
            for m, g in starts.items():
                z = blk.project((np.clip(g, -scale, scale) / scale).ravel())
                zs = blk.project((longsolver.solve(q, g).solution / scale).ravel())
                out[m].append([np.sqrt(np.mean((z - zs) ** 2)), np.max(np.abs(z - zs))])
        print(f"{name}: {len(visited)} steps driven", flush=True)
    for m, v in out.items():
        if not v:
            continue
        v = np.asarray(v)
        print(f"{m:9s} n {len(v)}  rms median {np.median(v[:, 0]):.4f} q75 {np.quantile(v[:, 0], .75):.4f}"
              f" | max-norm median {np.median(v[:, 1]):.4f} q75 {np.quantile(v[:, 1], .75):.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
