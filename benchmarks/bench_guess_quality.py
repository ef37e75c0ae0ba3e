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
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir

from torchrl_warmstart.frontier import anytime_profile, sample_states
from torchrl_warmstart.learning.checkpoint import load_policy
from torchrl_warmstart.learning.fast_policy import NumpyWarmStart
from torchrl_warmstart.mpc.warmstart import PreviousSolutionWarmStart, ZerosWarmStart

CONF = str(Path(__file__).resolve().parents[1] / "conf")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", action="append", default=[], help="name=path/to/policy.pt")
    ap.add_argument("--split", choices=("train", "test"), default="test")
    ap.add_argument("--states", type=int, default=20, help="states per track")
    ap.add_argument("--out", default="/tmp/bench_guess_quality")
    ap.add_argument("overrides", nargs="*", help="frontier config overrides (env.steer_max=1.4)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    tracks = "${env.train_tracks}" if a.split == "train" else "${env.test_tracks}"
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("frontier", overrides=[f"anytime.tracks={tracks}",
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


if __name__ == "__main__":
    main()
