"""Export a trained warm-start policy to ONNX or TorchScript, for use outside Python.

``python -m torchrl_warmstart.export CKPT --format onnx|torchscript --out FILE [--check]``

The exported graph is a plain tensor-in / tensor-out module (:class:`ExportedWarmStart`),
not a ``TensorDictModule`` (TensorDict modules do not trace or script cleanly): the
observation normalizer (``clamp((obs - mean) / std, -clip, clip)``) and the output
scaling (``tanh(.) * [steer_max, throttle_max]``) are part of it, so a caller feeds the
raw observation and gets the guess in physical units:

- input ``"observation"``: float32 ``(batch, obs_dim)``, the env's ``"observation"``
  vector in its documented order (path tracking: ``[xte, heading_error, v, last_steer,
  last_throttle]`` then the lookahead points ``x0, y0, x1, y1, ...`` in the vehicle
  frame, ``obs_dim = 5 + 2 * lookahead_points`` = 25; navigation: ``[v, last_steer,
  last_throttle, heading_error, lateral_offset, goal_distance, goal_cos, goal_sin]``
  then ``n_beams`` ranges, ``obs_dim = 8 + n_beams`` = 24);
- output ``"action"``: float32 ``(batch, H, m)``, the initial guess in physical units, one
  column per control in the problem's order (``controls`` in the metadata: the problem's
  ``control_names``, e.g. ``steer,throttle``), row 0 the first control.

The ONNX file's metadata (``metadata_props``) and the TorchScript file's extra file
``meta.json`` hold ``obs_dim``, ``horizon``, ``controls``, ``action_high`` and the source
checkpoint. ``--check`` runs the exported file (ONNX Runtime / ``torch.jit.load``) and
the torch policy on seeded observations and exits with status 1 when their largest
absolute difference exceeds ``--atol`` (1e-5).

ONNX needs ``pip install -e .[export]`` (onnx, onnxscript, onnxruntime); TorchScript
needs nothing beyond torch.

Example:
    >>> import tempfile, pathlib, torch
    >>> from torchrl_warmstart.learning.policy import make_policy
    >>> policy = make_policy(25, 25, torch.tensor([1.2, 5.0]), hidden=(16,))
    >>> f = export_policy(policy, pathlib.Path(tempfile.mkdtemp()) / "p.ts", "torchscript")
    >>> check_export(f, policy, "torchscript") <= 1e-5
    True
"""
from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import logging
import os
import sys
import warnings
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from omegaconf import OmegaConf

from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.learning.checkpoint import is_pretrained, load_policy
from torchrl_warmstart.learning.policy import WarmStartMLP
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.learning.pretrained import pretrained_card
from torchrl_warmstart.problems.registry import get_problem_class

__all__ = ["FORMATS", "INPUT_NAME", "OUTPUT_NAME", "ExportedWarmStart", "export_policy",
           "load_exported", "check_export", "export_metadata", "control_names", "main"]

log = get_logger(__name__)

FORMATS = ("onnx", "torchscript")
INPUT_NAME = "observation"
OUTPUT_NAME = "action"
#: modules each format needs for exporting / for running the file, and the pip extra
_NEEDS = {"onnx": (("onnx", "onnxscript"), ("onnxruntime",)), "torchscript": ((), ())}


def _require(fmt: str, what: str) -> None:
    export_mods, run_mods = _NEEDS[fmt]
    missing = [m for m in (export_mods if what == "export" else run_mods)
               if importlib.util.find_spec(m) is None]
    if missing:
        raise ImportError(f"{what}ing a policy as {fmt} needs {missing}, not installed; install "
                          "them with `pip install -e .[export]` (or `pip install "
                          f"{' '.join(missing)}`), or use --format torchscript")


