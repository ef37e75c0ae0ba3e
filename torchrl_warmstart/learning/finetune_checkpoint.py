"""The fine-tuning checkpointer: writes and restores the resume point of one run.

:class:`FinetuneCheckpointer` holds the objects a resumed run continues with (the loss and
its networks, the optimizers, the exploration noise, the replay buffer, the collector) and
the loop's counters; :meth:`~FinetuneCheckpointer.save` writes them into
``run_dir/finetune_state.pt`` (:mod:`~torchrl_warmstart.learning.finetune_state`: one
checksummed file, written atomically) and :meth:`~FinetuneCheckpointer.restore` puts them
back. With one collector process the resume is bit-for-bit: the env is restored
mid-episode from a pickled snapshot, with the collector's carrier (the tensordict the next
step starts from), and then the global RNGs. With worker processes the resumed collector
starts fresh trajectories from new seeds (TorchRL's own collector-resume semantics).

TorchRL's :class:`~torchrl.collectors.Collector` offers no public way to save or replace
its carrier or its env; the two functions that do (:func:`_snapshot_env`,
:func:`_restore_env`) live here and nowhere else.

Examples:
    >>> ckpt = FinetuneCheckpointer("runs/x", loss, optimizers, noise, rb, settings)  # doctest: +SKIP
    >>> ckpt.load()  # the counters of the resume point, or None    # doctest: +SKIP
"""
from __future__ import annotations

import pickle
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, Sequence

from torch import nn
from torchrl.collectors import Collector
from torchrl.data import ReplayBuffer
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.objectives import LossModule

from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.learning.finetune_state import (buffer_state, load_buffer_state,
                                                       load_finetune_state, rng_state,
                                                       save_finetune_state, set_rng_state)

__all__ = ["FinetuneCheckpointer", "STATE_FILE", "SEED_STRIDE"]

log = get_logger(__name__)

#: the resume point inside ``run_dir``
STATE_FILE = "finetune_state.pt"
#: seeds of a (re)started collector: ``seed + SEED_STRIDE * (batches done + 1)``
SEED_STRIDE = 1000


def _snapshot_env(collector) -> bytes | None:
    """A pickled snapshot of a single-process collector's env and carrier (None if the
    collector runs workers or its env cannot be pickled)."""
    if not isinstance(collector, Collector) or not hasattr(collector, "_carrier"):
        return None
    env = collector.env
    base = env.base_env if isinstance(env, TransformedEnv) else env
    if not isinstance(base, EnvBase):
        return None
    # the env's weak reference to its collector (register_collector) cannot be pickled
    link = env.__dict__.pop("_collector", None)
    try:
        return pickle.dumps({"env": env, "carrier": collector._carrier.clone()})
    except (pickle.PicklingError, TypeError, AttributeError) as err:
        log.warning("fine-tuning resume point without the env snapshot (%s): a resumed run "
                    "starts fresh trajectories", err)
        return None
    finally:
        if link is not None:
            env.__dict__["_collector"] = link


def _restore_env(collector, snapshot: bytes) -> None:
    """Puts a snapshot back into a freshly built single-process collector: its env (which
    the collector reset on construction) is replaced by the saved one, and the carrier
    (the observation the next step starts from) by the saved carrier."""
    snap = pickle.loads(snapshot)
    env = snap["env"]
    env.register_collector(collector)
    collector.env = env
    collector._carrier = snap["carrier"]


class FinetuneCheckpointer:
    """Saves and restores the fine-tuning state of one run directory.

    Args:
        run_dir: the run directory (``finetune_state.pt`` is written there).
        loss: the loss module (its networks, target networks and their parameters).
        optimizers: the actor's and (optional) critic's optimizers (``.actor``, ``.critic``).
        noise: the annealed exploration modules.
        replay_buffer: the replay buffer (only its filled part is saved).
        settings: the loop's :class:`~torchrl_warmstart.learning.finetune.FinetuneSettings`
            (recorded; ``num_workers`` and ``seed`` decide how the collector resumes).

    Attributes:
        counters: ``frames``, ``updates``, ``queries``, ``steps``, ``wall_s`` and
            ``last_ckpt`` (cumulative over resumes).
    """

    def __init__(self, run_dir: str | Path, loss: LossModule, optimizers: Any,
                 noise: Sequence[nn.Module], replay_buffer: ReplayBuffer, settings: Any) -> None:
        self.path = Path(run_dir) / STATE_FILE
        self.loss = loss
        self.optimizers = optimizers
        self.noise = list(noise)
        self.replay_buffer = replay_buffer
        self.settings = settings
        self.counters: dict[str, Any] = {"frames": 0, "updates": 0, "queries": 0, "steps": 0,
                                         "wall_s": 0.0, "last_ckpt": 0}
        self._state: dict | None = None
        self._wall_before = 0.0
        self._t_start = time.time()

    def load(self) -> dict | None:
        """Restores the learner, the noise and the buffer from the resume point, if there is
        one; returns the counters it holds (``None``: a fresh start).

        Raises:
            FinetuneStateError: the resume point is truncated or corrupt (names the file and
                the fix).
        """
        if not self.path.is_file():
            return None
        st = self._state = load_finetune_state(self.path)
        self.loss.load_state_dict(st["loss"])
        self.optimizers.actor.load_state_dict(st["opt_actor"])
        if self.optimizers.critic is not None:
            self.optimizers.critic.load_state_dict(st["opt_critic"])
        for m, sd in zip(self.noise, st["noise"]):
            m.load_state_dict(sd)
        load_buffer_state(self.replay_buffer, st["buffer"])
        self.counters.update(st["counters"])
        log.info("resumed fine-tuning at %d frames / %d updates (%s)", self.counters["frames"],
                 self.counters["updates"], self.path)
        return self.counters

    def restore_collector(self, collector) -> None:
        """Continues ``collector`` where the resume point left it (one process: its env and
        carrier; workers, or a fresh start: new seeds after the batches done), then the
        global RNGs (last: building the collector may draw random numbers)."""
        st, s = self._state, self.settings
        if st is not None and st.get("env_snapshot") is not None and s.num_workers == 1:
            _restore_env(collector, st["env_snapshot"])
            collector.load_state_dict(st["collector"], strict=False)
        else:
            collector.set_seed(s.seed + SEED_STRIDE * (self.counters["frames"]
                                                       // s.frames_per_batch + 1))
        if st is not None:
            set_rng_state(st["rng"])
        self._wall_before = float(self.counters["wall_s"])
        self._t_start = time.time()

    def save(self, collector) -> int:
        """Writes the resume point (atomically); returns its size in bytes."""
        c, s = self.counters, self.settings
        c["wall_s"] = self._wall_before + time.time() - self._t_start
        one = s.num_workers == 1
        state = {"loss": self.loss.state_dict(), "opt_actor": self.optimizers.actor.state_dict(),
                 "opt_critic": (self.optimizers.critic.state_dict()
                                if self.optimizers.critic is not None else None),
                 "noise": [m.state_dict() for m in self.noise],
                 "buffer": buffer_state(self.replay_buffer),
                 "collector": {k: v for k, v in collector.state_dict().items()
                               if k in ("frames", "iter")} if one else None,
                 "env_snapshot": _snapshot_env(collector) if one else None,
                 "counters": dict(c), "settings": asdict(s), "rng": rng_state()}
        n = save_finetune_state(self.path, state)
        log.debug("fine-tuning resume point %s: %.1f MB", self.path, n / 1e6)
        return n
