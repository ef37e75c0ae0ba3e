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
- input ``"previous_solution"``, residual policies only (``policy.residual=true``, e.g.
  ``pretrained:nav_mppi_residual``): float32 ``(batch, H, m)``, the MPC's last solution in
  physical units as the solver returned it (zeros at an episode's start); the graph shifts
  it by one step, as the ``previous`` warm start does, and adds the policy's correction;
- output ``"action"``: float32 ``(batch, H, m)``, the initial guess in physical units, one
  column per control in the problem's order (``controls`` in the metadata: the problem's
  ``control_names``, e.g. ``steer,throttle``), row 0 the first control.

The ONNX file's metadata (``metadata_props``) and the TorchScript file's extra file
``meta.json`` hold ``obs_dim``, ``horizon``, ``controls``, ``action_high``, ``inputs`` (the
input names in order) and the source checkpoint. ``--check`` runs the exported file (ONNX Runtime / ``torch.jit.load``) and
the torch policy on seeded observations and exits with status 1 unless every entry
agrees within ``|exported - torch| <= atol + rtol * |torch|`` (:func:`export_check`).

The tolerance (``--atol`` 1e-4, ``--rtol`` 1e-4, in the guess's physical units): both
sides compute in float32, and ONNX Runtime (MLAS) and torch (oneDNN / MKL) sum the
256-wide layers in different orders and with different vector kernels on different
CPUs, so a correct export differs from torch by a few float32 roundings of the
pre-``tanh`` activations, scaled by the bounds: 2.3e-05 rad / m/s^2 measured for the shipped
``f1_cobyla`` (4.6e-06 of its 5.0 throttle bound), 4.1e-06 for ``nav_mppi``; TorchScript
matches exactly. A plain 1e-5 threshold failed correct exports. 1e-4 is still below
what the solver resolves (COBYLA's final trust radius ``rhoend`` = 1e-4 of the bounds,
1.2e-4 rad / 5e-4 m/s^2) and far below what a wrong export gives (another policy, a
missing normalizer or ``tanh``: 1e-2 to 1).

``--out`` must not be the checkpoint itself, and an existing file is replaced only with
``--force``; the output location is checked before the export (a file in the path, a
directory, a read-only place: one ``error:`` line, exit status 2).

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

from typing import TYPE_CHECKING

import numpy as np
from omegaconf import OmegaConf

from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.config_checks import nonnegative_float, positive_int
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.learning.pretrained import pretrained_card
from torchrl_warmstart.learning.shipped import is_pretrained

if TYPE_CHECKING:  # torch and TensorDict are imported where a policy is exported
    import torch
    from tensordict.nn import TensorDictModule

    from torchrl_warmstart.learning.policy import (ExportedResidualWarmStart, ExportedWarmStart,
                                                   WarmStartMLP)

__all__ = ["FORMATS", "INPUT_NAME", "PREVIOUS_NAME", "OUTPUT_NAME", "ExportedWarmStart",
           "ExportedResidualWarmStart", "export_policy",
           "load_exported", "check_export", "export_check", "export_metadata", "control_names",
           "DEFAULT_ATOL", "DEFAULT_RTOL", "SUFFIXES", "check_out_suffix", "build_parser", "main"]

log = get_logger(__name__)

FORMATS = ("onnx", "torchscript")
INPUT_NAME = "observation"
#: the residual policy's second input: the MPC's last solution (physical units)
PREVIOUS_NAME = "previous_solution"
OUTPUT_NAME = "action"
#: ``--check``'s tolerance, ``|exported - torch| <= atol + rtol |torch|`` (module docstring)
DEFAULT_ATOL, DEFAULT_RTOL = 1e-4, 1e-4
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


def __getattr__(name: str) -> Any:
    """``ExportedWarmStart`` and ``ExportedResidualWarmStart`` live beside the policy (torch);
    imported on first use."""
    if name in ("ExportedWarmStart", "ExportedResidualWarmStart"):
        from torchrl_warmstart.learning import policy

        return getattr(policy, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
        from torchrl_warmstart.problems import get_problem_class

        try:
            names = tuple(get_problem_class(str(name)).control_names)
        except ConfigError as err:
            log.warning("control names of %s: %s", source, err)
            names = ()
        if len(names) == control_dim:
            return names
    return tuple(f"u{i}" for i in range(control_dim))


def input_names(module: ExportedWarmStart) -> tuple[str, ...]:
    """The exported graph's inputs, in order: ``observation`` (and ``previous_solution`` for a
    residual policy)."""
    return (INPUT_NAME, PREVIOUS_NAME) if module.residual else (INPUT_NAME,)


def export_metadata(module: ExportedWarmStart, source: str | None = None,
                    controls: Sequence[str] | None = None) -> dict[str, str]:
    """What a consumer of the file needs to know (stored in it), as strings."""
    controls = tuple(controls) if controls else control_names(source, module.control_dim)
    if len(controls) != module.control_dim:
        raise ValueError(f"controls={list(controls)} names {len(controls)} controls, the policy "
                         f"has {module.control_dim}")
    inputs = input_names(module)
    return {"format": "torchrl_warmstart.warmstart_policy", "input": INPUT_NAME,
            "inputs": ",".join(inputs), "residual": str(bool(module.residual)).lower(),
            "output": OUTPUT_NAME, "obs_dim": str(module.obs_dim),
            "horizon": str(module.horizon), "controls": ",".join(controls),
            "action_high": ",".join(f"{v:.9g}" for v in module.action_high.tolist()),
            "output_shape": f"batch,{module.horizon},{module.control_dim}",
            "source": source or ""}


def _as_policy(policy: TensorDictModule | WarmStartMLP | str | os.PathLike
               ) -> tuple[TensorDictModule | WarmStartMLP, str | None]:
    if isinstance(policy, (str, os.PathLike)):
        from torchrl_warmstart.learning.checkpoint import load_policy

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
    import torch

    from torchrl_warmstart.learning.policy import exported_module

    policy, source = _as_policy(policy)
    module = exported_module(policy)
    meta = export_metadata(module, source, controls)
    names = input_names(module)
    example = (torch.zeros(2, module.obs_dim),)
    if module.residual:
        example += (torch.zeros(2, module.horizon, module.control_dim),)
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
                # a residual policy's two inputs share the one batch axis: torch notes that
                # the second name is not used, which is what sharing it means
                warnings.filterwarnings("ignore", message=r".*axis name.*shares the same shape",
                                        category=UserWarning)
                program = torch.onnx.export(module, example, input_names=list(names),
                                            output_names=[OUTPUT_NAME], opset_version=opset,
                                            dynamic_shapes=_dynamic_shapes(module, batch),
                                            dynamo=True, verbose=False)
        finally:
            quiet.setLevel(level)
        model = program.model_proto
        for k, v in meta.items():
            model.metadata_props.add(key=k, value=v)
        onnx.checker.check_model(model)
        atomic_write(out, lambda p: onnx.save_model(model, str(p)))
    log.info("exported the %spolicy (%d -> %d x %d) as %s to %s",
             "residual " if module.residual else "", module.obs_dim, module.horizon,
             module.control_dim, fmt, out)
    return out


def _dynamic_shapes(module: ExportedWarmStart, batch) -> dict:
    """The batch dimension of every input is dynamic (keyed by ``forward``'s argument names)."""
    shapes = {"observation": {0: batch}}
    if module.residual:
        shapes["previous_solution"] = {0: batch}
    return shapes


def load_exported(path: str | os.PathLike, fmt: str):
    """A function running the file: ``run(obs)`` (numpy ``(B, obs_dim)`` float32 -> numpy
    ``(B, H, 2)``), or for a residual policy ``run(obs, previous_solution)`` (``(B, H, 2)``,
    the MPC's last solution in physical units).

    ONNX runs on ONNX Runtime (CPU, one thread), TorchScript through ``torch.jit.load``.
    The function has ``residual`` (whether the file takes ``previous_solution``) and
    ``input_names``.
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown export format {fmt!r}; choose one of {list(FORMATS)}")
    _require(fmt, "run")
    import torch

    path = str(path)
    if fmt == "onnx":
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        session = ort.InferenceSession(path, sess_options=opts,
                                       providers=["CPUExecutionProvider"])
        names = tuple(i.name for i in session.get_inputs())

        def call(*arrays: np.ndarray) -> np.ndarray:
            return session.run(None, dict(zip(names, arrays)))[0]
    else:
        extra = {"meta.json": ""}
        with _quiet_jit():
            module = torch.jit.load(path, map_location="cpu", _extra_files=extra)
        meta = json.loads(extra["meta.json"] or "{}")
        names = tuple(str(meta.get("inputs", INPUT_NAME)).split(","))

        def call(*arrays: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                return module(*(torch.from_numpy(a) for a in arrays)).numpy()

    residual = PREVIOUS_NAME in names

    def run(obs: np.ndarray, previous_solution: np.ndarray | None = None) -> np.ndarray:
        if residual and previous_solution is None:
            raise ValueError(f"{path} is a residual policy: call it with the MPC's last solution "
                             f"too, run(obs, previous_solution) ((batch, H, m) float32, zeros at "
                             "an episode's start)")
        if not residual and previous_solution is not None:
            raise ValueError(f"{path} takes the observation only (not a residual policy); "
                             "call run(obs)")
        arrays = (obs,) if not residual else (obs, np.ascontiguousarray(previous_solution,
                                                                        dtype=np.float32))
        return call(*arrays)

    run.residual = residual
    run.input_names = names
    return run


def _check_observations(net: WarmStartMLP, n: int, seed: int) -> torch.Tensor:
    """Seeded observations around the normalizer's statistics, some far outside (clipped)."""
    import torch

    g = torch.Generator().manual_seed(int(seed))
    mean, std = net.normalizer.mean.float(), net.normalizer.std.float()
    obs = mean + std * 2.0 * torch.randn(n, net.obs_dim, generator=g)
    obs[: max(1, n // 8)] *= 1e3  # exercise the normalizer's clip
    return obs


def _check_previous(net: WarmStartMLP, n: int, seed: int) -> torch.Tensor:
    """Seeded previous solutions for a residual policy: uniform within the bounds, some
    zero (an episode's start), some beyond them (the graph clips them)."""
    import torch

    g = torch.Generator().manual_seed(int(seed) + 1)
    high = net.action_high.float()
    prev = (2.0 * torch.rand(n, net.horizon, net.control_dim, generator=g) - 1.0) * high
    prev[: max(1, n // 8)] = 0.0
    prev[-max(1, n // 8):] *= 3.0
    return prev


def _outputs(path, policy, fmt: str, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(torch reference, exported batched, exported first-alone) on seeded observations (and,
    for a residual policy, seeded previous solutions)."""
    import torch
    from tensordict import TensorDict
    from tensordict.nn import TensorDictModule

    policy, _ = _as_policy(policy)
    net = getattr(policy, "module", policy)
    run = load_exported(path, fmt)
    if run.residual != bool(getattr(net, "residual", False)):
        raise ValueError(f"{path} is {'' if run.residual else 'not '}a residual policy's export "
                         f"and the torch policy is {'' if net.residual else 'not '}residual")
    obs = _check_observations(net, n, seed)
    args = (obs,) + ((_check_previous(net, n, seed),) if run.residual else ())
    with torch.no_grad():
        if isinstance(policy, TensorDictModule):
            td = TensorDict({"observation": obs}, [n])
            if run.residual:
                td["mpc", "solution"] = args[1]
            ref = policy(td)["action"].numpy()
        else:
            ref = policy(*args).numpy()
    got = run(*(a.numpy() for a in args))
    one = run(*(a[:1].numpy() for a in args))
    if got.shape != ref.shape or one.shape != (1, *ref.shape[1:]):
        raise ValueError(f"{path}: exported output shapes {got.shape} / {one.shape}, torch "
                         f"policy {ref.shape}")
    return ref, got, one


def check_export(path: str | os.PathLike, policy: TensorDictModule | WarmStartMLP | str | os.PathLike,
                 fmt: str, n: int = 256, seed: int = 0) -> float:
    """Largest absolute difference between the exported file and the torch policy.

    Runs both on ``n`` seeded observations (batched, and the first one alone as a batch of 1).
    """
    ref, got, one = _outputs(path, policy, fmt, n, seed)
    return float(max(np.abs(got - ref).max(), np.abs(one - ref[:1]).max()))


def export_check(path: str | os.PathLike, policy: TensorDictModule | WarmStartMLP | str | os.PathLike,
                 fmt: str, n: int = 256, seed: int = 0, atol: float = DEFAULT_ATOL,
                 rtol: float = DEFAULT_RTOL) -> dict[str, Any]:
    """Whether the exported file agrees with the torch policy within ``atol + rtol |torch|``.

    Returns:
        ``{"ok", "max_abs_error", "worst_fraction", "atol", "rtol", "samples"}``;
        ``worst_fraction`` is the largest ``|diff| / (atol + rtol |torch|)`` (ok: <= 1).

    Examples:
        >>> import tempfile, pathlib, torch
        >>> from torchrl_warmstart.learning.policy import make_policy
        >>> policy = make_policy(25, 25, torch.tensor([1.2, 5.0]), hidden=(16,))
        >>> f = export_policy(policy, pathlib.Path(tempfile.mkdtemp()) / "p.ts", "torchscript")
        >>> export_check(f, policy, "torchscript")["ok"]
        True
    """
    if atol < 0 or rtol < 0 or (atol == 0 and rtol == 0):
        raise ValueError(f"atol={atol}, rtol={rtol}: both must be >= 0 and one > 0")
    ref, got, one = _outputs(path, policy, fmt, n, seed)
    allowed = atol + rtol * np.abs(ref)
    diff = np.abs(got - ref)
    diff1 = np.abs(one - ref[:1])
    worst = float(max((diff / allowed).max(), (diff1 / allowed[:1]).max()))
    return {"ok": bool(worst <= 1.0), "max_abs_error": float(max(diff.max(), diff1.max())),
            "worst_fraction": worst, "atol": float(atol), "rtol": float(rtol), "samples": int(n)}


#: the file suffixes of each format (an ``--out`` with the other format's suffix is refused)
SUFFIXES = {"onnx": (".onnx",), "torchscript": (".ts", ".pt", ".pth", ".torchscript", ".jit")}


def check_out_suffix(out: str, fmt: str) -> None:
    """Refuses an ``--out`` whose suffix names the other format (a TorchScript file called
    ``x.onnx`` fails in onnxruntime, far from the export); raises ``ValueError``.

    Examples:
        >>> check_out_suffix("policy.ts", "torchscript")
        >>> check_out_suffix("policy.onnx", "torchscript")
        Traceback (most recent call last):
        ...
        ValueError: --out policy.onnx has the suffix of an onnx file, but --format torchscript ...
    """
    suffix = Path(out).suffix.lower()
    for other, suffixes in SUFFIXES.items():
        if other != fmt and suffix in suffixes:
            raise ValueError(f"--out {out} has the suffix of an {other} file, but --format {fmt} "
                             f"writes {fmt}; pass --format {other}, or name the file "
                             f"{Path(out).with_suffix(SUFFIXES[fmt][0]).name}")


def _check_out(checkpoint: str, out: str, force: bool) -> None:
    """Refuses an ``--out`` that is the checkpoint, exists (without ``--force``) or cannot be
    written; raises ``ValueError`` (printed as one ``error:`` line)."""
    from torchrl_warmstart.infra.config_checks import check_output_location
    from torchrl_warmstart.infra.errors import ConfigError
    from torchrl_warmstart.learning.pretrained import resolve_checkpoint

    src, dst = resolve_checkpoint(checkpoint), Path(out)
    if dst.exists() and src.exists() and os.path.samefile(src, dst) or \
            dst.resolve() == src.resolve():
        raise ValueError(f"--out {out} is the checkpoint itself: exporting would replace the "
                         "checkpoint with the exported file; choose another file, e.g. --out "
                         f"{dst.with_suffix('.onnx' if dst.suffix != '.onnx' else '.ts')}")
    try:
        check_output_location(dst, "--out", is_file=True)
    except ConfigError as err:
        raise ValueError(str(err)) from None
    if dst.exists() and not force:
        raise ValueError(f"--out {out} exists; pass --force to replace it, or choose another file")


def build_parser() -> argparse.ArgumentParser:
    """The command's arguments (light imports only: ``--help`` imports no torch)."""
    parser = argparse.ArgumentParser(
        prog="python -m torchrl_warmstart.export",
        description="Export a trained warm-start policy checkpoint to ONNX or TorchScript.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
               "  python -m torchrl_warmstart.export pretrained:f1_cobyla --out policy.onnx --check\n"
               "  python -m torchrl_warmstart.export runs/f1_cobyla/full/seed0/policy.pt "
               "--format torchscript --out policy.ts --check")
    parser.add_argument("checkpoint", help="policy checkpoint: a policy.pt of a training run, "
                                           "or pretrained:<name> (a shipped policy)")
    parser.add_argument("--format", choices=FORMATS, default="onnx",
                        help="onnx (needs the onnx extra; run with onnxruntime) or torchscript "
                             "(default onnx)")
    parser.add_argument("--out", required=True, help="file to write (e.g. policy.onnx)")
    parser.add_argument("--force", action="store_true",
                        help="replace --out if it exists (never the checkpoint itself)")
    parser.add_argument("--check", action="store_true",
                        help="compare the exported file with the torch policy; exit 1 on mismatch")
    parser.add_argument("--atol", type=nonnegative_float, default=DEFAULT_ATOL,
                        help="--check's absolute tolerance, in the guess's units (default "
                             f"{DEFAULT_ATOL:g}; float32 across CPUs: see the module docstring)")
    parser.add_argument("--rtol", type=nonnegative_float, default=DEFAULT_RTOL,
                        help=f"--check's relative tolerance (default {DEFAULT_RTOL:g})")
    parser.add_argument("--samples", type=positive_int, default=256,
                        help="observations --check uses (>= 1)")
    parser.add_argument("--seed", type=int, default=0, help="seed of --check's observations")
    parser.add_argument("--opset", type=int, default=None, help="ONNX opset version")
    parser.add_argument("--controls", default=None,
                        help="comma-separated output names (default: the problem's control names)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: export a checkpoint, optionally check it; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    controls = args.controls.split(",") if args.controls else None
    if args.atol == 0 and args.rtol == 0:
        parser.error("--atol and --rtol are both 0: float32 exports never match exactly")
    try:
        check_out_suffix(args.out, args.format)
        _check_out(args.checkpoint, args.out, args.force)
        from torchrl_warmstart.learning.checkpoint import load_policy  # torch, after the checks

        policy = load_policy(args.checkpoint)
        out = export_policy(args.checkpoint, args.out, args.format, opset=args.opset,
                            controls=controls)
    except (FileNotFoundError, ValueError, ImportError, TypeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # the output location (read-only, full): no traceback
        print(f"error: cannot write {args.out}: {err.strerror or err}", file=sys.stderr)
        return 2
    net = policy.module
    inputs = f"input {INPUT_NAME!r} float32 (batch, {net.obs_dim})"
    if net.residual:
        inputs += (f", {PREVIOUS_NAME!r} float32 (batch, {net.horizon}, {net.control_dim})")
    print(f"wrote {out} ({args.format}): {inputs} -> "
          f"output {OUTPUT_NAME!r} float32 (batch, {net.horizon}, {net.control_dim}) "
          f"[{', '.join(controls or control_names(args.checkpoint, net.control_dim))}]")
    if not args.check:
        print(f"output: {Path(out).resolve()}")
        return 0
    try:
        res = export_check(out, policy, args.format, n=args.samples, seed=args.seed,
                           atol=args.atol, rtol=args.rtol)
    except (ImportError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"check: max abs error {res['max_abs_error']:.3g} over {args.samples} seeded "
          f"observations, {res['worst_fraction']:.2g} of the tolerance "
          f"({'ok' if res['ok'] else 'MISMATCH'}: atol {args.atol:g} + rtol {args.rtol:g} |torch|)")
    print(f"output: {Path(out).resolve()}")
    return 0 if res["ok"] else 1


def _entry() -> Any:  # pragma: no cover - the module's command line
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    _entry()
