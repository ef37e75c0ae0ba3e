"""Phase 2 (the paper's Algorithm 2): DDPG fine-tuning of the warm start with gated DAgger.

The loop takes built TorchRL objects and reads like TorchRL's
``sota-implementations/ddpg``: a :class:`~torchrl.collectors.Collector` drives the MPC env
(the transform's action is the guess) with the exploration policy (the actor followed by
an :class:`~torchrl.modules.AdditiveGaussianModule`), every batch goes into the replay
buffer, and ``utd_ratio`` gradient updates per collected frame train the
:class:`~torchrl_warmstart.learning.dagger.DAggerDDPGLoss` (a
:class:`~torchrl.objectives.DDPGLoss` with the imitation term on gated expert labels),
followed by a :class:`~torchrl.objectives.SoftUpdate` of the target networks.

Nothing here reads a config: :mod:`torchrl_warmstart.config.finetune_builders` turns one into
the objects and the :class:`FinetuneSettings`.

With ``num_workers > 1`` the env steps (one MPC solve each, plus the DAgger expert's
solves) run in TorchRL's own worker processes (``Collector(num_collectors=N,
sync=True)``); the env is then built in each worker by ``env_factory``, which must be
picklable (a module-level function with plain-data arguments, e.g. a
:func:`functools.partial`). DAgger statistics are counted from the collected data
(``("next", "expert", "valid")``), never from the gate objects, which live in the workers.

The loop below is the whole algorithm: collect a batch, extend the buffer (only the entries
the loss reads: :func:`replay_keys`), run ``updates_per_batch`` updates
(:mod:`~torchrl_warmstart.learning.finetune_updates`: the critic's DDPG update, or the
critic-free cost update), log, checkpoint. Resume is the
:class:`~torchrl_warmstart.learning.finetune_checkpoint.FinetuneCheckpointer`'s: every
``checkpoint_every`` updates (and at the end) the whole state goes to
``run_dir/finetune_state.pt``; with ``num_workers=1`` a resumed run is bit-for-bit the
uninterrupted one (same final weights), with workers the resumed collector starts fresh
trajectories from new seeds (TorchRL's own collector resume semantics).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import torch
from tensordict import NestedKey, TensorDictBase, unravel_key
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import ReplayBuffer
from torchrl.envs import EnvBase
from torchrl.objectives import LossModule, SoftUpdate

from torchrl_warmstart.infra.config_schema import CollectorConfig, TrainConfig
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.learning.dagger import ensure_expert_keys, loss_mask_keys
from torchrl_warmstart.learning.finetune_checkpoint import STATE_FILE, FinetuneCheckpointer
from torchrl_warmstart.learning.finetune_updates import LOGGED, update_for

__all__ = ["FinetuneSettings", "FinetuneOptimizers", "make_finetune_collector", "finetune",
           "replay_keys", "step_metrics", "STATE_FILE"]

log = get_logger(__name__)



@dataclass
class FinetuneSettings:
    """Plain settings of the fine-tuning loop (no objects, no config); the defaults are the
    train config's (:class:`~torchrl_warmstart.infra.config_schema.CollectorConfig`).

    Attributes:
        total_frames: env steps to collect (each one a real MPC solve).
        frames_per_batch: env steps per collector batch (over all workers).
        utd_ratio: gradient updates per collected frame.
        critic_warmup_frames: until this many frames were collected only the critic is
            trained (an untrained critic's gradient would wreck the BC actor).
        init_random_frames: frames collected with random guesses first.
        checkpoint_every: updates between two resume points.
        extra_time_s: wall time to keep training after ``total_frames`` (the ``no_bc``
            ablation gets the expert data-collection time).
        seed: seeds the collector's envs.
        num_workers: collector processes; ``1`` collects in this process.
        sync: with workers, ``True`` gathers every batch from all of them (each collects
            ``frames_per_batch / num_workers`` steps, then waits for the updates);
            ``False`` lets them collect while the learner updates, and each batch is one
            worker's ``frames_per_batch`` steps (TorchRL's ``MultiAsyncCollector``).
        progress_bar: a tqdm bar over collected frames.

    Examples:
        >>> FinetuneSettings(total_frames=300, frames_per_batch=100).updates_per_batch
        50
    """

    total_frames: int
    frames_per_batch: int
    # the defaults are the train config's (``collector.*``, ``seed``, ``progress_bar``),
    # written once, in :mod:`torchrl_warmstart.infra.config_schema`
    utd_ratio: float = CollectorConfig.utd_ratio
    critic_warmup_frames: int = CollectorConfig.critic_warmup_frames
    init_random_frames: int = CollectorConfig.init_random_frames
    checkpoint_every: int = CollectorConfig.checkpoint_every
    extra_time_s: float = 0.0
    seed: int = TrainConfig.seed
    num_workers: int = CollectorConfig.num_workers
    sync: bool = CollectorConfig.sync
    progress_bar: bool = TrainConfig.progress_bar

    def __post_init__(self) -> None:
        for name in ("total_frames", "frames_per_batch", "checkpoint_every", "num_workers"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ValueError(f"FinetuneSettings.{name}={value!r} must be an integer >= 1")
        if self.sync and self.frames_per_batch % self.num_workers:
            raise ValueError(f"frames_per_batch={self.frames_per_batch} must be a multiple of "
                             f"num_workers={self.num_workers} (each worker collects an equal "
                             "share of a batch)")
        if not self.utd_ratio > 0:
            raise ValueError(f"FinetuneSettings.utd_ratio={self.utd_ratio} must be > 0")
        for name in ("critic_warmup_frames", "init_random_frames", "extra_time_s"):
            if getattr(self, name) < 0:
                raise ValueError(f"FinetuneSettings.{name}={getattr(self, name)} must be >= 0")

    @property
    def updates_per_batch(self) -> int:
        """Gradient updates after each collected batch (at least one)."""
        return max(int(round(self.frames_per_batch * float(self.utd_ratio))), 1)


@dataclass
class FinetuneOptimizers:
    """The actor's and the critic's optimizers (as in ``sota-implementations/ddpg``);
    ``critic=None`` for a critic-free loss (``loss.actor_objective=cost``)."""

    actor: torch.optim.Optimizer
    critic: torch.optim.Optimizer | None = None


def make_finetune_collector(env: EnvBase | Callable[[], EnvBase] | Sequence[Callable[[], EnvBase]],
                            policy: TensorDictModuleBase,
                            frames_per_batch: int, num_workers: int = 1,
                            init_random_frames: int = 0, sync: bool = True):
    """The fine-tuning collector: TorchRL's :class:`~torchrl.collectors.Collector`.

    ``num_workers=1`` collects in this process (``env`` may be an env or a factory);
    ``num_workers=N > 1`` starts ``N`` worker processes
    (``Collector([env_factory] * N, num_collectors=N, sync=sync)``), each building its
    env with the (picklable) factory, or with its own of a list of ``N`` factories (e.g.
    seeding each worker's solvers differently): synchronous workers collect ``frames_per_batch / N``
    steps of every batch, asynchronous ones ``frames_per_batch`` each, while the learner
    trains. The collector is endless (``total_frames=-1``): the loop stops it.

    Examples:
        >>> from torchrl.envs import GymEnv  # doctest: +SKIP
        >>> c = make_finetune_collector(lambda: GymEnv("Pendulum-v1"), None, 10)  # doctest: +SKIP
    """
    common = dict(frames_per_batch=int(frames_per_batch), total_frames=-1,
                  init_random_frames=int(init_random_frames))
    if int(num_workers) == 1:
        return Collector(env, policy, **common)
    n = int(num_workers)
    if isinstance(env, EnvBase) or (isinstance(env, Sequence) and any(
            isinstance(e, EnvBase) for e in env)):
        raise TypeError("a multi-process collector (num_workers > 1) needs a picklable env "
                        "factory (a module-level function, e.g. a functools.partial), not a "
                        "built env")
    factories = list(env) if isinstance(env, Sequence) else [env] * n
    if len(factories) != n:
        raise ValueError(f"{len(factories)} env factories for num_workers={n}")
    return Collector(factories, policy, num_collectors=n, sync=bool(sync), **common)


def _built(env: EnvBase | Callable[[], EnvBase] | Sequence[Callable[[], EnvBase]]
           ) -> EnvBase:
    """``env``, or the env its factory (the first of a list of factories) builds."""
    if isinstance(env, EnvBase):
        return env
    return env[0]() if isinstance(env, Sequence) else env()


def _noise_modules(exploration: nn.Module) -> list[nn.Module]:
    """The annealed exploration modules (``AdditiveGaussianModule`` and the like)."""
    return [m for m in exploration.modules()
            if m is not exploration and callable(getattr(m, "step", None))
            and hasattr(m, "sigma")]


def replay_keys(loss: LossModule) -> list[NestedKey] | None:
    """The entries of a collected batch that the replay buffer keeps: what ``loss`` reads.

    A collected batch carries ~50 entries (the MPC's records, the query, the done flags of
    both steps, the collector's ids); the losses read fewer than ten. Storing only those
    makes every ``extend`` and ``sample`` (and the resume point) several times cheaper and
    changes no value: the sampler draws the same indices, the loss sees the same tensors.
    The loss's ``in_keys`` and its loss-mask entries; ``None`` (keep everything) for a loss
    that does not declare ``in_keys``.

    Examples:
        >>> from torchrl.objectives import DDPGLoss  # doctest: +SKIP
        >>> sorted(map(str, replay_keys(DDPGLoss(actor, value))))  # doctest: +SKIP
        ["('next', 'done')", ..., 'action', 'observation']
    """
    try:
        keys = list(loss.in_keys)
    except (AttributeError, NotImplementedError):
        return None
    if not keys:
        return None
    out: list[NestedKey] = []
    for key in (*keys, *loss_mask_keys(loss)):
        key = unravel_key(key)
        if key not in out:
            out.append(key)
    return out


def _kept_keys(loss: LossModule, replay_buffer: ReplayBuffer) -> list[NestedKey] | None:
    """:func:`replay_keys`, or the layout of a buffer restored from a resume point (which may
    have been written with every entry)."""
    if len(replay_buffer):
        return [unravel_key(k) for k in replay_buffer.storage[0].keys(True, True)]
    return replay_keys(loss)


def _mean(values: Sequence[float]) -> float:
    return sum(values) / len(values) if values else float("nan")


def step_metrics(batch: TensorDictBase) -> dict[str, float]:
    """Per-batch env metrics from domain-neutral keys of a collected batch.

    ``train/reward``, ``train/n_evals`` (``("mpc", "n_evals")``), ``train/solve_time_ms``,
    ``train/plan_quality`` (``("mpc", "quality")``), ``train/guess_quality`` (the gate's
    ``("expert", "guess_quality")``) and ``train/dagger_query_rate`` (``("next", "expert", "valid")``); an
    entry is left out when its key is absent.

    Examples:
        >>> from tensordict import TensorDict
        >>> valid = torch.tensor([[True], [False], [False], [False]])
        >>> td = TensorDict({("next", "reward"): torch.ones(4, 1),
        ...                  ("next", "expert", "valid"): valid}, [4])
        >>> step_metrics(td)
        {'train/reward': 1.0, 'train/dagger_query_rate': 0.25}
    """
    nxt = batch["next"]
    out: dict[str, float] = {}

    def first(*keys):
        for k in keys:
            v = nxt.get(k, default=None)
            if v is not None:
                return v
        return None

    reward = first("reward")
    if reward is not None:
        out["train/reward"] = float(reward.float().mean())
    n_evals = first(("mpc", "n_evals"))
    if n_evals is not None:
        out["train/n_evals"] = float(n_evals.float().mean())
    solve_time = first(("mpc", "solve_time"))
    if solve_time is not None:
        out["train/solve_time_ms"] = float(solve_time.float().mean() * 1e3)
    quality = first(("mpc", "quality"))
    if quality is not None:
        out["train/plan_quality"] = float(quality.float().mean())
    guess_q = first(("expert", "guess_quality"))
    if guess_q is not None:
        out["train/guess_quality"] = float(guess_q.float().mean())
    valid = first(("expert", "valid"))
    if valid is not None:
        out["train/dagger_query_rate"] = float(valid.float().mean())
    return out


def _loss_means(logs: Sequence[dict[str, float]]) -> dict[str, float]:
    """``train/<output>``: the mean of each logged loss output over a batch's updates (in
    :data:`~torchrl_warmstart.learning.finetune_updates.LOGGED` order; absent outputs are
    left out)."""
    out = {}
    for k in LOGGED:
        values = [log_[k] for log_ in logs if k in log_]
        if values:
            out[f"train/{k}"] = _mean(values)
    return out


def _batch_log(logs: Sequence[dict[str, float]], data: TensorDictBase,
               batch_metrics: Callable[[TensorDictBase], dict[str, float]] | None,
               noise: Sequence[nn.Module], actor_on: bool, counters: dict, t_sampled: float,
               t_train: float) -> dict[str, Any]:
    """The metrics of one batch: the updates' mean losses (``logs``: one dict per update),
    the env's step metrics, the problem's batch metrics, the exploration scale, the
    counters and the two times."""
    return {**_loss_means(logs),
            **step_metrics(data),
            **({f"train/{k}": v for k, v in batch_metrics(data["next"]).items()}
               if batch_metrics is not None else {}),
            "train/exploration_sigma": float(noise[-1].sigma) if noise else 0.0,
            "train/actor_updates_on": float(actor_on),
            "train/frames": counters["frames"],
            "train/dagger_queries": counters["queries"],
            "time/sampling_s": t_sampled, "time/training_s": t_train}


def finetune(env: EnvBase | Callable[[], EnvBase] | Sequence[Callable[[], EnvBase]],
             exploration: TensorDictModuleBase,
             loss: LossModule, target_updater: SoftUpdate | None, optimizers: FinetuneOptimizers,
             replay_buffer: ReplayBuffer, settings: FinetuneSettings, run_dir: str | Path,
             *, resume: bool = True, log_fn: Callable[[dict, int], None] | None = None,
             batch_metrics: Callable[[TensorDictBase], dict[str, float]] | None = None,
             ) -> dict[str, Any]:
    """Fine-tunes the actor of ``loss`` (and so ``exploration``'s policy) in place.

    Args:
        env: the training env (the MPC transform and the DAgger gate inside, which
            writes ``("next", "expert", ...)``) or a factory building it; with
            ``settings.num_workers > 1`` a picklable factory, or one per worker (each
            worker builds its own env).
        exploration: the collection policy, the actor followed by the noise module(s)
            (their ``step(frames)`` anneals ``sigma``).
        loss: a :class:`~torchrl_warmstart.learning.dagger.DAggerDDPGLoss` (or any DDPG-like
            loss writing ``loss_value``, ``loss_actor`` and optionally ``loss_imitation``)
            with its value estimator made.
        target_updater: the target-network updater of ``loss``.
        optimizers: the actor's and the critic's optimizers.
        replay_buffer: an empty buffer (its layout is fixed by the first batch).
        settings: the loop's plain settings.
        run_dir: where ``finetune_state.pt`` (the resume point) is written.
        resume: continue from ``run_dir/finetune_state.pt`` when it exists.
        log_fn: ``log_fn(metrics, frames)`` with ``train/...`` and ``time/...`` metrics.
        batch_metrics: extra per-batch metrics from the ``"next"`` entries of the collected
            batch (the problem's ``step_metrics``: mean |xte|, hit rate, ...), logged as
            ``train/<name>``.

    Returns:
        Final metrics: ``frames``, ``updates``, ``dagger_queries``, ``dagger_query_rate``,
        ``wall_s`` (all cumulative over resumes) and the last batch's ``train/...``.

    Raises:
        FinetuneStateError: the resume point is truncated or corrupt (names the file and
            the fix).

    Examples:
        >>> from torchrl_warmstart.config import finetune_builders as fb  # doctest: +SKIP
        >>> parts = fb.make_finetune_parts(cfg, policy, seed=0, lambda_=0.02)  # doctest: +SKIP
        >>> finetune(**parts, run_dir="runs/x")  # doctest: +SKIP
    """
    from tqdm.auto import tqdm

    s = settings
    Path(run_dir).mkdir(parents=True, exist_ok=True)
    noise = _noise_modules(exploration)
    ckpt = FinetuneCheckpointer(run_dir, loss, optimizers, noise, replay_buffer, s)
    if resume:
        ckpt.load()
    if s.num_workers == 1:  # the resume point's env (mid-episode), or the one given
        env = ckpt.env(_built(env))
    collector = make_finetune_collector(env, exploration, s.frames_per_batch, s.num_workers,
                                        s.init_random_frames, s.sync)
    ckpt.restore_collector(collector)
    keep = _kept_keys(loss, replay_buffer)
    update = update_for(optimizers)
    counters = ckpt.counters

    bar = tqdm(total=s.total_frames, initial=min(counters["frames"], s.total_frames),
               desc="fine-tune", unit="frame", disable=not s.progress_bar, mininterval=1.0)
    metrics: dict[str, Any] = {}
    sample_time = time.time()
    for data in ([] if ckpt.already_done() else collector):
        t_sampled = time.time() - sample_time
        for m in noise:
            m.step(data.numel())
        data = ensure_expert_keys(data.reshape(-1), *data["action"].shape[-2:])
        replay_buffer.extend(data if keep is None else data.select(*keep, strict=False))
        bar.update(ckpt.count(data))

        t_train = time.time()
        actor_on = counters["frames"] > s.critic_warmup_frames
        logs: list[dict[str, float]] = []
        for _ in range(s.updates_per_batch):
            out = update(loss, replay_buffer.sample(), optimizers, target_updater, actor_on)
            logs.append({k: float(out[k].detach()) for k in LOGGED if k in out.keys()})
        counters["updates"] += len(logs)
        if s.num_workers > 1:
            collector.update_policy_weights_()
        t_train = time.time() - t_train

        metrics = _batch_log(logs, data, batch_metrics, noise, actor_on, counters,
                             t_sampled, t_train)
        if log_fn is not None:
            log_fn(metrics, counters["frames"])
        bar.set_postfix(evals=f"{metrics.get('train/n_evals', float('nan')):.1f}",
                        dagger=f"{metrics.get('train/dagger_query_rate', 0.0):.2f}")
        if ckpt.finished():
            break
        ckpt.save_if_due(collector)
        sample_time = time.time()
    bar.close()
    ckpt.save(collector)
    collector.shutdown()
    return ckpt.summary(metrics)
