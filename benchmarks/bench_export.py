"""One warm-start inference: exported policies (ONNX Runtime, TorchScript) vs ``NumpyWarmStart``.

A 25 -> 256 -> 256 -> 50 policy (the default ``policy.hidden``; its normalizer fitted on
random data) is exported to ONNX and TorchScript, each file is checked against the torch
policy (max abs error, target <= 1e-5), and one call on a single observation (batch 1, the
MPC loop's case) is timed for: ``NumpyWarmStart.forward_numpy`` (the in-loop default),
ONNX Runtime's ``session.run`` (1 thread), the TorchScript module, and the policy's own
``TensorDictModule``. Median microseconds per call, measured in interleaved blocks; the
ratio column is each time over ``NumpyWarmStart``'s (target for ONNX Runtime: <= 1).

Usage::

    pip install -e .[export]      # onnx, onnxscript, onnxruntime
    python benchmarks/bench_export.py [--reps 2000] [--hidden 256 256] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reps", type=int, default=2000)
    ap.add_argument("--block", type=int, default=100)
    ap.add_argument("--hidden", type=int, nargs="+", default=[256, 256])
    ap.add_argument("--obs-dim", type=int, default=25)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)

    from torchrl_warmstart.export import check_export, export_policy, load_exported
    from torchrl_warmstart.learning.fast_policy import NumpyWarmStart
    from torchrl_warmstart.learning.policy import make_policy

    torch.manual_seed(0)
    policy = make_policy(args.obs_dim, 25, torch.tensor([1.2, 5.0]), hidden=tuple(args.hidden))
    policy.module.normalizer.fit(torch.randn(1000, args.obs_dim) * 2.0 + 0.5)
    policy.eval()
    fast = NumpyWarmStart(policy)
    obs = np.random.default_rng(0).normal(0.5, 2.0, (1, args.obs_dim)).astype(np.float32)
    td = TensorDict({"observation": torch.from_numpy(obs[0])}, [])

    def torch_call():
        with torch.no_grad():
            return policy(td.clone())["action"]

    calls = {"NumpyWarmStart": lambda: fast.forward_numpy(obs)}
    parity = {}
    with tempfile.TemporaryDirectory() as tmp:
        for fmt, name in (("onnx", "onnxruntime"), ("torchscript", "torchscript")):
            try:
                f = export_policy(policy, Path(tmp) / f"policy.{fmt}", fmt)
                parity[name] = check_export(f, policy, fmt)
                calls[name] = (lambda run: lambda: run(obs))(load_exported(f, fmt))
            except ImportError as err:
                print(f"skipping {fmt}: {err}", file=sys.stderr)
        calls["TensorDictModule"] = torch_call
        for fn in calls.values():  # warm-up
            for _ in range(50):
                fn()
        times = {k: [] for k in calls}
        while len(times["NumpyWarmStart"]) < args.reps:
            for k, fn in calls.items():
                for _ in range(args.block):
                    t0 = time.perf_counter()
                    fn()
                    times[k].append(time.perf_counter() - t0)
    med = {k: float(np.median(v)) * 1e6 for k, v in times.items()}
    base = med["NumpyWarmStart"]
    print(f"one call, batch 1, {args.obs_dim} -> {args.hidden} -> 50, torch {torch.__version__}, "
          f"1 thread, median of {len(times['NumpyWarmStart'])}")
    print(f"{'':18} {'us/call':>9} {'vs numpy':>9} {'max abs err':>12}")
    for k, v in med.items():
        err = f"{parity[k]:12.2e}" if k in parity else f"{'':12}"
        print(f"{k:18} {v:9.1f} {v / base:9.2f} {err}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"us_per_call": med, "ratio_vs_numpy": {k: v / base for k, v in med.items()},
                       "max_abs_err": parity, "torch": torch.__version__}, fh, indent=1)
    bad = [k for k, e in parity.items() if e > 1e-5]
    if bad:
        print(f"MISMATCH beyond 1e-5: {bad}", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
