"""Saving and loading the learned warm-start policy.

A checkpoint is one ``torch.save`` file holding a plain dict::

    {"format": "torchrl_warmstart.policy", "version": 1,
     "architecture": {"obs_dim": 25, "horizon": 25, "action_high": [1.2, 5.0],
                      "hidden": [256, 256]},
     "state_dict": {...},   # the MLP's weights and the observation normalizer's buffers
     "sha256": "...",       # checksum of the state dict (names, dtypes, shapes, bytes)
     "extra": {...}}        # free-form (epoch, losses, configs)

It is written atomically (a crash never leaves a truncated file) and read with
``torch.load(weights_only=True)``, so ``extra`` may only hold plain Python values
(numbers, strings, lists, dicts, None) and tensors; numpy values are converted on save.
The checksum is verified on load: a file whose weights were overwritten is refused
(checkpoints written before the checksum existed load with a debug note).
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any, Mapping

import torch
from tensordict.nn import TensorDictModule

from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.learning.policy import WarmStartMLP, make_policy
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.learning.shipped import (PRETRAINED_PREFIX, is_pretrained,
                                                list_pretrained, pretrained_dir,
                                                pretrained_name, resolve_checkpoint)

__all__ = ["CheckpointError", "CHECKPOINT_FORMAT", "CHECKPOINT_VERSION", "TRAIN_HINT", "save_checkpoint",
           "load_checkpoint", "load_policy", "state_dict_sha256", "PRETRAINED_PREFIX",
           "pretrained_dir", "list_pretrained", "is_pretrained", "pretrained_name",
           "resolve_checkpoint"]

log = get_logger(__name__)

class CheckpointError(ConfigError):
    """A policy checkpoint is damaged, of another kind or another version; the message names
    the file and the fix. A :class:`ConfigError` (a ``ValueError``): the entry points print
    it as one ``error:`` line.

    Examples:
        >>> issubclass(CheckpointError, ValueError)
        True
    """


CHECKPOINT_FORMAT = "torchrl_warmstart.policy"
CHECKPOINT_VERSION = 1
#: how to produce a checkpoint (quoted in errors)
TRAIN_HINT = "python -m torchrl_warmstart.train +exp=f1_cobyla"
_ARCH_KEYS = ("obs_dim", "horizon", "action_high", "hidden")


def _plain(value: Any) -> Any:
    """Converts numpy / OmegaConf / Path values to what ``torch.load(weights_only=True)`` reads."""
    if isinstance(value, (str, bool, int, float, type(None), torch.Tensor)):
        return value
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, Mapping) or type(value).__name__ == "DictConfig":
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)) or type(value).__name__ == "ListConfig":
        return [_plain(v) for v in value]
    try:
        import numpy as np

        if isinstance(value, np.ndarray):
            return value.tolist()
        if isinstance(value, np.generic):
            return value.item()
    except ImportError:  # pragma: no cover - numpy is a dependency
        pass
    return str(value)


def state_dict_sha256(state_dict: Mapping[str, torch.Tensor]) -> str:
    """sha256 of a state dict: every entry's name, dtype, shape and bytes, in key order.

    Examples:
        >>> a = {"w": torch.ones(2)}
        >>> state_dict_sha256(a) == state_dict_sha256({"w": torch.ones(2)})
        True
        >>> state_dict_sha256(a) == state_dict_sha256({"w": torch.tensor([1.0, 1.5])})
        False
    """
    h = hashlib.sha256()
    for key in sorted(state_dict):
        t = state_dict[key]
        h.update(f"{key}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.detach().cpu().contiguous().reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def _mlp_of(policy: TensorDictModule | WarmStartMLP) -> WarmStartMLP:
    net = getattr(policy, "module", policy)
    if not isinstance(net, WarmStartMLP):
        raise TypeError(f"save_checkpoint expects a policy from make_policy() (a TensorDictModule "
                        f"around a WarmStartMLP), got {type(policy).__name__} wrapping "
                        f"{type(net).__name__}")
    return net


def save_checkpoint(path: str | os.PathLike, policy: TensorDictModule | WarmStartMLP,
                    extra: Mapping[str, Any] | None = None) -> Path:
    """Writes the policy's architecture, weights and normalizer (plus ``extra``) atomically.

    Args:
        path: destination file (parent directories are created).
        policy: the module returned by :func:`~torchrl_warmstart.learning.policy.make_policy`
            (or its :class:`~torchrl_warmstart.learning.policy.WarmStartMLP`).
        extra: free-form metadata (epoch, losses, configs); converted to plain values.

    Returns:
        The path written.

    Examples:
        >>> import tempfile, pathlib
        >>> from torchrl_warmstart.learning.policy import make_policy
        >>> p = make_policy(25, 25, torch.tensor([1.2, 5.0]), hidden=(8,))
        >>> f = save_checkpoint(pathlib.Path(tempfile.mkdtemp()) / "policy.pt", p, {"epoch": 3})
        >>> load_checkpoint(f)["extra"]["epoch"]
        3
    """
    net = _mlp_of(policy)
    state_dict = {k: v.detach().cpu().clone() for k, v in net.state_dict().items()}
    payload = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "architecture": net.architecture(),
        "state_dict": state_dict,
        "sha256": state_dict_sha256(state_dict),
        "extra": _plain(dict(extra or {})),
    }
    out = atomic_write(path, lambda tmp: torch.save(payload, tmp))
    log.debug("saved policy checkpoint %s", out)
    return out


def load_checkpoint(path: str | os.PathLike) -> dict:
    """Reads and validates a checkpoint written by :func:`save_checkpoint`.

    ``path`` may also be ``pretrained:<name>``, a policy that ships in ``assets/policies``
    (:mod:`torchrl_warmstart.learning.pretrained`).

    Returns:
        The checkpoint dict (``format``, ``version``, ``architecture``, ``state_dict``,
        ``extra``).

    Raises:
        FileNotFoundError: ``path`` does not exist (the message says how to train a policy).
        CheckpointError: (a ``ValueError``) the file is unreadable, not a policy checkpoint,
            of another version, fails its checksum or holds non-finite weights.

    Examples:
        >>> load_checkpoint("/nonexistent/policy.pt")  # doctest: +IGNORE_EXCEPTION_DETAIL
        Traceback (most recent call last):
        FileNotFoundError: no policy checkpoint at /nonexistent/policy.pt
    """
    path = resolve_checkpoint(path)  # "pretrained:<name>": a policy of assets/policies
    if not path.is_file():
        raise FileNotFoundError(
            f"no policy checkpoint at {path}; train one with `{TRAIN_HINT}` (it writes "
            "policy.pt into the run directory) and pass its path as checkpoint=...")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - torch.load fails in many ways on damaged bytes
        # (UnpicklingError, BadZipFile, EOFError, RuntimeError, even IndexError: pop from
        # empty list on some random files): every one is "not an intact checkpoint"
        raise CheckpointError(f"policy checkpoint {path} is corrupt or not a torch checkpoint "
                              f"({_load_reason(err)}); re-create it with `{TRAIN_HINT}` or copy an "
                              "intact one") from err
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path} is not a torchrl_warmstart policy checkpoint (expected a dict "
                              f"with format={CHECKPOINT_FORMAT!r}); re-create it with `{TRAIN_HINT}`")
    if ckpt.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(f"policy checkpoint {path} has version {ckpt.get('version')!r}; this "
                              f"torchrl_warmstart reads version {CHECKPOINT_VERSION}")
    arch = ckpt.get("architecture")
    if not isinstance(arch, dict) or any(k not in arch for k in _ARCH_KEYS):
        raise CheckpointError(f"policy checkpoint {path} lacks architecture keys {list(_ARCH_KEYS)} "
                              f"(found {sorted(arch) if isinstance(arch, dict) else arch!r})")
    if not isinstance(ckpt.get("state_dict"), dict):
        raise CheckpointError(f"policy checkpoint {path} has no state_dict")
    want = ckpt.get("sha256")
    if want is None:
        log.debug("policy checkpoint %s has no checksum (written by an older version)", path)
    elif not all(isinstance(v, torch.Tensor) for v in ckpt["state_dict"].values()) \
            or state_dict_sha256(ckpt["state_dict"]) != want:
        raise CheckpointError(f"policy checkpoint {path} fails its sha256 check: its weights were "
                              f"modified or damaged after it was written; re-create it with "
                              f"`{TRAIN_HINT}` (or copy an intact one)")
    bad = [k for k, v in ckpt["state_dict"].items()
           if isinstance(v, torch.Tensor) and v.is_floating_point() and not torch.isfinite(v).all()]
    if bad:
        raise CheckpointError(f"policy checkpoint {path} has non-finite (NaN/inf) values in {bad}: "
                              "the policy diverged before it was saved, and its guesses would all be "
                              f"replaced by zeros; re-train it with `{TRAIN_HINT}` (e.g. a smaller "
                              "loss.actor_lr) or use an earlier checkpoint (bc_policy.pt)")
    ckpt.setdefault("extra", {})
    return ckpt


def _load_reason(err: BaseException) -> str:
    """Why ``torch.load`` failed, without torch's advice to load untrusted files unsafely."""
    text = str(err)
    if "WeightsUnpickler error:" in text:  # torch's weights-only refusal: keep its reason only
        text = text.split("WeightsUnpickler error:", 1)[1].strip().split("\n")[0].strip()
        return f"not a plain-tensor pickle: {text}" if text else "not a plain-tensor pickle"
    first = text.strip().split("\n")[0][:200]
    return f"{type(err).__name__}: {first}" if first else type(err).__name__


