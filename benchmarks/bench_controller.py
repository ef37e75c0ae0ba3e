"""The cost of a control step outside the optimizer, old path vs new, side by side.

Measures, for the code of this checkout (``new``) and of a baseline git revision
(``old``, default: the main commit before the lean-controller work) checked out into a
temporary worktree and measured by this same script in a subprocess:

- solver fixed cost per solve: time of a 1-evaluation solve minus one kernel call, for
  the COBYLA backends ``scipy_fortran`` and ``nlopt`` (path tracking, Zandvoort, move
  blocking as configured) and MPPI at K = 200 (navigation, curved_2: the solve minus one
  batched evaluation of its K plans);
- time per evaluation (COBYLA: (t(100-eval solve) - t(1-eval solve)) / 99; MPPI: the
  batched evaluation / K);
- a solve whose guess meets the stop rule at once (1 evaluation), alone and with the
  policy's inference;
- the policy per step: the numpy policy alone, and inside the TorchRL loop
  (``policy_time`` of an evaluation rollout);
- env overhead per step: wall per step minus solve and policy, for an evaluation rollout
  (previous start and the learned start, cap 100), and (new) for the deployable
  :class:`~torchrl_warmstart.mpc.controller.WarmStartedMPC` on the same states; a
  profile splits the rollout's overhead into TorchRL/tensordict/torch and ours;
- fine-tuning frames/s (``+exp=f1_cobyla``, 1 worker, a short run).

Timings on a shared machine are noisy: read the ratios (both paths run back to back in
one invocation), and note the load printed with them.

Usage::

    python benchmarks/bench_controller.py                   # old (894264e) vs new
    python benchmarks/bench_controller.py --baseline main --steps 300 --frames 500
    python benchmarks/bench_controller.py --no-baseline     # this checkout only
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
DEFAULT_BASELINE = "894264e"


# ---------------------------------------------------------------------- measurement
def _mod(*names: str):
    """The first importable of ``names`` (the layout moved modules; the baseline revision
    may have the old paths)."""
    import importlib

    for name in names:
        try:
            return importlib.import_module(name)
        except ImportError:
            continue
    raise ImportError(f"none of {names} is importable")


def _median_time(fn, reps: int) -> float:
    import numpy as np

    times = np.empty(reps)
    for i in range(reps):
        t0 = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - t0
    return float(np.median(times))


def _queries(problem, track, n: int):
    import numpy as np

    PathTrackingQuery = _mod("torchrl_warmstart.problems.path_tracking.query",
                             "torchrl_warmstart.mpc.problem").PathTrackingQuery

    rng = np.random.default_rng(0)
    out = []
    for s in np.linspace(0.0, track.length, n, endpoint=False):
        state = np.r_[track.pose_at(s) + rng.normal(0.0, [0.05, 0.05, 0.02]), 8.0]
        out.append(PathTrackingQuery(track, state, np.zeros(2), track.frame(state).segment))
    return out


def _cobyla(problem, track, backend: str, reps: int) -> dict:
    import numpy as np

    queries = _queries(problem, track, 16)
    zero = np.zeros((problem.make_solver().horizon, 2))
    one = problem.make_solver(budget=1, backend=backend, stop={"rule": "none"})
    full = problem.make_solver(budget=100, backend=backend, stop={"rule": "none"})
    rule = problem.make_solver(budget=100, backend=backend)

    def kernel_time(q):
        kernel, args = one.objective.bind(q)
        z = (zero / one.u_scale).ravel()
        if one.blocking is not None:
            kernel, args = one.blocking.bind(kernel, args)
            z = one.blocking.project(z)
        kernel(z, *args)
        n = 50
        t0 = time.perf_counter()
        for _ in range(n):
            kernel(z, *args)
        return (time.perf_counter() - t0) / n

    t_kernel = float(np.median([kernel_time(q) for q in queries]))
    for s in (one, full, rule):  # warm up (numba, backend objects)
        s.solve(queries[0], zero)
    t1 = float(np.median([_median_time(lambda q=q: one.solve(q, zero), reps) for q in queries]))
    res = [full.solve(q, zero) for q in queries]
    n_full = float(np.mean([r.n_evals for r in res]))
    t100 = float(np.median([_median_time(lambda q=q: full.solve(q, zero), max(3, reps // 10))
                            for q in queries]))
    # guesses that meet the stop rule at once: the capped solutions, where they do
    good = [(q, r.solution) for q, r in zip(queries, res)
            if rule.solve(q, r.solution).n_evals == 1]
    t_once = float(np.median([_median_time(lambda q=q, g=g: rule.solve(q, g), reps)
                              for q, g in good])) if good else float("nan")
    return {"kernel_us": 1e6 * t_kernel, "solve_1_us": 1e6 * t1,
            "fixed_us": 1e6 * (t1 - t_kernel), "per_eval_us": 1e6 * (t100 - t1) / (n_full - 1),
            "evals_full": n_full, "solve_at_once_us": 1e6 * t_once, "at_once_states": len(good)}


def _mppi(reps: int) -> dict:
    import numpy as np

    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.problems import make_problem

    nav = make_problem(load_group("env", "nav"), load_group("solver", "mppi"))
    solver = nav.make_solver(budget=200, seed=0, device="cpu")
    env = nav.make_env(nav.load_scenes(["curved_2"]), seed=0, solver=solver)
    env.reset()
    query = env.base_env.mpc_query()
    guess = np.zeros((solver.horizon, 2))
    plans = np.zeros((solver.num_samples, solver.horizon, 2))
    solver.solve(query, guess)
    solver.evaluate_plans(query, plans)
    t_solve = _median_time(lambda: solver.solve(query, guess), reps)
    t_eval = _median_time(lambda: solver.evaluate_plans(query, plans), reps)
    return {"K": solver.num_samples, "solve_us": 1e6 * t_solve, "batched_eval_us": 1e6 * t_eval,
            "fixed_us": 1e6 * (t_solve - t_eval), "per_eval_us": 1e6 * t_eval / solver.num_samples}


def _classify(filename: str) -> str:
    f = filename.replace("\\", "/")
    for key in ("torchrl_warmstart", "tensordict", "torchrl", "torch", "numpy"):
        if f"/{key}/" in f:
            return key
    return "other"


def _profile_split(env, policy, steps: int) -> dict:
    """Shares of the rollout's non-solve, non-policy time by package (profiled)."""
    import cProfile
    import pstats

    rollout_episode = _mod("torchrl_warmstart.problems.runner",
                           "torchrl_warmstart.runner").rollout_episode

    prof = cProfile.Profile()
    env.set_seed(0)
    prof.enable()
    rollout_episode(env, policy, steps)
    prof.disable()
    st = pstats.Stats(prof).stats
    inner = {"solve", "forward_numpy", "guess", "forward"}  # subtracted below via cumtime
    solve_ct = sum(v[3] for k, v in st.items() if k[2] == "solve" and "mpc" in k[0]
                   and "controller" not in k[0] and "portfolio" not in k[0])
    policy_ct = sum(v[3] for k, v in st.items() if k[2] == "forward"
                    and ("fast_policy" in k[0] or "warmstart.py" in k[0]))
    shares: dict[str, float] = {}
    solver_files = ("mpc/cobyla.py", "mpc/blocking.py", "mpc/costs.py", "mpc/solver.py",
                    "mpc/stop.py", "fast_policy.py", "mpc/warmstart.py")
    for (fname, _line, func), (_cc, _nc, tt, _ct, callers) in st.items():
        if any(s in fname for s in solver_files):
            continue
        if fname == "~":  # a builtin: charge it to its callers' packages
            total = sum(c[2] for c in callers.values()) or 1.0
            for cf, c in callers.items():
                if any(s in cf[0] for s in solver_files):
                    continue
                key = _classify(cf[0])
                shares[key] = shares.get(key, 0.0) + tt * c[2] / total
            continue
        key = _classify(fname)
        shares[key] = shares.get(key, 0.0) + tt
    total = sum(shares.values()) or 1.0
    del inner, solve_ct, policy_ct
    return {k: v / total for k, v in sorted(shares.items())}


