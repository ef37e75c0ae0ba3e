"""Single-guess quality of several warm starts at once (issue 19): the frontier's open-loop
anytime profile (best cost after k evaluations / a reference) for zeros, previous and any
number of trained policies, on the same fixed states and the same reference.

    python benchmarks/bench_guess_quality.py --policy bc=runs/.../bc_policy.pt \
        --policy cost=runs/.../policy.pt --split test env.steer_max=1.4

Prints, per method, the median ratio after 1, 5, 25 and 100 evaluations and the share of
states where the method's single guess beats the shifted previous plan; writes
``anytime.json`` next to ``--out``. ``--split train`` draws the states from the training
tracks (where choices are made), ``test`` from the zero-shot tracks (where they are
reported).

``--domain nav`` measures the MPPI navigation domain the same way on its own terms (the
states: a previous-start MPPI MPC at its default K = 200 drives every train or test map
from rest; the reference: the expert MPPI, 1000 samples x 5 iterations from zeros, the
expert data's config): the ratio after 1 evaluation is the guess's own plan cost (what
the solver computes for it before sampling) over the reference, and the ratio after one
solve is that of the MPC's returned plan (one K = 200 iteration from the guess; every
method gets the same noise: the solver is reseeded per state). The floor of each state is
the smallest of the reference and every method's values, so every ratio is >= 1::

    python benchmarks/bench_guess_quality.py --domain nav --split test \
        --policy old=pretrained:nav_mppi --policy cost=/tmp/run/policy.pt
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir

from torchrl_warmstart.frontier import anytime_profile, sample_states
from torchrl_warmstart.learning.checkpoint import load_policy, resolve_checkpoint
from torchrl_warmstart.learning.fast_policy import NumpyWarmStart
from torchrl_warmstart.mpc.warmstart import PreviousSolutionWarmStart, ZerosWarmStart

CONF = str(Path(__file__).resolve().parents[1] / "conf")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", action="append", default=[], help="name=path/to/policy.pt")
    ap.add_argument("--split", choices=("train", "test"), default="test")
    ap.add_argument("--states", type=int, default=20, help="states per track")
    ap.add_argument("--out", default="/tmp/bench_guess_quality")
    ap.add_argument("--domain", choices=("path", "nav"), default="path",
                    help="path tracking (COBYLA, the frontier's profile) or MPPI navigation")
    ap.add_argument("overrides", nargs="*", help="frontier config overrides (env.steer_max=1.4)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    if a.domain == "nav":
        return nav_main(a)
    tracks = "${env.train_tracks}" if a.split == "train" else "${env.test_tracks}"
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("frontier", overrides=[f"anytime.scenes={tracks}",
                                             f"anytime.states_per_track={a.states}",
                                             "progress_bar=false", "output_dir=/tmp",
                                             *a.overrides])
    from omegaconf import OmegaConf

    c = OmegaConf.to_container(cfg, resolve=True)
    policies = {"zeros": ZerosWarmStart(int(c["solver"]["horizon"])),
                "previous": PreviousSolutionWarmStart()}
    for spec in a.policy:
        name, path = spec.split("=", 1)
        policies[name] = NumpyWarmStart(load_policy(path))
    samples = sample_states(c)
    ratios, reference, _ = anytime_profile(c, samples, policies)
    budgets = sorted(int(k) for k in c["anytime"]["evals"])
    out = {"split": a.split, "states": len(samples), "budgets": budgets, "methods": {}}
    i1 = budgets.index(1)
    for m, r in ratios.items():
        row = {f"median_ratio_after_{k}": float(np.median(r[:, budgets.index(k)]))
               for k in (1, 5, 25, 100) if k in budgets}
        row["beats_previous_single_guess"] = float(np.mean(r[:, i1] < ratios["previous"][:, i1]))
        out["methods"][m] = row
        print(f"{m:<10} " + "  ".join(f"{k}={v:.3f}" for k, v in row.items()))
    Path(a.out).mkdir(parents=True, exist_ok=True)
    (Path(a.out) / "anytime.json").write_text(json.dumps(out, indent=2))


def nav_guess_profile(c: dict, samples, policies: dict, expert_samples: int = 1000,
                      expert_iterations: int = 5) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Per state and method: ``[guess cost, cost after one MPPI solve] / floor`` (``(S, 2)``).

    Args:
        c: the resolved frontier config with ``env=nav solver=mppi``.
        samples: :func:`~torchrl_warmstart.frontier.sample_states` output.
        policies: name -> warm start (reads the TensorDict, writes ``"action"``).
        expert_samples, expert_iterations: the reference MPPI (from zeros).

    Returns:
        ``(ratios, floor)``; ``floor`` is ``(S,)``.
    """
    from torchrl_warmstart.problems import make_problem

    problem = make_problem(c["env"], c["solver"])
    solver = problem.make_solver(portfolio=None, portfolio_guard=None)
    expert = problem.make_solver(budget=expert_samples, iterations=expert_iterations,
                                 portfolio=None, portfolio_guard=None)
    horizon = int(c["solver"]["horizon"])
    seed = int(c["anytime"]["seed"])
    vals = {m: np.empty((len(samples), 2)) for m in policies}
    reference = np.empty(len(samples))
    with torch.no_grad():
        for i, (td, query) in enumerate(samples):
            expert.reseed(seed + i)
            reference[i] = expert.solve(query, np.zeros((horizon, 2))).cost
            for m, policy in policies.items():
                guess = policy(td.clone()).get("action").detach().cpu().numpy().astype(np.float64)
                vals[m][i, 0] = solver.evaluate_plan(query, guess)[0]
                solver.reseed(seed + i)  # the same noise for every start
                vals[m][i, 1] = solver.solve(query, guess).cost
    floor = np.minimum(reference, np.min([v.min(1) for v in vals.values()], axis=0))
    floor = np.maximum(floor, 1e-12)
    return {m: v / floor[:, None] for m, v in vals.items()}, floor