@contextlib.contextmanager
def _quiet_jit() -> Iterator[None]:
    """torch marks ``torch.jit`` deprecated; TorchScript is still what LibTorch (C++) loads."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        yield


class ExportedWarmStart(nn.Module):
    """A :class:`WarmStartMLP` as one tensor function ``(B, obs_dim) -> (B, H, 2)``.

    Same arithmetic as the policy (normalizer, MLP, ``tanh``, bounds), on a frozen copy of
    its weights, with no TensorDict and no Python-side shape logic, so it scripts, traces
    and exports.

    Args:
        policy: the policy from ``make_policy`` / ``load_policy`` (or its ``WarmStartMLP``).

    Examples:
        >>> from torchrl_warmstart.learning.policy import make_policy
        >>> net = ExportedWarmStart(make_policy(24, 25, torch.tensor([0.6, 5.0]), hidden=(8,)))
        >>> net(torch.zeros(3, 24)).shape
        torch.Size([3, 25, 2])
    """

    def __init__(self, policy: TensorDictModule | WarmStartMLP) -> None:
        super().__init__()
        net = getattr(policy, "module", policy)
        if getattr(net, "residual", False):
            raise TypeError("export does not support residual policies (policy.residual=true: "
                            "they read the previous solution too); export a plain policy")
        if not isinstance(net, WarmStartMLP):
            raise TypeError(f"export needs a policy from make_policy()/load_policy() (a "
                            f"WarmStartMLP), got {type(net).__name__}")
        import copy

        self.obs_dim, self.horizon, self.control_dim = net.obs_dim, net.horizon, net.control_dim
        self.clip = float(net.normalizer.clip)
        self.register_buffer("mean", net.normalizer.mean.detach().clone().float())
        self.register_buffer("std", net.normalizer.std.detach().clone().float())
        self.register_buffer("action_high", net.action_high.detach().clone().float())
        self.mlp = copy.deepcopy(net.mlp).float().eval()
        for p in self.parameters():
            p.requires_grad_(False)
        self.eval()

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        x = ((observation - self.mean) / self.std).clamp(-self.clip, self.clip)
        y = torch.tanh(self.mlp(x)).reshape(-1, self.horizon, self.control_dim)
        return y * self.action_high


def control_names(source: str | os.PathLike | None, control_dim: int) -> tuple[str, ...]:
    """The names of a policy's ``control_dim`` outputs: its problem's ``control_names``.

    The problem is the one of the checkpoint's run (``env.name`` of the ``config.yaml``
    beside it) or of the pretrained policy's card; ``u0, u1, ...`` when neither says.

    Examples:
        >>> control_names(None, 2)
        ('u0', 'u1')
    """
    name = None
    if source is not None and is_pretrained(source):
        name = pretrained_card(str(source)).get("problem")
    elif source is not None and (Path(source).parent / "config.yaml").is_file():
        cfg = OmegaConf.load(Path(source).parent / "config.yaml")
        name = OmegaConf.select(cfg, "env.name", default=None)
    if name:
        try:
            names = tuple(get_problem_class(str(name)).control_names)
        except ConfigError as err:
            log.warning("control names of %s: %s", source, err)
            names = ()
        if len(names) == control_dim:
            return names
    return tuple(f"u{i}" for i in range(control_dim))


def export_metadata(module: ExportedWarmStart, source: str | None = None,
                    controls: Sequence[str] | None = None) -> dict[str, str]:
    """What a consumer of the file needs to know (stored in it), as strings."""
    controls = tuple(controls) if controls else control_names(source, module.control_dim)
    if len(controls) != module.control_dim:
        raise ValueError(f"controls={list(controls)} names {len(controls)} controls, the policy "
                         f"has {module.control_dim}")
    return {"format": "torchrl_warmstart.warmstart_policy", "input": INPUT_NAME,
            "output": OUTPUT_NAME, "obs_dim": str(module.obs_dim),
            "horizon": str(module.horizon), "controls": ",".join(controls),
            "action_high": ",".join(f"{v:.9g}" for v in module.action_high.tolist()),
            "output_shape": f"batch,{module.horizon},{module.control_dim}",
            "source": source or ""}


def _as_policy(policy: TensorDictModule | WarmStartMLP | str | os.PathLike
               ) -> tuple[TensorDictModule | WarmStartMLP, str | None]:
    if isinstance(policy, (str, os.PathLike)):
        return load_policy(policy), str(policy)
    return policy, None


def export_policy(policy: TensorDictModule | WarmStartMLP | str | os.PathLike,
                  out: str | os.PathLike, fmt: str = "onnx", opset: int | None = None,
                  controls: Sequence[str] | None = None) -> Path:
    """Writes ``policy`` (or the checkpoint at that path) as an ONNX or TorchScript file.

    Args:
        policy: a policy module, or a checkpoint path (``policy.pt`` of a run).
        out: the file to write (atomically; parent directories are created).
        fmt: ``"onnx"`` or ``"torchscript"``.
        opset: ONNX opset version (None: the exporter's default).
        controls: the output columns' names (None: :func:`control_names` of the checkpoint).

    Returns:
        ``out`` as a :class:`~pathlib.Path`.

    Raises:
        ValueError: unknown ``fmt``; ImportError: the ONNX packages are not installed.
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown export format {fmt!r}; choose one of {list(FORMATS)}")
    _require(fmt, "export")
    policy, source = _as_policy(policy)
    module = ExportedWarmStart(policy)
    meta = export_metadata(module, source, controls)
    example = torch.zeros(2, module.obs_dim)
    out = Path(out)
    if fmt == "torchscript":
        with _quiet_jit():
            scripted = torch.jit.script(module)
            atomic_write(out, lambda p: torch.jit.save(
                scripted, str(p), _extra_files={"meta.json": json.dumps(meta)}))
    else:
        import onnx

        batch = torch.export.Dim("batch")
        quiet = logging.getLogger("torch.onnx")  # "torchvision is not installed" notes
        level = quiet.level
        quiet.setLevel(logging.ERROR)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FutureWarning)
                program = torch.onnx.export(module, (example,), input_names=[INPUT_NAME],
                                            output_names=[OUTPUT_NAME], opset_version=opset,
                                            dynamic_shapes={"observation": {0: batch}},
                                            dynamo=True, verbose=False)
        finally:
            quiet.setLevel(level)
        model = program.model_proto
        for k, v in meta.items():
            model.metadata_props.add(key=k, value=v)
        onnx.checker.check_model(model)
        atomic_write(out, lambda p: onnx.save_model(model, str(p)))
    log.info("exported the policy (%d -> %d x %d) as %s to %s", module.obs_dim, module.horizon,
             module.control_dim, fmt, out)
    return out