def _loop(problem, track, steps: int, reps_policy: int) -> dict:
    import numpy as np
    import torch

    from torchrl_warmstart.learning.fast_policy import NumpyWarmStart

    rollout_episode = _mod("torchrl_warmstart.problems.runner",
                           "torchrl_warmstart.runner").rollout_episode
    ws = _mod("torchrl_warmstart.config.warmstarts", "torchrl_warmstart.warmstarts")
    load_learned, make_warmstart = ws.load_learned, ws.make_warmstart

    learned = load_learned("pretrained:f1_cobyla")
    fast = NumpyWarmStart(learned)
    out: dict = {}
    obs = np.random.default_rng(0).normal(0, 1, fast._mean.shape[0]).astype(np.float32)
    fast.forward_numpy(obs)
    out["policy_alone_us"] = 1e6 * _median_time(lambda: fast.forward_numpy(obs), reps_policy)
    solver = problem.make_solver(budget=100)
    env = problem.make_env([track], seed=0, solver=solver)
    for method in ("previous", "learned"):
        policy = fast if method == "learned" else make_warmstart(method, solver.horizon,
                                                                 control_dim=2)
        env.set_seed(0)
        rollout_episode(env, policy, 20)  # warm up
        env.set_seed(0)
        torch.manual_seed(0)
        t0 = time.perf_counter()
        ro = rollout_episode(env, policy, steps)
        wall = (time.perf_counter() - t0) / ro.batch_size[0]
        solve = float(ro.get(("next", "mpc", "solve_time")).double().mean())
        pol = float(ro.get("policy_time").double().mean())
        out[method] = {"steps": int(ro.batch_size[0]), "wall_us": 1e6 * wall,
                       "solve_us": 1e6 * solve, "policy_us": 1e6 * pol,
                       "overhead_us": 1e6 * (wall - solve - pol),
                       "evals": float(ro.get(("next", "mpc", "n_evals")).double().mean())}
        if method == "learned":
            out["states"] = (ro.get("state").double().numpy(),
                             ro.get(("next", "mpc", "solution"))[:, 0].double().numpy())
    policy = make_warmstart("previous", solver.horizon, control_dim=2)
    out["previous"]["split"] = _profile_split(env, policy, min(steps, 200))
    return out


