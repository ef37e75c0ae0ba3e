"""Why a cloned start does not swing the pendulum up: the expert's plan at the hanging state
is two-valued, and a start regressed by MSE averages the two.

At the hanging state (``theta = 0``, ``theta_dot`` only the plant's noise) a swing-up may
pump either way first; MPPI's expert picks a side by its samples. This script measures,
for a trained policy (a ``train +exp=pendulum`` checkpoint):

1. **the expert's two modes**: the expert (the problem's ``make_expert``) solved at the
   hanging state with ``--states`` noise draws and expert seeds: the share of plans whose
   first 10 torques push positive, and the mean |first-10 torque| of each side;
2. **the cloned guess there**: the policy's first-10 mean torque at the same states, against
   the expert's per-mode magnitude (a guess near 0 is the average of the two modes);
3. **closed loop** at the evaluation's K (scenes ``default``, ``heavy``, ``long``, seeds
   0-2, starting hanging at rest): swung up, steps, and for the first 60 steps the guess's
   mean |first-10 torque| and how often its sign flips from one step to the next, for
   zeros, previous and learned.

Usage::

    python benchmarks/diagnose_pendulum_start.py --checkpoint runs/pendulum/no_rl/seed0/policy.pt
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np
import torch
from tensordict import TensorDict


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", required=True, help="a policy checkpoint (a run directory's policy.pt)")
    ap.add_argument("--states", type=int, default=64, help="hanging states for the expert")
    ap.add_argument("--cap", type=int, default=128, help="MPPI samples K in closed loop")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)

    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.config.warmstarts import load_learned, make_warmstart
    from torchrl_warmstart.problems import make_problem
    from torchrl_warmstart.problems.runner import rollout_episode
    from torchrl_warmstart.problems.state_space.model import StateSpaceQuery

    problem = make_problem(load_group("env", "pendulum"), load_group("solver", "pendulum_mppi"),
                           load_group("expert", "pendulum_mppi"))
    policy = load_learned(args.checkpoint)
    scene = problem.load_scenes(["default"])[0]
    env = problem.make_env([scene], seed=0)
    noise = float(problem.env_cfg["noise_std"])
    h, m = env.action_spec.shape[-2:]
    rng = np.random.default_rng(0)
    out: dict = {"checkpoint": args.checkpoint}

    # 1-2: the expert's modes and the cloned guess at the hanging state
    first, guess10 = [], []
    for i in range(args.states):
        x = np.array([0.0, rng.normal(0.0, noise)])
        expert = problem.make_expert(seed=i)
        res = expert.solve(StateSpaceQuery(x.copy(), scene), np.zeros((h, m)))
        first.append(float(np.mean(res.solution[:10, 0])))
        obs = torch.tensor([np.cos(x[0]), np.sin(x[0]), x[1], 0.0], dtype=torch.float32)
        g = policy(TensorDict({"observation": obs}, []))["action"].detach().numpy()
        guess10.append(float(np.mean(g[:10, 0])))
    first, guess10 = np.array(first), np.array(guess10)
    pos = first > 0
    out["expert"] = {"states": args.states, "share_positive": float(pos.mean()),
                     "mean_first10_positive": float(first[pos].mean()) if pos.any() else None,
                     "mean_first10_negative": float(first[~pos].mean()) if (~pos).any() else None,
                     "mean_abs_first10": float(np.abs(first).mean())}
    out["learned_guess"] = {"mean_first10": float(guess10.mean()),
                            "mean_abs_first10": float(np.abs(guess10).mean())}

    # 3: closed loop
    rows = []
    for name in ("zeros", "previous", "learned"):
        start = policy if name == "learned" else make_warmstart(name, int(h), control_dim=int(m))
        for sc in ("default", "heavy", "long"):
            for seed in args.seeds:
                e = problem.make_env(problem.load_scenes([sc]), seed=seed,
                                     solver=problem.make_solver(budget=args.cap, seed=seed))
                problem.begin_episode(e, seed, 0)
                torch.manual_seed(seed)
                ro = rollout_episode(e, start)
                g = ro["action"][:60, :10, 0].mean(-1).numpy()
                flips = float(np.mean(np.sign(g[1:]) != np.sign(g[:-1]))) if len(g) > 1 else 0.0
                last = ro[-1]["next"]
                rows.append({"start": name, "scene": sc, "seed": seed,
                             "swung_up": bool(last[problem.success_key]),
                             "steps": int(ro.batch_size[0]),
                             "guess_abs_first10_60": float(np.abs(g).mean()),
                             "guess_sign_flips_60": flips})
    out["closed_loop"] = rows
    ex = out["expert"]
    sides = ", ".join(f"{ex[k]:+.2f} ({side} side)" for k, side in
                      (("mean_first10_positive", "positive"), ("mean_first10_negative", "negative"))
                      if ex[k] is not None)
    print(f"expert at the hanging state ({args.states} noise draws x expert seeds): "
          f"{100 * ex['share_positive']:.0f}% of plans pump positive first; mean first-10 "
          f"torque {sides}; mean |.| {ex['mean_abs_first10']:.3f} N m")
    print(f"learned guess there: mean first-10 torque {out['learned_guess']['mean_first10']:.3f}, "
          f"mean |.| {out['learned_guess']['mean_abs_first10']:.3f} N m")
    # steps to upright: the episode's steps less the hold (an episode that never swings up
    # counts its full length: it is the worse of any pair)
    hold = int(problem.env_cfg["hold_steps"])
    for r in rows:
        r["steps_to_upright"] = r["steps"] - hold if r["swung_up"] else r["steps"]
    print(f"\n{'start':10s}{'swung up':>10s}{'steps':>8s}{'to upright':>12s}{'|guess| 60':>12s}"
          f"{'sign flips 60':>15s}")
    for name in ("zeros", "previous", "learned"):
        r = [x for x in rows if x["start"] == name]
        print(f"{name:10s}{sum(x['swung_up'] for x in r):>6d}/{len(r):<3d}"
              f"{np.mean([x['steps'] for x in r]):8.1f}"
              f"{np.mean([x['steps_to_upright'] for x in r]):12.1f}"
              f"{np.mean([x['guess_abs_first10_60'] for x in r]):12.3f}"
              f"{np.mean([x['guess_sign_flips_60'] for x in r]):15.2f}")
    from torchrl_warmstart.report.stats import paired_wilcoxon

    key = lambda x: (x["scene"], x["seed"])  # noqa: E731
    prev = {key(x): x["steps_to_upright"] for x in rows if x["start"] == "previous"}
    learned = [x for x in rows if x["start"] == "learned"]
    a = [x["steps_to_upright"] for x in learned]
    b = [prev[key(x)] for x in learned]
    test = paired_wilcoxon(a, b)
    out["learned_vs_previous"] = {"ratio": float(np.mean(a) / np.mean(b)), **test}
    print(f"learned / previous, steps to upright: {np.mean(a) / np.mean(b):.3f}x over "
          f"{test['n']} (scene, seed) pairs, Wilcoxon p = {test['p']:.3g}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