def load_policy(path: str | os.PathLike) -> TensorDictModule:
    """Rebuilds the policy of a checkpoint (architecture + weights + normalizer), in eval mode.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        CheckpointError: (a ``ValueError``) the checkpoint is corrupt or its weights do not
            fit its architecture.

    Examples:
        >>> import tempfile, pathlib
        >>> from tensordict import TensorDict
        >>> from torchrl_warmstart.learning.policy import make_policy
        >>> f = save_checkpoint(pathlib.Path(tempfile.mkdtemp()) / "p.pt",
        ...                     make_policy(25, 25, torch.tensor([1.2, 5.0]), hidden=(8,)))
        >>> load_policy(f)(TensorDict({"observation": torch.zeros(25)}, []))["action"].shape
        torch.Size([25, 2])
    """
    ckpt = load_checkpoint(path)
    arch = ckpt["architecture"]
    try:
        policy = make_policy(int(arch["obs_dim"]), int(arch["horizon"]),
                             torch.as_tensor(arch["action_high"], dtype=torch.float32),
                             hidden=tuple(int(h) for h in arch["hidden"]),
                             residual=bool(arch.get("residual", False)))
        policy.module.load_state_dict(ckpt["state_dict"], strict=True)
    except Exception as err:  # noqa: BLE001 - a damaged architecture fails in many ways
        raise CheckpointError(f"policy checkpoint {path} does not match its architecture {arch}: "
                              f"{_load_reason(err)}; re-create it with `{TRAIN_HINT}` or copy "
                              "an intact one") from err
    policy.eval()
    return policy
