"""Expert data throughput at 1 and 2 workers, on each executor that runs here.

Collects the same dataset (the f1_cobyla expert, cap ``conf/expert/cobyla.yaml``, on
Zandvoort; ``--pairs`` pairs in shards of ``--shard``) into fresh directories with
``n_workers`` = 1 and 2 for ``executor`` = local (``n_workers=1``: in this process) and
ray (a local cluster; skipped when Ray is not installed), in interleaved rounds, and
prints the best wall time of each, pairs per second, and the 2-worker speedup (target
>= 1.8x). Wall times include the workers' start-up (imports), as a real collection pays
it. Run it on an otherwise idle machine: other load takes the cores the workers need.

Usage::

    python benchmarks/bench_expert_scaling.py [--pairs 400] [--shard 100] [--rounds 2]
"""
from __future__ import annotations

import argparse
import importlib.util
import shutil
import sys
import tempfile
import time
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=400)
    ap.add_argument("--shard", type=int, default=100)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--track", default="Zandvoort")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.learning.expert import collect_expert_data
    from torchrl_warmstart.problems import make_problem

    expert = load_group("expert", "cobyla")
    problem = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"), expert)
    cap = int(expert["max_evals"])
    executors = ["local"] + (["ray"] if importlib.util.find_spec("ray") else [])
    best: dict[tuple[str, int], float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.rounds):
            for ex in executors:
                for n in (1, 2):
                    out = Path(tmp) / f"{ex}{n}"
                    shutil.rmtree(out, ignore_errors=True)
                    t0 = time.perf_counter()
                    collect_expert_data(problem, [args.track], num_pairs=args.pairs,
                                        out_dir=out, seed=0, n_workers=n,
                                        shard_size=args.shard, progress_bar=False, executor=ex)
                    dt = time.perf_counter() - t0
                    best[(ex, n)] = min(dt, best.get((ex, n), float("inf")))
                    print(f"  {ex:5} {n} worker(s): {dt:6.1f} s", flush=True)
    print(f"expert data, {args.pairs} pairs in shards of {args.shard}, cap {cap}, {args.track}, "
          f"best of {args.rounds}")
    print(f"{'executor':8} {'1 worker':>9} {'2 workers':>10} {'pairs/s 1':>10} {'pairs/s 2':>10} "
          f"{'speedup':>8}")
    for ex in executors:
        a, b = best[(ex, 1)], best[(ex, 2)]
        print(f"{ex:8} {a:8.1f}s {b:9.1f}s {args.pairs / a:10.1f} {args.pairs / b:10.1f} "
              f"{a / b:7.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