def load_exported(path: str | os.PathLike, fmt: str):
    """A ``numpy (B, obs_dim) float32 -> numpy (B, H, 2)`` function running the file.

    ONNX runs on ONNX Runtime (CPU, one thread), TorchScript through ``torch.jit.load``.
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown export format {fmt!r}; choose one of {list(FORMATS)}")
    _require(fmt, "run")
    path = str(path)
    if fmt == "onnx":
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        session = ort.InferenceSession(path, sess_options=opts,
                                       providers=["CPUExecutionProvider"])

        def run_onnx(obs: np.ndarray) -> np.ndarray:
            return session.run(None, {INPUT_NAME: obs})[0]

        return run_onnx
    with _quiet_jit():
        module = torch.jit.load(path, map_location="cpu")

    def run_ts(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return module(torch.from_numpy(obs)).numpy()

    return run_ts


def _check_observations(net: WarmStartMLP, n: int, seed: int) -> torch.Tensor:
    """Seeded observations around the normalizer's statistics, some far outside (clipped)."""
    g = torch.Generator().manual_seed(int(seed))
    mean, std = net.normalizer.mean.float(), net.normalizer.std.float()
    obs = mean + std * 2.0 * torch.randn(n, net.obs_dim, generator=g)
    obs[: max(1, n // 8)] *= 1e3  # exercise the normalizer's clip
    return obs


def check_export(path: str | os.PathLike, policy: TensorDictModule | WarmStartMLP | str | os.PathLike,
                 fmt: str, n: int = 256, seed: int = 0) -> float:
    """Largest absolute difference between the exported file and the torch policy.

    Runs both on ``n`` seeded observations (batched, and the first one alone as a batch of 1).
    """
    policy, _ = _as_policy(policy)
    net = getattr(policy, "module", policy)
    run = load_exported(path, fmt)
    obs = _check_observations(net, n, seed)
    with torch.no_grad():
        if isinstance(policy, TensorDictModule):
            ref = policy(TensorDict({"observation": obs}, [n]))["action"].numpy()
        else:
            ref = policy(obs).numpy()
    got = run(obs.numpy())
    one = run(obs[:1].numpy())
    if got.shape != ref.shape or one.shape != (1, *ref.shape[1:]):
        raise ValueError(f"{path}: exported output shapes {got.shape} / {one.shape}, torch "
                         f"policy {ref.shape}")
    return float(max(np.abs(got - ref).max(), np.abs(one - ref[:1]).max()))


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: export a checkpoint, optionally check it; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="python -m torchrl_warmstart.export",
        description="Export a trained warm-start policy checkpoint to ONNX or TorchScript.")
    parser.add_argument("checkpoint", help="policy checkpoint (policy.pt of a training run)")
    parser.add_argument("--format", choices=FORMATS, default="onnx")
    parser.add_argument("--out", required=True, help="file to write (e.g. policy.onnx)")
    parser.add_argument("--check", action="store_true",
                        help="compare the exported file with the torch policy; exit 1 on mismatch")
    parser.add_argument("--atol", type=float, default=1e-5,
                        help="largest absolute difference --check accepts (default 1e-5)")
    parser.add_argument("--samples", type=int, default=256, help="observations --check uses")
    parser.add_argument("--seed", type=int, default=0, help="seed of --check's observations")
    parser.add_argument("--opset", type=int, default=None, help="ONNX opset version")
    parser.add_argument("--controls", default=None,
                        help="comma-separated output names (default: the problem's control names)")
    args = parser.parse_args(argv)
    controls = args.controls.split(",") if args.controls else None
    try:
        policy = load_policy(args.checkpoint)
        out = export_policy(args.checkpoint, args.out, args.format, opset=args.opset,
                            controls=controls)
    except (FileNotFoundError, ValueError, ImportError, TypeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    net = policy.module
    print(f"wrote {out} ({args.format}): input {INPUT_NAME!r} float32 (batch, {net.obs_dim}) -> "
          f"output {OUTPUT_NAME!r} float32 (batch, {net.horizon}, {net.control_dim}) "
          f"[{', '.join(controls or control_names(args.checkpoint, net.control_dim))}]")
    if not args.check:
        return 0
    try:
        err = check_export(out, policy, args.format, n=args.samples, seed=args.seed)
    except (ImportError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    ok = err <= args.atol
    print(f"check: max abs error {err:.3g} over {args.samples} seeded observations "
          f"({'ok' if ok else 'MISMATCH'}, atol {args.atol:g})")
    return 0 if ok else 1


def _entry() -> Any:  # pragma: no cover - the module's command line
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    _entry()
