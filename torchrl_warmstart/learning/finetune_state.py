"""The fine-tuning resume point: everything a resumed run needs to continue bit-for-bit.

:func:`~torchrl_warmstart.learning.finetune.finetune` writes one file,
``finetune_state.pt``, at every checkpoint. It holds

- the learner: the loss module (actor, critic and their target copies), the optimizers,
  the exploration modules (the annealed noise scale);
- the data: the *filled* part of the replay buffer (never its whole capacity) with the
  writer's cursor and the sampler's state;
- the collector: its frame / iteration counters and, for a single-process collector, a
  pickled snapshot of the env (plant state mid-episode, its numpy generator, the
  solvers and their ``torch.Generator``) together with the collector's carrier (the
  observation the next step starts from);
- the global RNGs: torch, numpy and Python's ``random``;
- cumulative counters: frames, updates, DAgger queries, steps, wall time.

The file is an envelope ``{"format", "version", "sha256", "payload"}`` whose payload is
the ``torch.save`` bytes of that state: a truncated or overwritten file is detected on
load and reported with its path and the fix (delete it and resume, or ``overwrite=true``).
It is written atomically after a free-space check, so a full disk raises a clear
:class:`~torchrl_warmstart.infra.io.DiskFullError` and leaves the previous resume point
intact.
"""
from __future__ import annotations

import hashlib
import io
import os
import pickle
import random
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import ReplayBuffer

from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.infra.io import atomic_write_bytes
from torchrl_warmstart.infra.logging import get_logger

__all__ = ["FINETUNE_STATE_FORMAT", "FinetuneStateError", "save_finetune_state",
           "load_finetune_state", "rng_state", "set_rng_state", "buffer_state",
           "load_buffer_state"]

log = get_logger(__name__)

FINETUNE_STATE_FORMAT = "torchrl_warmstart.finetune_state"
_VERSION = 1


class FinetuneStateError(ConfigError):
    """A fine-tuning resume point is unreadable; the message names the file and the fix.

    A :class:`~torchrl_warmstart.infra.errors.ConfigError` (a ``ValueError``): the entry
    points print it as one ``error:`` line.
    """


def _fix(path: Path) -> str:
    return (f"delete {path} and run again with resume=true to redo fine-tuning from the BC "
            "policy, or run with overwrite=true to start the whole run over")


def rng_state() -> dict[str, Any]:
    """The global RNG states a fine-tuning step consumes: torch, numpy, Python ``random``.

    Examples:
        >>> st = rng_state(); a = torch.rand(1); set_rng_state(st)
        >>> torch.equal(a, torch.rand(1))
        True
    """
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(),
            "python": random.getstate()}


def set_rng_state(state: dict[str, Any]) -> None:
    """Restores what :func:`rng_state` returned."""
    torch.set_rng_state(state["torch"])
    if "numpy" in state:
        np.random.set_state(state["numpy"])
    if "python" in state:
        random.setstate(state["python"])


def buffer_state(rb: ReplayBuffer) -> dict[str, Any]:
    """The filled part of a replay buffer plus its writer's and sampler's state.

    Only the ``len(rb)`` stored transitions are kept (a buffer of capacity 100 000 holding
    300 transitions saves 300), so the checkpoint grows with the data, not the capacity.

    Examples:
        >>> from tensordict import TensorDict
        >>> from torchrl_warmstart.learning.dagger import make_gated_replay_buffer
        >>> rb = make_gated_replay_buffer(1000, 2)
        >>> _ = rb.extend(TensorDict({"x": torch.arange(5.)}, [5]))
        >>> st = buffer_state(rb); st["data"].batch_size
        torch.Size([5])
        >>> rb2 = make_gated_replay_buffer(1000, 2); load_buffer_state(rb2, st); len(rb2)
        5
    """
    n = len(rb)
    data = rb.storage.get(torch.arange(n)).clone() if n else None
    return {"len": n, "data": data, "writer": rb.writer.state_dict(),
            "sampler": rb.sampler.state_dict()}


def load_buffer_state(rb: ReplayBuffer, state: dict[str, Any]) -> None:
    """Refills an empty replay buffer from :func:`buffer_state` (same positions, cursor and
    sampler state, so that the next ``sample()`` draws the same indices)."""
    if len(rb):
        raise ValueError(f"load_buffer_state expects an empty buffer, this one holds {len(rb)}")
    data: TensorDictBase | None = state["data"]
    if data is not None and state["len"]:
        rb.extend(data)
    rb.writer.load_state_dict(state["writer"])
    rb.sampler.load_state_dict(state["sampler"])


def save_finetune_state(path: str | os.PathLike, state: dict[str, Any]) -> int:
    """Writes ``state`` atomically as a checksummed envelope; returns the bytes written.

    Raises:
        DiskFullError: not enough free space at ``path`` (nothing is written).
    """
    buf = io.BytesIO()
    torch.save(state, buf)
    payload = buf.getvalue()
    envelope = io.BytesIO()
    torch.save({"format": FINETUNE_STATE_FORMAT, "version": _VERSION,
                "sha256": hashlib.sha256(payload).hexdigest(), "payload": payload}, envelope)
    data = envelope.getvalue()
    atomic_write_bytes(path, data)
    return len(data)


def load_finetune_state(path: str | os.PathLike) -> dict[str, Any]:
    """Reads and verifies a resume point written by :func:`save_finetune_state`.

    Raises:
        FinetuneStateError: the file is truncated, corrupt (checksum mismatch), or not a
            fine-tuning state; the message names the file and how to start over.
    """
    path = Path(path)
    try:
        env = torch.load(path, map_location="cpu", weights_only=False)
    except (pickle.UnpicklingError, RuntimeError, EOFError, OSError, ValueError,
            zipfile.BadZipFile, AttributeError, TypeError, KeyError) as err:
        raise FinetuneStateError(f"fine-tuning resume point {path} is truncated or corrupt "
                                 f"({type(err).__name__}: {err}); {_fix(path)}") from err
    if not isinstance(env, dict) or env.get("format") != FINETUNE_STATE_FORMAT:
        raise FinetuneStateError(f"{path} is not a fine-tuning resume point written by this "
                                 f"version of torchrl_warmstart; {_fix(path)}")
    if env.get("version") != _VERSION:
        raise FinetuneStateError(f"fine-tuning resume point {path} has version "
                                 f"{env.get('version')!r}, this code reads {_VERSION}; "
                                 f"{_fix(path)}")
    payload = env.get("payload")
    if not isinstance(payload, bytes) or hashlib.sha256(payload).hexdigest() != env.get("sha256"):
        raise FinetuneStateError(f"fine-tuning resume point {path} fails its sha256 check "
                                 f"(the file was modified or damaged); {_fix(path)}")
    return torch.load(io.BytesIO(payload), map_location="cpu", weights_only=False)