def _controller(problem, track, states, controls, reps: int) -> dict | None:
    """The deployable controller on the rollout's states (new code only)."""
    import numpy as np

    try:
        PathTrackingIO = _mod("torchrl_warmstart.problems.path_tracking.io",
                              "torchrl_warmstart.envs.path_tracking_obs").PathTrackingIO
        from torchrl_warmstart.mpc.controller import WarmStartedMPC
    except ImportError:
        return None
    from torchrl_warmstart.learning.fast_policy import NumpyWarmStart

    load_learned = _mod("torchrl_warmstart.config.warmstarts",
                        "torchrl_warmstart.warmstarts").load_learned

    fast = NumpyWarmStart(load_learned("pretrained:f1_cobyla"))
    e = problem.env_cfg
    io = PathTrackingIO(int(e["lookahead_points"]), float(e["lookahead_spacing"]))
    out = {}
    for name, ws in (("previous", "previous"), ("learned", fast.guess)):
        ctrl = WarmStartedMPC(problem.make_solver(budget=100), ws, io=io)
        ctrl.reset(track)
        walls, solves, pols = [], [], []
        prev_u = np.zeros(2)
        for i in range(len(states)):
            t0 = time.perf_counter()
            ctrl(states[i], prev_u)
            walls.append(time.perf_counter() - t0)
            solves.append(ctrl.last_result.solve_time)
            pols.append(ctrl.policy_time)
            prev_u = controls[i]
        w, s, p = (1e6 * float(np.mean(x)) for x in (walls, solves, pols))
        out[name] = {"wall_us": w, "solve_us": s, "policy_us": p, "overhead_us": w - s - p}
    return out