def nav_main(a: argparse.Namespace) -> None:
    """``--domain nav``: the MPPI navigation measure (see the module docstring)."""
    from omegaconf import OmegaConf

    maps = "${env.train_maps}" if a.split == "train" else "${env.test_maps}"
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("frontier", overrides=["env=nav", "solver=mppi", f"anytime.scenes={maps}",
                                             f"anytime.states_per_track={a.states}",
                                             "anytime.sample_cap=200", "anytime.drive_steps=300",
                                             "anytime.skip=5", "progress_bar=false",
                                             "output_dir=/tmp", *a.overrides])
    c = OmegaConf.to_container(cfg, resolve=True)
    policies = {"zeros": ZerosWarmStart(int(c["solver"]["horizon"])),
                "previous": PreviousSolutionWarmStart()}
    for spec in a.policy:
        name, path = spec.split("=", 1)
        policies[name] = NumpyWarmStart(load_policy(resolve_checkpoint(path)))
    samples = sample_states(c)
    ratios, floor = nav_guess_profile(c, samples, policies)
    out = {"domain": "nav", "split": a.split, "maps": list(c["anytime"]["scenes"]),
           "states": len(samples), "methods": {}}
    print(f"MPPI navigation, {a.split} maps, {len(samples)} states: median cost / floor")
    for m, r in ratios.items():
        row = {"median_ratio_after_1": float(np.median(r[:, 0])),
               "q75_ratio_after_1": float(np.percentile(r[:, 0], 75)),
               "median_ratio_after_solve": float(np.median(r[:, 1])),
               "beats_previous_single_guess": float(np.mean(r[:, 0] < ratios["previous"][:, 0]))}
        out["methods"][m] = row
        print(f"{m:<10} " + "  ".join(f"{k}={v:.3f}" for k, v in row.items()))
    Path(a.out).mkdir(parents=True, exist_ok=True)
    (Path(a.out) / "nav_guess.json").write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
