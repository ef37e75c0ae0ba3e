"""The fine-tuning checkpointer: writes and restores the resume point of one run.

:class:`FinetuneCheckpointer` holds the objects a resumed run continues with (the loss and
its networks, the optimizers, the exploration noise, the replay buffer, the collector), the
loop's counters and its stop rule; :meth:`~FinetuneCheckpointer.save` writes them into
``run_dir/finetune_state.pt`` (:mod:`~torchrl_warmstart.learning.finetune_state`: one
checksummed file, written atomically) and :meth:`~FinetuneCheckpointer.load`,
:meth:`~FinetuneCheckpointer.env` and :meth:`~FinetuneCheckpointer.restore_collector`
put them back.

With one collector process the resume is bit-for-bit, through public TorchRL API only: the
training env is a :class:`~torchrl_warmstart.envs.resumable.ResumableEnv`, pickled
mid-episode with the tensordict the collector steps from next; the resumed collector is
built *from* the unpickled env, whose construction-time ``reset()`` continues the saved
episode instead of starting one; then the collector's frame counters
(:meth:`~torchrl.collectors.Collector.load_state_dict`) and the global RNGs come back. With
worker processes (or an env that is not resumable) the resumed collector starts fresh
trajectories from new seeds (TorchRL's own collector-resume semantics).

Examples:
    >>> ckpt = FinetuneCheckpointer("runs/x", loss, optimizers, noise, rb, settings)  # doctest: +SKIP
    >>> ckpt.load()  # the counters of the resume point, or None    # doctest: +SKIP
    >>> collector = Collector(ckpt.env(env), policy, frames_per_batch=10)  # doctest: +SKIP
    >>> ckpt.restore_collector(collector)  # doctest: +SKIP
"""
from __future__ import annotations

import pickle
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, Sequence

from tensordict import TensorDictBase
from torch import nn
from torchrl.data import ReplayBuffer
from torchrl.envs import EnvBase
from torchrl.objectives import LossModule

from torchrl_warmstart.envs.resumable import ResumableEnv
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
#: the collector state a single-process resume restores
_COLLECTOR_KEYS = ("frames", "iter")


def _env_snapshot(collector) -> bytes | None:
    """The pickled env of a single-process collector, mid-episode (None: the env is not a
    :class:`~torchrl_warmstart.envs.resumable.ResumableEnv`, or it cannot be pickled)."""
    env = getattr(collector, "env", None)
    if not isinstance(env, ResumableEnv) or env.last_output is None:
        return None
    try:
        return ResumableEnv.snapshot(env)
    except (pickle.PicklingError, TypeError, AttributeError) as err:
        log.warning("fine-tuning resume point without the env snapshot (%s): a resumed run "
                    "starts fresh trajectories", err)
        return None