def _finetune(frames: int) -> dict:
    import torch
    from hydra import compose, initialize_config_dir

    run_finetune = _mod("torchrl_warmstart.config.finetune_builders",
                        "torchrl_warmstart.finetune_builders").run_finetune
    load_learned = _mod("torchrl_warmstart.config.warmstarts",
                        "torchrl_warmstart.warmstarts").load_learned

    try:
        _mod("torchrl_warmstart.infra.config_schema",
             "torchrl_warmstart.config.schema").register_configs()
    except (ImportError, AttributeError):
        pass
    conf_dir = _mod("torchrl_warmstart.infra.config_files",
                    "torchrl_warmstart.config.paths").conf_dir

    conf = conf_dir()
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        cfg = compose("train", overrides=["+exp=f1_cobyla", "progress_bar=false",
                                          f"collector.total_frames={frames}",
                                          "collector.frames_per_batch=250"])
    from omegaconf import OmegaConf

    cfg = OmegaConf.to_container(cfg, resolve=False)
    cfg.pop("data", None)
    cfg.pop("hydra", None)
    policy = load_learned("pretrained:f1_cobyla")
    torch.manual_seed(0)
    parts = {"sampling": 0.0, "training": 0.0}

    def log_fn(metrics: dict, _frames: int) -> None:  # the loop's own split per batch
        parts["sampling"] += float(metrics.get("time/sampling_s", 0.0))
        parts["training"] += float(metrics.get("time/training_s", 0.0))

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = run_finetune(OmegaConf.create(cfg), policy, tmp, seed=0,
                           lambda_=float(cfg["ablation"]["lambda_"]) if "ablation" in cfg
                           and "lambda_" in cfg["ablation"] else 0.02,
                           resume=False, progress_bar=False, log_fn=log_fn)
        wall = time.perf_counter() - t0
    n = float(res.get("frames", frames))
    loop = float(res.get("wall_s", wall))
    return {"frames": n, "wall_s": wall, "loop_wall_s": loop, "frames_per_s": n / loop,
            "collect_ms_per_frame": 1e3 * parts["sampling"] / n,
            "update_ms_per_frame": 1e3 * parts["training"] / n,
            "dagger_query_rate": float(res.get("dagger_query_rate", float("nan")))}


