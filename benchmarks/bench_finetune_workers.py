"""Fine-tuning throughput with TorchRL's multi-process collectors: 1 vs N workers.

Runs the fine-tuning loop of the smoke experiment (``+exp=smoke``: generated tracks, the
gated DAgger expert on) for the same number of frames with ``collector.num_workers`` = 1
and N, one after the other in this process, and prints frames per second and the ratio.
The time counted is the loop's own (``wall_s``: collection + updates), not the start-up
of the worker processes (a one-off cost of a few seconds per worker).

Usage::

    python benchmarks/bench_finetune_workers.py                   # 1 vs 2 workers
    python benchmarks/bench_finetune_workers.py --workers 1 2 4 --frames 800
    python benchmarks/bench_finetune_workers.py --async    # also asynchronous workers
"""
from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _cfg(frames: int, workers: int, fpb: int, sync: bool) -> dict:
    from hydra import compose, initialize_config_dir

    import torchrl_warmstart.config  # noqa: F401  (registers the structured config groups)
    from omegaconf import OmegaConf

    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose("train", overrides=["+exp=smoke", "progress_bar=false", "data.dir=/tmp"])
    c = OmegaConf.to_container(cfg, resolve=True)
    c["collector"].update(total_frames=frames, frames_per_batch=fpb, num_workers=workers,
                          sync=sync, checkpoint_every=10 ** 9)
    return c


def run(frames: int, workers: int, fpb: int, sync: bool = True, seed: int = 0) -> dict:
    import torch

    from torchrl_warmstart.config.finetune_builders import run_finetune
    from torchrl_warmstart.learning.policy import make_policy

    torch.manual_seed(seed)
    policy = make_policy(25, 25, torch.tensor([0.4189, 5.0]), hidden=(64, 64))
    times = {"time/sampling_s": 0.0, "time/training_s": 0.0}

    def log_fn(metrics: dict, step: int) -> None:
        for k in times:
            times[k] += metrics[k]

    with tempfile.TemporaryDirectory() as d:
        t0 = time.time()
        out = run_finetune(_cfg(frames, workers, fpb, sync), policy, d, seed=seed, lambda_=0.02,
                           resume=False, log_fn=log_fn, progress_bar=False)
        total = time.time() - t0
    return {"workers": workers, "sync": sync, "frames": out["frames"], "loop_s": out["wall_s"],
            "fps": out["frames"] / out["wall_s"], "with_startup_s": total,
            "sampling_s": times["time/sampling_s"], "training_s": times["time/training_s"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--frames", type=int, default=600)
    parser.add_argument("--frames-per-batch", type=int, default=100)
    parser.add_argument("--async", dest="with_async", action="store_true",
                        help="also run the workers asynchronously (collect while training)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    runs = [(w, True) for w in args.workers]
    runs += [(w, False) for w in args.workers if w > 1 and args.with_async]
    rows = [run(args.frames, w, args.frames_per_batch, sync) for w, sync in runs]
    base = rows[0]["fps"]
    for r in rows:
        r["ratio"] = r["fps"] / base
        mode = "" if r["workers"] == 1 else (" sync" if r["sync"] else " async")
        print(f"workers={r['workers']}{mode}: {r['frames']} frames in {r['loop_s']:.1f} s "
              f"({r['fps']:.1f} frames/s, x{r['ratio']:.2f}; collection {r['sampling_s']:.1f} s, "
              f"updates {r['training_s']:.1f} s; {r['with_startup_s']:.1f} s with worker "
              "start-up)")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
