"""One benchmark for the deployed step: this checkout against a baseline revision, side by side.

For each revision (the baseline is checked out into a temporary worktree and measured by
this same script in a subprocess; the rounds alternate so that both see the same load)
it measures, on zero-shot tracks (default Nuerburgring and BrandsHatch, closed loop from
rest, the env's noise, the shipped ``pretrained:f1_cobyla`` policy, the default solver):

- the deployed controller's step (:class:`~torchrl_warmstart.mpc.controller.WarmStartedMPC`
  ``ctrl(state)`` with the problem's io; thread CPU time, median per step) and its split: the
  policy, the solve, and the rest (observation, query, the controller's own work), for
  ``learned@1``,
  ``learned@5``, ``previous@25``, ``previous@100``, ``zeros@100`` and
  ``learned+portfolio@100``, with the ratio of each to ``previous@100``;
- the loops the library runs around a step (wall per step, and overhead = wall - solve -
  policy): TorchRL's ``env.rollout``, the lean rollout (same records), TorchRL's
  ``env.rollout`` of a batched env (``Problem.make_batched_env``, B = 8 and 32 plants: wall
  per vehicle-step, and its ratio to the controller's step and loop) and the
  controller-driven episode that ``evaluate``/``frontier`` use (new revisions only);
- the numpy policy alone;
- fine-tuning frames/s (``+exp=f1_cobyla``, one worker, a short run) and its split.

Only absolute figures from a quiet machine (load < 1.5) mean anything; the ratios are
measured in one run.

Usage::

    python benchmarks/bench_step.py                          # baseline 05875f2 vs this checkout
    python benchmarks/bench_step.py --no-baseline --frames 0
    python benchmarks/bench_step.py --baseline HEAD~3 --steps 1500 --rounds 3
    python benchmarks/bench_step.py --no-baseline --frames 0 --evaluate   # + evaluate's ratios
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: main before the deployed-step work
DEFAULT_BASELINE = "05875f2"
#: plants per batched TorchRL env (``Problem.make_batched_env``)
BATCHES = (8, 32)
METHODS = ("learned@1", "learned@5", "previous@25", "previous@100", "zeros@100",
           "learned+portfolio@100")


# ---------------------------------------------------------------------- measurement
def _controller(problem, learned, track, spec: str, steps: int) -> dict:
    """Closed loop of the deployed controller on a numpy plant (the env's model and noise)."""
    import numpy as np

    from torchrl_warmstart.mpc.controller import WarmStartedMPC
    from torchrl_warmstart.mpc.portfolio import with_portfolio
    from torchrl_warmstart.problems.path_tracking.io import PathTrackingIO
    from torchrl_warmstart.problems.vehicle.dynamics import bicycle_step_np

    method, _, cap = spec.partition("@")
    solver = problem.make_solver(budget=int(cap))
    if method.endswith("+portfolio"):
        solver = with_portfolio(solver, ["guess", "previous"])
    ws = learned.guess if method.startswith("learned") else method
    e = problem.env_cfg
    io = PathTrackingIO(int(e["lookahead_points"]), float(e["lookahead_spacing"]))
    ctrl = WarmStartedMPC(solver, ws, io=io)
    params = problem.make_plant([track], seed=0).params
    rng = np.random.default_rng(0)
    ctrl.reset(track)
    pose = track.pose_at(0.0)
    x = np.array([pose[0], pose[1], pose[2], 0.0])
    u = np.zeros(2)
    # the step's thread CPU time: on a shared VM a wall clock also counts the time the
    # thread waited for a core (the policy and solve shares are the controller's own clocks)
    clock = time.thread_time if hasattr(time, "thread_time") else time.perf_counter
    wall, pol, solve, evals = (np.empty(steps) for _ in range(4))
    for i in range(steps):
        t0 = clock()
        out = ctrl(x, u)
        wall[i] = clock() - t0
        pol[i] = ctrl.policy_time
        solve[i] = ctrl.last_result.solve_time
        evals[i] = ctrl.last_result.n_evals
        u = np.asarray(out, dtype=np.float32).astype(np.float64)
        x = bicycle_step_np(x, u, params, rng)
    w, p, s = (1e6 * float(np.median(a)) for a in (wall, pol, solve))
    return {"wall_us": w, "policy_us": p, "solve_us": s, "rest_us": w - p - s,
            "evals": float(evals.mean())}


def _loops(problem, learned, track, steps: int) -> dict:
    """Wall per step of the library's loops around a step, and their overhead."""
    import numpy as np
    import torch

    from torchrl_warmstart.config.warmstarts import make_warmstart
    from torchrl_warmstart.problems import runner

    out = {}
    for spec in ("learned@1", "previous@100"):
        method, _, cap = spec.partition("@")
        policy = learned if method == "learned" else make_warmstart(method, 25, control_dim=2)
        has_lean = hasattr(runner, "lean_rollout")
        modes = {"torchrl": {"lean": False} if has_lean else {}}
        if has_lean:
            modes["lean"] = {"lean": True}
        for mode, kw in modes.items():
            env = problem.make_env([track], seed=0, solver=problem.make_solver(budget=int(cap)))
            runner.rollout_episode(env, policy, 20, **kw)  # warm up
            env.set_seed(0)
            torch.manual_seed(0)
            t0 = time.perf_counter()
            ro = runner.rollout_episode(env, policy, steps, **kw)
            n = ro.batch_size[0]
            w = (time.perf_counter() - t0) / n
            s = float(ro.get(("next", "mpc", "solve_time")).double().mean())
            p = float(ro.get("policy_time").double().mean())
            out[f"{mode} {spec}"] = {"wall_us": 1e6 * w, "overhead_us": 1e6 * (w - s - p)}
        if hasattr(problem, "make_batched_env") and spec == "learned@1":
            # B plants behind one TorchRL env: its per-step cost paid once per B vehicle-steps
            for b in BATCHES:
                env = problem.make_batched_env([track], b, seed=0,
                                               solver=problem.make_solver(budget=int(cap)))
                env.rollout(5, policy, break_when_any_done=False)  # warm up
                runner.settle_heap()
                t_steps = max(steps * 4 // b, 50)
                t0 = time.perf_counter()
                env.rollout(t_steps, policy, break_when_any_done=False)
                w = (time.perf_counter() - t0) / (t_steps * b)
                out[f"torchrl batched x{b} {spec}"] = {"wall_us": 1e6 * w}
        if hasattr(problem, "controller_episode"):
            env = problem.make_env([track], seed=0, solver=problem.make_solver(budget=int(cap)))
            # warm up (and the first episode's settle_heap, a full collection, outside the
            # timed one)
            runner.run_episode(problem, env, policy, 0, max_steps=20)
            env.set_seed(0)
            t0 = time.perf_counter()
            ep = runner.run_episode(problem, env, policy, 0, max_steps=steps)
            w = (time.perf_counter() - t0) / ep.steps
            step = float(np.mean(ep.records.get("step_time", ep.records["solve_time"])))
            out[f"controller loop {spec}"] = {"wall_us": 1e6 * w,
                                              "overhead_us": 1e6 * (w - step)}
    return out


sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_controller import _best, _finetune  # noqa: E402  (the same run and merge rules)


def measure(args) -> dict:
    import numpy as np
    import torch

    torch.set_num_threads(1)
    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.config.warmstarts import load_learned
    from torchrl_warmstart.learning.fast_policy import NumpyWarmStart
    from torchrl_warmstart.problems import make_problem

    problem = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"),
                           load_group("expert", "cobyla"))
    learned = NumpyWarmStart(load_learned("pretrained:f1_cobyla"))
    out: dict = {"load": os.getloadavg()}
    obs = np.random.default_rng(0).normal(0, 1, learned._mean.shape[0]).astype(np.float32)
    times = []
    for _ in range(2000):
        t0 = time.perf_counter()
        learned.guess(obs)
        times.append(time.perf_counter() - t0)
    out["policy_alone_us"] = 1e6 * float(np.median(times[200:]))
    tracks = problem.load_scenes(args.tracks)
    for spec in METHODS:
        rows = [_controller(problem, learned, t, spec, args.steps) for t in tracks]
        out[spec] = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
    out["loops"] = _loops(problem, learned, tracks[0], min(args.steps, 600))
    if args.frames > 0:
        out["finetune"] = _finetune(args.frames)
    out["load_end"] = os.getloadavg()
    return out


def evaluate_ratios(tracks: list[str]) -> dict:
    """What ``evaluate`` prints for the same steps: full laps from rest on ``tracks``, the
    shipped policy, the default solver, seed 0; mean ``step ms`` per method and cap, and each
    one's ratio to previous@100 (the benchmark's ratios should agree within 20%)."""
    import numpy as np

    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.evaluate import evaluate

    caps = sorted({int(s.partition("@")[2]) for s in METHODS})
    cfg = {"env": load_group("env", "f1tenth"), "solver": load_group("solver", "cobyla"),
           "scenes": list(tracks), "methods": ["learned", "previous", "zeros"], "caps": caps,
           "seeds": [0], "checkpoint": "pretrained:f1_cobyla", "progress_bar": False,
           "save_records": False, "verdict": False}
    with tempfile.TemporaryDirectory(prefix="bench_step_eval_") as tmp:
        summary = evaluate(cfg, tmp)
    out: dict = {}
    for spec in METHODS:
        if "+" in spec:  # the portfolio is a solver option, not an evaluate method
            continue
        method, _, cap = spec.partition("@")
        rows = [a for a in summary["aggregate"] if a["method"] == method and int(a["cap"]) == int(cap)]
        out[spec] = float(np.mean([a["solve_time_ms_mean"] for a in rows]))
    base = out["previous@100"]
    return {spec: {"ms": ms, "ratio": ms / base} for spec, ms in out.items()}


# ---------------------------------------------------------------------- driver
def _run(root: Path, args) -> dict:
    env = dict(os.environ, PYTHONPATH=str(root), OMP_NUM_THREADS="1")
    cmd = [sys.executable, str(Path(__file__).resolve()), "--measure", "--steps", str(args.steps),
           "--frames", str(args.frames), "--tracks", *args.tracks]
    res = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"measurement in {root} failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def _rows(r: dict) -> list[tuple[str, float]]:
    rows = []
    base = r["previous@100"]["wall_us"]
    for spec in METHODS:
        x = r[spec]
        rows += [(f"step {spec}: controller step (us)", x["wall_us"]),
                 (f"step {spec}:   policy (us)", x["policy_us"]),
                 (f"step {spec}:   solve (us)", x["solve_us"]),
                 (f"step {spec}:   observation + query + rest (us)", x["rest_us"]),
                 (f"step {spec}:   evaluations per step", x["evals"]),
                 (f"step {spec}: / previous@100 (x)", x["wall_us"] / base)]
    rows.append(("numpy policy alone (us)", r["policy_alone_us"]))
    ctrl_loop = r["loops"].get("controller loop learned@1", {}).get("wall_us")
    for name, x in r["loops"].items():
        if "batched" in name:
            rows.append((f"loop {name}: wall per vehicle-step (us)", x["wall_us"]))
            if ctrl_loop:
                rows.append((f"loop {name}: / controller loop (x)", x["wall_us"] / ctrl_loop))
            rows.append((f"loop {name}: / controller step (x)",
                         x["wall_us"] / r["learned@1"]["wall_us"]))
            continue
        rows += [(f"loop {name}: wall per step (us)", x["wall_us"]),
                 (f"loop {name}: overhead per step (us)", x["overhead_us"])]
    f = r.get("finetune")
    if f:
        rows += [("fine-tuning frames/s (1 worker)", f["frames_per_s"]),
                 ("fine-tuning: collection ms per frame", f["collect_ms_per_frame"]),
                 ("fine-tuning: updates ms per frame", f["update_ms_per_frame"])]
    return rows


def _print(results: dict[str, dict]) -> None:
    names = list(results)
    table = {n: dict(_rows(r)) for n, r in results.items()}
    keys = list(dict.fromkeys(k for n in names for k in table[n]))
    head = f"{'':56s}" + "".join(f"{n:>11s}" for n in names)
    if len(names) == 2:
        head += f"{'old/new':>9s}"
    print(head)
    for k in keys:
        vals = [table[n].get(k, float("nan")) for n in names]
        line = f"{k:56s}" + "".join(f"{v:11.3f}" if abs(v) < 10 else f"{v:11.1f}" for v in vals)
        if len(names) == 2 and vals[0] == vals[0] and vals[1] == vals[1] and vals[1] \
                and "(x)" not in k and "evaluations" not in k:
            line += f"{(vals[1] / vals[0] if '/s' in k else vals[0] / vals[1]):9.2f}"
        print(line)
    for n, r in results.items():
        print(f"{n}: load average at start {r['load'][0]:.2f}, at end {r['load_end'][0]:.2f}")
    print("old/new: > 1 is better for the new revision (new/old for rates); each metric is "
          "the best of the rounds; 'rest' = observation + query + the controller's own work")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--baseline", default=DEFAULT_BASELINE, help="git revision to compare with")
    p.add_argument("--no-baseline", action="store_true", help="measure this checkout only")
    p.add_argument("--steps", type=int, default=800, help="closed-loop steps per method and track")
    p.add_argument("--tracks", nargs="+", default=["Nuerburgring", "BrandsHatch"])
    p.add_argument("--frames", type=int, default=500, help="fine-tuning frames (0: skip)")
    p.add_argument("--rounds", type=int, default=2, help="alternating measurements per revision")
    p.add_argument("--json", default=None, help="also write the results here")
    p.add_argument("--evaluate", action="store_true",
                   help="also run `evaluate` on the same tracks (this checkout) and compare its "
                        "printed step ms ratios with the benchmark's")
    p.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.measure:
        print(json.dumps(measure(args)))
        return 0
    results: dict[str, dict] = {}
    print(f"load average {os.getloadavg()[0]:.2f} (absolute figures need < 1.5)", flush=True)
    with tempfile.TemporaryDirectory(prefix="bench_step_") as tmp:
        wt = Path(tmp) / "old"
        if not args.no_baseline:
            subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(wt),
                            args.baseline], check=True, capture_output=True)
        try:
            for i in range(args.rounds):
                for name, root in ((("old", wt),) if not args.no_baseline else ()) + (("new", REPO),):
                    r = _run(root, args)
                    results[name] = _best(results[name], r) if name in results else r
                print(f"round {i + 1}/{args.rounds} done (load {os.getloadavg()[0]:.2f})",
                      file=sys.stderr, flush=True)
        finally:
            if not args.no_baseline:
                subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(wt)],
                               capture_output=True)
    _print({k: results[k] for k in ("old", "new") if k in results})
    if args.evaluate:
        ev = evaluate_ratios(args.tracks)
        new = results["new"]
        base = new["previous@100"]["wall_us"]
        print(f"\n{'evaluate vs this benchmark':30s}{'eval ms':>9s}{'eval ratio':>12s}"
              f"{'bench ratio':>13s}{'agreement':>11s}")
        for spec, e in ev.items():
            bench = new[spec]["wall_us"] / base
            print(f"{spec:30s}{e['ms']:9.3f}{e['ratio']:12.3f}{bench:13.3f}"
                  f"{e['ratio'] / bench:11.2f}")
        print("agreement = evaluate's ratio / the benchmark's (target: within 0.8-1.2); evaluate "
              "times wall clock means over whole laps, the benchmark thread-CPU medians")
        results["evaluate"] = ev
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