class FinetuneCheckpointer:
    """Saves and restores the fine-tuning state of one run directory, and keeps its counters.

    Args:
        run_dir: the run directory (``finetune_state.pt`` is written there).
        loss: the loss module (its networks, target networks and their parameters).
        optimizers: the actor's and (optional) critic's optimizers (``.actor``, ``.critic``).
        noise: the annealed exploration modules.
        replay_buffer: the replay buffer (only its filled part is saved).
        settings: the loop's :class:`~torchrl_warmstart.learning.finetune.FinetuneSettings`
            (recorded; ``num_workers`` and ``seed`` decide how the collector resumes,
            ``total_frames``, ``extra_time_s`` and ``checkpoint_every`` when the loop stops
            and saves).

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
        self._env_resumed = False
        self._wall_before = 0.0
        self._t_start = time.time()
        self._t_frames_done: float | None = None

    # ------------------------------------------------------------------ resume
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

    def env(self, env: EnvBase) -> EnvBase:
        """The env to build a single-process collector from: the resume point's env, armed
        to continue its episode (:meth:`ResumableEnv.restore
        <torchrl_warmstart.envs.resumable.ResumableEnv.restore>`), else ``env`` itself (a
        fresh start, workers, or a resume point without an env snapshot)."""
        snapshot = self._state.get("env_snapshot") if self._state is not None else None
        if snapshot is None or self.settings.num_workers != 1:
            return env
        try:
            resumed = ResumableEnv.restore(snapshot)
        except (pickle.UnpicklingError, TypeError, AttributeError, ImportError) as err:
            log.warning("the env snapshot of %s cannot be restored (%s): the resumed run "
                        "starts fresh trajectories", self.path, err)
            return env
        self._env_resumed = True
        return resumed

    def restore_collector(self, collector) -> None:
        """Continues ``collector`` where the resume point left it (built from
        :meth:`env`'s resumed env: its frame counters; workers, or a fresh start: new seeds
        after the batches done), then the global RNGs (last: building the collector may
        draw random numbers)."""
        st, s = self._state, self.settings
        if self._env_resumed:
            collector.load_state_dict(st["collector"], strict=False)
        else:
            collector.set_seed(s.seed + SEED_STRIDE * (self.counters["frames"]
                                                       // s.frames_per_batch + 1))
        if st is not None:
            set_rng_state(st["rng"])
        self._wall_before = float(self.counters["wall_s"])
        self._t_start = time.time()

    # ------------------------------------------------------------------ bookkeeping
    def count(self, data: TensorDictBase) -> int:
        """Counts a collected (flat) batch: its frames and its DAgger queries (the
        ``("next", "expert", "valid")`` entries); returns its frames."""
        n = data.numel()
        self.counters["frames"] += n
        self.counters["steps"] += n
        valid = data.get(("next", "expert", "valid"), default=None)
        if valid is not None:
            self.counters["queries"] += int(valid.sum())
        return n

    def already_done(self) -> bool:
        """Whether the resume point is of a finished run (``total_frames`` collected and no
        ``extra_time_s``): the loop collects nothing."""
        return (self.counters["frames"] >= self.settings.total_frames
                and self.settings.extra_time_s <= 0)

    def finished(self) -> bool:
        """Whether the loop stops after this batch: ``total_frames`` collected, and
        ``extra_time_s`` of wall time spent since the first batch that reached them."""
        if self.counters["frames"] < self.settings.total_frames:
            return False
        self._t_frames_done = self._t_frames_done or time.time()
        return time.time() - self._t_frames_done >= self.settings.extra_time_s

    def summary(self, metrics: dict[str, Any]) -> dict[str, Any]:
        """The loop's return value: the cumulative counters and the last batch's
        ``train/...`` metrics."""
        c = self.counters
        return {"frames": c["frames"], "updates": c["updates"], "dagger_queries": c["queries"],
                "dagger_query_rate": c["queries"] / max(c["steps"], 1), "wall_s": c["wall_s"],
                **{k: v for k, v in metrics.items() if k.startswith("train/")}}

    # ------------------------------------------------------------------ save
    def save_if_due(self, collector) -> None:
        """:meth:`save` when ``checkpoint_every`` updates were made since the last one."""
        if self.counters["updates"] - self.counters["last_ckpt"] >= self.settings.checkpoint_every:
            self.save(collector)

    def save(self, collector) -> int:
        """Writes the resume point (atomically); returns its size in bytes."""
        c, s = self.counters, self.settings
        c["last_ckpt"] = c["updates"]
        c["wall_s"] = self._wall_before + time.time() - self._t_start
        one = s.num_workers == 1
        state = {"loss": self.loss.state_dict(), "opt_actor": self.optimizers.actor.state_dict(),
                 "opt_critic": (self.optimizers.critic.state_dict()
                                if self.optimizers.critic is not None else None),
                 "noise": [m.state_dict() for m in self.noise],
                 "buffer": buffer_state(self.replay_buffer),
                 "collector": {k: v for k, v in collector.state_dict().items()
                               if k in _COLLECTOR_KEYS} if one else None,
                 "env_snapshot": _env_snapshot(collector) if one else None,
                 "counters": dict(c), "settings": asdict(s), "rng": rng_state()}
        n = save_finetune_state(self.path, state)
        log.debug("fine-tuning resume point %s: %.1f MB", self.path, n / 1e6)
        return n