def measure(args) -> dict:
    import numpy as np
    import torch

    torch.set_num_threads(1)
    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.mpc.cobyla import available_backends
    from torchrl_warmstart.problems import make_problem

    problem = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"))
    track = problem.load_scenes(["Zandvoort"])[0]
    out: dict = {"load": os.getloadavg()}
    for backend in ("scipy_fortran", "nlopt"):
        if backend in available_backends():
            out[f"cobyla_{backend}"] = _cobyla(problem, track, backend, args.reps)
    out["mppi"] = _mppi(max(5, args.reps // 20))
    loop = _loop(problem, track, args.steps, args.reps)
    states, controls = loop.pop("states")
    out["loop"] = loop
    ctrl = _controller(problem, track, states, controls, args.reps)
    if ctrl is not None:
        out["controller"] = ctrl
    if args.frames > 0:
        out["finetune"] = _finetune(args.frames)
    out["load_end"] = os.getloadavg()
    del np
    return out


# ---------------------------------------------------------------------- driver
def _run(root: Path, args) -> dict:
    env = dict(os.environ, PYTHONPATH=str(root), OMP_NUM_THREADS="1")
    cmd = [sys.executable, str(Path(__file__).resolve()), "--measure", "--reps", str(args.reps),
           "--steps", str(args.steps), "--frames", str(args.frames)]
    res = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"measurement in {root} failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def _best(a, b, key: str = ""):
    """Per-metric best of two measurements (the least disturbed by the machine's load): the
    minimum of a time, the maximum of a rate (``*_per_s``)."""
    if isinstance(a, dict):
        return {k: _best(a[k], b[k], k) if k in b else a[k] for k in a}
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return max(a, b) if key.endswith("per_s") else min(a, b)
    return a


def _rows(r: dict) -> list[tuple[str, float]]:
    rows = []
    for b in ("scipy_fortran", "nlopt"):
        c = r.get(f"cobyla_{b}")
        if c:
            rows += [(f"COBYLA {b}: fixed cost per solve (us)", c["fixed_us"]),
                     (f"COBYLA {b}: per evaluation (us)", c["per_eval_us"]),
                     (f"COBYLA {b}: kernel call (us)", c["kernel_us"]),
                     (f"COBYLA {b}: solve meeting the rule at once (us)", c["solve_at_once_us"])]
    m = r["mppi"]
    rows += [(f"MPPI K={m['K']}: fixed cost per solve (us)", m["fixed_us"]),
             (f"MPPI K={m['K']}: per sample (us)", m["per_eval_us"]),
             (f"MPPI K={m['K']}: solve (us)", m["solve_us"])]
    lp = r["loop"]
    rows.append(("numpy policy alone (us)", lp["policy_alone_us"]))
    for meth in ("previous", "learned"):
        x = lp[meth]
        rows += [(f"TorchRL loop {meth}: policy per step (us)", x["policy_us"]),
                 (f"TorchRL loop {meth}: solve per step (us)", x["solve_us"]),
                 (f"TorchRL loop {meth}: env overhead per step (us)", x["overhead_us"]),
                 (f"TorchRL loop {meth}: wall per step (us)", x["wall_us"]),
                 (f"TorchRL loop {meth}: evaluations per solve", x["evals"])]
    c = r.get("controller")
    if c:
        for meth in ("previous", "learned"):
            x = c[meth]
            rows += [(f"WarmStartedMPC {meth}: policy per step (us)", x["policy_us"]),
                     (f"WarmStartedMPC {meth}: overhead per step (us)", x["overhead_us"]),
                     (f"WarmStartedMPC {meth}: wall per step (us)", x["wall_us"])]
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
    head = f"{'':58s}" + "".join(f"{n:>12s}" for n in names)
    if len(names) == 2:
        head += f"{'speedup':>10s}"
    print(head)
    for k in keys:
        vals = [table[n].get(k, float("nan")) for n in names]
        line = f"{k:58s}" + "".join(f"{v:12.1f}" for v in vals)
        if len(names) == 2 and vals[1] == vals[1] and vals[1] != 0 and vals[0] != 0:
            # old/new for times, new/old for rates: > 1 is better for the new path
            ratio = vals[1] / vals[0] if "/s" in k else vals[0] / vals[1]
            line += f"{ratio:10.2f}"
        print(line)
    for n, r in results.items():
        split = r["loop"]["previous"].get("split")
        if split:
            print(f"{n}: profiled shares of the rollout's time outside solve and policy: "
                  + ", ".join(f"{k} {100 * v:.0f}%" for k, v in split.items()))
        print(f"{n}: load average at start {r['load'][0]:.2f}, at end {r['load_end'][0]:.2f}")
    print("speedup: old/new for times and counts, new/old for rates; each metric is the best "
          "of the rounds")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--baseline", default=DEFAULT_BASELINE, help="git revision of the old path")
    p.add_argument("--no-baseline", action="store_true", help="measure this checkout only")
    p.add_argument("--reps", type=int, default=200, help="repetitions per timed solve")
    p.add_argument("--steps", type=int, default=300, help="steps of each timed rollout")
    p.add_argument("--frames", type=int, default=500, help="fine-tuning frames (0: skip)")
    p.add_argument("--rounds", type=int, default=2,
                   help="alternating old/new measurements; each metric's minimum is kept")
    p.add_argument("--json", default=None, help="also write the results here")
    p.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.measure:
        print(json.dumps(measure(args)))
        return 0
    results: dict[str, dict] = {}

    def add(name: str, r: dict) -> None:
        results[name] = _best(results[name], r) if name in results else r

    with tempfile.TemporaryDirectory(prefix="bench_controller_") as tmp:
        wt = Path(tmp) / "old"
        if not args.no_baseline:
            subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(wt),
                            args.baseline], check=True, capture_output=True)
        try:
            for i in range(args.rounds):  # old and new alternate: both see the same load
                if not args.no_baseline:
                    add("old", _run(wt, args))
                add("new", _run(REPO, args))
                print(f"round {i + 1}/{args.rounds} done", file=sys.stderr)
        finally:
            if not args.no_baseline:
                subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force",
                                str(wt)], capture_output=True)
    results = {k: results[k] for k in ("old", "new") if k in results}
    _print(results)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
