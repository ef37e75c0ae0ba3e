"""``python -m torchrl_warmstart.calibrate``: stop-rule thresholds from the expert's plans.

For any problem: the expert (the problem's ``make_expert()``: the expert group's cap,
zeros start, no stop rule) solves at states visited in closed loop on the TRAINING scenes
by the fast MPC (the solver group with its stop rule, a previous-solution start); the
quantiles of the expert's ``(cost, quality)`` give the thresholds of a stop rule
(:func:`torchrl_warmstart.problems.calibration.calibrate_stop`), in the problem's units.
The solvers are built from the ``env``, ``solver`` and ``expert`` config groups through
the problem, so the calibration follows the configured cost.

Examples::

    python -m torchrl_warmstart.calibrate --out calibration.json
    python -m torchrl_warmstart.calibrate --env nav --scenes straight_0 --states 20
    python -m torchrl_warmstart.calibrate --config-dir examples/point_mass/conf --env point_mass
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from torchrl_warmstart.config import add_config_dir, load_group
from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.ownership import check_out_file
from torchrl_warmstart.infra.config_checks import check_output_location, positive_int, probability
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.infra.run_dirs import report_output_dir

__all__ = ["build_parser", "main"]


def _is_calibration(path: str | Path) -> bool:
    """Whether ``path`` holds a calibration this command wrote (it may be replaced)."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return False
    return isinstance(data, dict) and {"problem", "quality_unit", "states_per_scene"} <= set(data)


def build_parser() -> argparse.ArgumentParser:
    """The command's arguments (light imports only: ``--help`` imports no torch)."""
    ap = argparse.ArgumentParser(
        prog="python -m torchrl_warmstart.calibrate",
        description="Stop-rule thresholds from the expert's plans: the expert solves at "
                    "states the fast MPC visits on the training scenes; the quantiles of its "
                    "plans' cost and quality give conf/solver/stop/*.yaml's targets.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
               "  python -m torchrl_warmstart.calibrate --out calibration.json\n"
               "  python -m torchrl_warmstart.calibrate --scenes Zandvoort Sochi --states 50\n"
               "  python -m torchrl_warmstart.calibrate --config-dir my_conf --env my_env\n"
               "\nconfig groups it reads: --env (conf/env), --solver (conf/solver), "
               "--expert (conf/expert)")
    ap.add_argument("--config-dir", action="append", default=[],
                    help="a config dir of your own, searched before conf/ (repeatable)")
    ap.add_argument("--env", default="f1tenth", help="env group option")
    ap.add_argument("--solver", default=None, help="solver group option (default: the problem's)")
    ap.add_argument("--expert", default=None, help="expert group option (default: the solver's)")
    ap.add_argument("--scenes", "--tracks", nargs="+", default=None, dest="scenes",
                    help="training scenes (default: the env group's train scenes)")
    ap.add_argument("--states", type=positive_int, default=100, help="states per scene (>= 1)")
    ap.add_argument("--driver-cap", type=positive_int, default=100, help="the closed-loop MPC's budget")
    ap.add_argument("--expert-cap", type=positive_int, default=None,
                    help="the expert's evaluation cap (default: the expert group's)")
    ap.add_argument("--quality-quantile", type=probability, default=0.5,
                    help="quantile of the expert's plan quality, in [0, 1]")
    ap.add_argument("--cost-quantile", type=probability, default=0.5,
                    help="quantile of the expert's plan cost, in [0, 1]")
    ap.add_argument("--seed", type=int, default=0, help="seed of the sampled states")
    ap.add_argument("--out", default=None, help="write the calibration (JSON) here")
    ap.add_argument("--force", action="store_true",
                    help="replace an existing --out file that is not a calibration")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point (prints the per-scene statistics and the thresholds)."""
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.out:
        try:
            check_output_location(args.out, "--out", is_file=True)
        except ConfigError as err:
            ap.error(str(err))
        try:  # never replace someone's file (a checkpoint, a config) with a calibration
            check_out_file(args.out, "--out", args.force, "calibrate",
                           is_ours=_is_calibration(args.out))
        except ConfigError as err:
            ap.exit(2, f"error: {err}\n")
    from torchrl_warmstart.problems import make_problem, problem_of_config  # torch, TorchRL
    from torchrl_warmstart.problems.calibration import (calibrate_stop, closed_loop_queries,
                                                        expert_plan_stats)

    t0 = time.perf_counter()
    for d in args.config_dir:
        add_config_dir(d)
    env_cfg = load_group("env", args.env)
    solver_name = args.solver or problem_of_config(env_cfg).default_solver_group
    expert_cfg = load_group("expert", args.expert or solver_name)
    if args.expert_cap is not None:
        expert_cfg.max_evals = int(args.expert_cap)
    problem = make_problem(env_cfg, load_group("solver", solver_name), expert_cfg)
    driver = problem.make_solver(budget=args.driver_cap)
    expert = problem.make_expert()
    names = list(args.scenes or problem.scene_names("train"))
    rows = []
    for name, scene in zip(names, problem.load_scenes(names)):
        plant = problem.make_plant([scene], seed=args.seed)
        plant.set_seed(args.seed)
        queries, _ = closed_loop_queries(plant, driver, args.states)
        st = expert_plan_stats(queries, expert)
        rows.append(st)
        print(f"{name:12s} {len(queries):4d} states  expert quality median "
              f"{np.median(st[:, 1]):.3f}  cost median {np.median(st[:, 0]):.3f}", flush=True)
    stats = np.concatenate(rows)
    cal = calibrate_stop(stats, args.quality_quantile, args.cost_quantile)
    cal.update(problem=problem.name, quality_unit=problem.quality_unit, scenes=names,
               states_per_scene=args.states, env=args.env, solver=problem.solver_cfg,
               expert=problem.expert_cfg, seed=args.seed)
    print("cost quantiles:", {q: round(float(np.quantile(stats[:, 0], q)), 4)
                              for q in (0.25, 0.5, 0.75, 0.9)})
    print("quality quantiles:", {q: round(float(np.quantile(stats[:, 1], q)), 4)
                                 for q in (0.25, 0.5, 0.75, 0.9)})
    print(json.dumps(cal, indent=2, default=str))
    print(f"({time.perf_counter() - t0:.0f} s)")
    if args.out:
        atomic_write(args.out, lambda p: p.write_text(json.dumps(cal, indent=2, default=str)))
        report_output_dir(Path(args.out).parent)
    else:
        print("nothing written (pass --out FILE to keep the calibration)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
