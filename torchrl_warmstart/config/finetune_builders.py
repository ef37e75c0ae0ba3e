"""Config -> objects for Phase 2 (DDPG + gated DAgger fine-tuning).

The entry-point layer, as in TorchRL's ``sota-implementations/ddpg/utils.py``: each
``make_*`` reads the config group it needs and returns a TorchRL object; the library loop
:func:`~torchrl_warmstart.learning.finetune.finetune` only ever sees the objects and a
:class:`~torchrl_warmstart.learning.finetune.FinetuneSettings`.
:func:`run_finetune` assembles them the way ``train`` does.

Every key is read as ``cfg[group][key]``: the config is the composed (and validated,
:func:`~torchrl_warmstart.infra.config_schema.validate_structure`) train config, whose defaults
live in one place, the structured groups of :mod:`torchrl_warmstart.infra.config_schema` (``loss``,
``buffer``, ``collector``, ``policy``) or the problem's group files (``env``, ``solver``,
``expert``); nothing here repeats them. The run's
:class:`~torchrl_warmstart.problems.Problem` is built once by the caller and passed along
(``problem=``); a builder called without one builds it from the config.

Examples:
    >>> from torchrl_warmstart.config import finetune_builders as fb  # doctest: +SKIP
    >>> parts = fb.make_finetune_parts(cfg, policy, seed=0, lambda_=0.02)  # doctest: +SKIP
    >>> metrics = finetune(**parts, run_dir="runs/demo")  # doctest: +SKIP
"""
from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Any, Callable, Mapping

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import ReplayBuffer
from torchrl.envs import Compose, EnvBase, InitTracker, RewardSum, StepCounter
from torchrl.modules import AdditiveGaussianModule, ValueOperator
from torchrl.objectives import SoftUpdate, ValueEstimators

from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.problems import Problem, make_problem
from torchrl_warmstart.learning.critic import make_critic
from torchrl_warmstart.learning.dagger import DAggerDDPGLoss, make_gated_replay_buffer
from torchrl_warmstart.envs.dagger_gate import DAggerGate
from torchrl_warmstart.envs.resumable import ResumableEnv
from torchrl_warmstart.learning.finetune import (FinetuneOptimizers, FinetuneSettings,
                                                 finetune, make_finetune_collector)

__all__ = ["make_finetune_env", "make_env_factory", "make_exploration", "make_finetune_critic",
           "make_loss", "make_optimizers", "make_replay_buffer", "make_collector",
           "make_finetune_settings", "make_finetune_parts", "make_cost_loss", "run_finetune",
           "check_finetune_capabilities"]

log = get_logger(__name__)

#: worker ``i`` builds its env (its solvers' generators) from ``seed + i * stride``; the
#: collector then reseeds every worker's plant
_WORKER_SEED_STRIDE = 100_003


def _plain(cfg: Mapping) -> dict:
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    return dict(cfg)


def _problem_of(cfg: Mapping, problem: Problem | None) -> Problem:
    """``problem``, or the config's own when the caller has none (built from its groups)."""
    return problem if problem is not None else make_problem(cfg["env"], cfg["solver"],
                                                            cfg["expert"])


def make_finetune_env(cfg: Mapping, seed: int, dagger: bool = True,
                      record_query: bool = False, problem: Problem | None = None
                      ) -> ResumableEnv:
    """The training env: random-start segments of the training scenes, the fast MPC as the
    transform, and the DAgger gate querying the expert when a guess is poor.

    A :class:`~torchrl_warmstart.envs.resumable.ResumableEnv` (a ``TransformedEnv`` that a
    fine-tuning resume point saves mid-episode and continues bit-for-bit).

    With ``dagger=False`` the gate never queries (threshold = inf) but keeps the keys. With
    ``record_query`` (``loss.actor_objective=cost``) a
    :class:`~torchrl_warmstart.envs.plan_query.PlanQueryRecorder` writes each step's
    encoded MPC query (scenes indexed into the training scenes) for the plan cost.
    ``problem``: the run's problem (default: built from ``cfg``'s groups).
    """
    cfg = _plain(cfg)
    problem = _problem_of(cfg, problem)
    scenes = problem.load_scenes(problem.scene_names("train"))
    # sampling solvers draw from their own generator: seed the fast solver and the expert
    solver = problem.make_solver(seed=seed)
    expert = problem.make_expert(seed=seed + 1)
    plant = problem.make_plant(scenes, seed=seed, solver=solver, random_start=True,
                               max_steps=int(cfg["collector"]["max_episode_steps"]))
    threshold = problem.gate_threshold() if dagger else math.inf
    extra = []
    if record_query:
        from torchrl_warmstart.envs.plan_query import PlanQueryRecorder

        extra.append(PlanQueryRecorder(problem, scenes))
    return ResumableEnv(plant, Compose(
        problem.mpc_transform(solver),
        DAggerGate(expert, threshold),
        *extra,
        InitTracker(),
        StepCounter(),
        RewardSum(),
    ))


def make_env_factory(cfg: Mapping, seed: int, dagger: bool = True,
                     record_query: bool = False, problem: Problem | None = None
                     ) -> Callable[[], ResumableEnv]:
    """A picklable factory of :func:`make_finetune_env` (a :func:`functools.partial` of a
    module-level function on the plain config and the run's ``problem``, which pickles
    with its config groups and loaded scenes), as multi-process collectors need.

    Examples:
        >>> import pickle  # doctest: +SKIP
        >>> f = make_env_factory(cfg, seed=0)  # doctest: +SKIP
        >>> env = pickle.loads(pickle.dumps(f))()  # doctest: +SKIP
    """
    return functools.partial(make_finetune_env, _plain(cfg), seed=int(seed), dagger=bool(dagger),
                             record_query=bool(record_query), problem=problem)


def make_exploration(policy: TensorDictModule, action_spec, collector_cfg: Mapping,
                     annealing_frames: int) -> TensorDictSequential:
    """Policy + Gaussian noise on the guess, ``sigma`` in units of each control's bound
    (``collector.exploration_sigma_init`` annealed to ``exploration_sigma_end``)."""
    high = action_spec.space.high[0].tolist()  # (control_dim,): each control's bound
    noise = AdditiveGaussianModule(
        spec=action_spec, sigma_init=float(collector_cfg["exploration_sigma_init"]),
        sigma_end=float(collector_cfg["exploration_sigma_end"]),
        annealing_num_steps=max(int(annealing_frames), 1), mean=0.0, std=high)
    return TensorDictSequential(policy, noise)


def make_finetune_critic(cfg: Mapping, policy: TensorDictModule, env: EnvBase) -> ValueOperator:
    """The critic ``Q(s, U)`` sized from the env's specs, sharing the actor's observation
    normalizer statistics (``policy.critic_hidden`` layers)."""
    obs_dim = env.observation_spec["observation"].shape[-1]
    horizon = env.action_spec.shape[-2]
    high = env.action_spec.space.high[0].clone()
    norm = policy.module.normalizer
    return make_critic(obs_dim, horizon, high, hidden=tuple(cfg["policy"]["critic_hidden"]),
                       obs_mean=norm.mean, obs_std=norm.std)


def make_loss(loss_cfg: Mapping, policy: TensorDictModule, critic: TensorDictModule,
              lambda_: float, action_high: torch.Tensor) -> tuple[DAggerDDPGLoss, SoftUpdate]:
    """DDPG + DAgger loss from the ``loss`` group (labels read from ``"next"``, where the
    gate writes them) and its target-network updater."""
    loss = DAggerDDPGLoss(policy, critic, lambda_=float(lambda_), action_scale=action_high,
                          normalize_q=bool(loss_cfg["normalize_q"]),
                          loss_function=str(loss_cfg["loss_function"]), delay_actor=True,
                          delay_value=True)
    # the label of the guess action[t] is written by the gate at step t, i.e. in "next"
    loss.set_keys(expert_action=("next", "expert", "solution"),
                  expert_valid=("next", "expert", "valid"))
    loss.make_value_estimator(ValueEstimators.TD0, gamma=float(loss_cfg["gamma"]))
    return loss, SoftUpdate(loss, tau=float(loss_cfg["tau"]))


def make_optimizers(loss_cfg: Mapping, loss: DAggerDDPGLoss) -> FinetuneOptimizers:
    """Adam on the actor's and on the critic's parameters (``loss.actor_lr`` / ``critic_lr``)."""
    actor_params = list(loss.actor_network_params.flatten_keys().values())
    critic_params = list(loss.value_network_params.flatten_keys().values())
    return FinetuneOptimizers(
        actor=torch.optim.Adam(actor_params, lr=float(loss_cfg["actor_lr"])),
        critic=torch.optim.Adam(critic_params, lr=float(loss_cfg["critic_lr"])))


def make_replay_buffer(buffer_cfg: Mapping) -> ReplayBuffer:
    """The gated replay buffer from the ``buffer`` group (``capacity``, ``batch_size``,
    ``scratch_dir``: its memory-mapped files go to ``<scratch_dir>/replay_buffer``, emptied
    first, the directory held by this process:
    :func:`~torchrl_warmstart.infra.ownership.claim_scratch_dir`)."""
    from torchrl_warmstart.infra.ownership import claim_scratch_dir

    scratch = buffer_cfg["scratch_dir"]
    return make_gated_replay_buffer(int(buffer_cfg["capacity"]), int(buffer_cfg["batch_size"]),
                                    scratch_dir=claim_scratch_dir(scratch) if scratch else None)


def make_collector(collector_cfg: Mapping, env: EnvBase | Callable[[], EnvBase],
                   policy: TensorDictModule):
    """The collector from the ``collector`` group (``frames_per_batch``, ``num_workers``,
    ``sync``, ``init_random_frames``); ``env`` must be a picklable factory for several
    workers."""
    return make_finetune_collector(env, policy, int(collector_cfg["frames_per_batch"]),
                                   int(collector_cfg["num_workers"]),
                                   int(collector_cfg["init_random_frames"]),
                                   bool(collector_cfg["sync"]))


def make_finetune_settings(collector_cfg: Mapping, seed: int, extra_time_s: float = 0.0,
                           progress_bar: bool = True) -> FinetuneSettings:
    """The loop's :class:`FinetuneSettings` from the ``collector`` group.

    Cheap and side-effect free: call it at start-up to validate the group.

    Raises:
        ValueError: a bad value, named by its ``collector.`` key.
    """
    c = collector_cfg
    try:
        return _settings(c, seed, extra_time_s, progress_bar)
    except ValueError as err:
        raise ValueError(str(err).replace("FinetuneSettings.", "collector.")) from None
    except KeyError as err:
        raise ValueError(f"collector.{err.args[0]} is missing") from None


def _settings(c: Mapping, seed: int, extra_time_s: float, progress_bar: bool
              ) -> FinetuneSettings:
    return FinetuneSettings(
        total_frames=int(c["total_frames"]), frames_per_batch=int(c["frames_per_batch"]),
        utd_ratio=float(c["utd_ratio"]), critic_warmup_frames=int(c["critic_warmup_frames"]),
        init_random_frames=int(c["init_random_frames"]),
        checkpoint_every=int(c["checkpoint_every"]), extra_time_s=float(extra_time_s),
        seed=int(seed), num_workers=int(c["num_workers"]),
        sync=bool(c["sync"]), progress_bar=bool(progress_bar))


def make_finetune_parts(cfg: Mapping, policy: TensorDictModule, seed: int, lambda_: float,
                        extra_time_s: float = 0.0, progress_bar: bool = True,
                        dagger: bool | None = None, problem: Problem | None = None
                        ) -> dict[str, Any]:
    """Every argument of :func:`~torchrl_warmstart.learning.finetune.finetune` but
    ``run_dir`` (and ``resume`` / ``log_fn``), built from the train config.

    Seeds torch with ``seed`` first (the critic's initialization). ``dagger`` defaults to
    ``loss.dagger`` and ``lambda_ < 1`` (with ``lambda_ = 1`` there is no imitation term,
    so the gate never queries). ``problem``: the run's problem, shared by every env and
    the loss (default: built once from ``cfg``'s groups).
    """
    cfg = _plain(cfg)
    problem = _problem_of(cfg, problem)
    torch.manual_seed(int(seed))
    cost_objective = cfg["loss"]["actor_objective"] == "cost"
    if cost_objective:
        lambda_ = float(cfg["loss"]["cost_lambda"])
    if dagger is None:
        dagger = bool(cfg["loss"]["dagger"]) and float(lambda_) < 1.0
    settings = make_finetune_settings(cfg["collector"], seed, extra_time_s, progress_bar)
    factory = make_env_factory(cfg, seed=seed, dagger=dagger, record_query=cost_objective,
                               problem=problem)
    env = factory()
    if cost_objective:
        return _cost_parts(cfg, policy, env, factory, settings, seed, lambda_, dagger, problem)
    critic = make_finetune_critic(cfg, policy, env)
    exploration = make_exploration(policy, env.action_spec, cfg["collector"],
                                   annealing_frames=settings.total_frames)
    loss, updater = make_loss(cfg["loss"], policy, critic, lambda_,
                              env.action_spec.space.high[0].clone())
    if settings.num_workers > 1:
        env.close()  # every worker builds its own env; its solvers get their own seeds
        env = [factory] + [make_env_factory(cfg, seed=seed + _WORKER_SEED_STRIDE * i,
                                            dagger=dagger, problem=problem)
                           for i in range(1, settings.num_workers)]
    return {"env": env, "exploration": exploration,
            "loss": loss, "target_updater": updater,
            "optimizers": make_optimizers(cfg["loss"], loss),
            "replay_buffer": make_replay_buffer(cfg["buffer"]), "settings": settings,
            "batch_metrics": problem.step_metrics}


def make_cost_loss(cfg: Mapping, policy: TensorDictModule, lambda_: float,
                   action_high: torch.Tensor, problem: Problem | None = None):
    """The critic-free :class:`~torchrl_warmstart.learning.plan_cost_loss.PlanCostLoss` of
    ``loss.actor_objective=cost``: the problem's plan cost on the training scenes (the
    scenes the env's recorded queries index), labels read from ``"next"``. ``problem``: the
    run's problem (default: built from ``cfg``'s groups)."""
    from torchrl_warmstart.learning.plan_cost_loss import PlanCostLoss

    cfg = _plain(cfg)
    problem = _problem_of(cfg, problem)
    lc = cfg["loss"]
    loss = PlanCostLoss(policy, problem.plan_cost(problem.scene_names("train")),
                        lambda_=float(lambda_), action_scale=action_high,
                        eps=float(lc["cost_eps"]), transform=str(lc["cost_transform"]),
                        quality_weight=float(lc.get("cost_quality_weight", 0.0)))
    loss.set_keys(expert_action=("next", "expert", "solution"),
                  expert_valid=("next", "expert", "valid"))
    return loss


def _cost_parts(cfg: dict, policy: TensorDictModule, env: EnvBase, factory, settings,
                seed: int, lambda_: float, dagger: bool, problem: Problem) -> dict[str, Any]:
    """:func:`make_finetune_parts` for ``loss.actor_objective=cost``: no critic, no target
    networks, no critic warm-up (the cost's gradient is exact from the first update)."""
    import dataclasses

    settings = dataclasses.replace(settings, critic_warmup_frames=0)
    exploration = make_exploration(policy, env.action_spec, cfg["collector"],
                                   annealing_frames=settings.total_frames)
    loss = make_cost_loss(cfg, policy, lambda_, env.action_spec.space.high[0].clone(), problem)
    params = list(loss.actor_network_params.flatten_keys().values())
    optimizers = FinetuneOptimizers(
        actor=torch.optim.Adam(params, lr=float(cfg["loss"]["cost_lr"])), critic=None)
    if settings.num_workers > 1:
        env.close()
        env = [factory] + [make_env_factory(cfg, seed=seed + _WORKER_SEED_STRIDE * i,
                                            dagger=dagger, record_query=True, problem=problem)
                           for i in range(1, settings.num_workers)]
    return {"env": env, "exploration": exploration, "loss": loss, "target_updater": None,
            "optimizers": optimizers, "replay_buffer": make_replay_buffer(cfg["buffer"]),
            "settings": settings,
            "batch_metrics": problem.step_metrics}


def check_finetune_capabilities(cfg: Mapping, problem: Any) -> None:
    """What fine-tuning will ask of the problem, tried once at start-up (before any work).

    With ``loss.actor_objective=cost`` (``ablation=cost`` / ``self_supervised``) the run
    needs the problem's queries (``query_spec`` / ``encode_query`` / ``decode_query``, the
    ``query_codec``) and its differentiable plan cost: the fine-tuning env is built with
    its query recorder, reset once, and the plan cost is evaluated and differentiated on
    that query from a zero guess, as the first update will. A missing capability is a
    :class:`ConfigError` naming it and the fix, instead of a ``NotImplementedError`` after
    expert data and cloning; a plan cost on a slow path (no batched ``assess_batch``,
    finite differences) is logged with what it costs per update, measured here.

    Raises:
        ConfigError: the problem cannot give what the config asks for.

    Examples:
        >>> check_finetune_capabilities({"ablation": {"rl": False}}, problem=None)
    """
    cfg = _plain(cfg)
    if not cfg["ablation"]["rl"] or cfg["loss"]["actor_objective"] != "cost":
        return
    import time

    from torchrl_warmstart.mpc.plan_cost import slow_path_of

    what = (f"ablation={cfg['ablation']['name']} trains the guess on the solver's plan cost "
            "(loss.actor_objective=cost)")
    names = problem.scene_names("train")
    env = None
    try:
        env = make_finetune_env(cfg, seed=int(cfg["seed"]), dagger=False,
                                record_query=True, problem=problem)
        td = env.reset()
        query = td.get("query").unsqueeze(0)
        cost = problem.plan_cost(names)
        plan = torch.zeros(1, *env.action_spec.shape[-2:], dtype=torch.float32,
                           requires_grad=True)
        t0 = time.perf_counter()
        c, _ = cost(query, plan)
        c.sum().backward()
        per_state = time.perf_counter() - t0
    except NotImplementedError as err:
        raise ConfigError(
            f"{what}, which the {problem.name} problem cannot give: {err}. Set "
            f"{type(problem).__name__}.query_codec (a module with query_spec, encode_query and "
            "decode_query) or override those three methods (docs/bring_your_own_problem.md), "
            "or train on the critic: ablation=full") from err
    finally:
        if env is not None:
            env.close()
    grad = plan.grad
    if c.shape != (1,) or not bool(torch.isfinite(c).all()) or grad is None \
            or not bool(torch.isfinite(grad).all()):
        raise ConfigError(
            f"{what}, but the {problem.name} problem's plan_cost gave cost {c.detach().tolist()} "
            f"and gradient {None if grad is None else 'non-finite'} for a zero guess at a "
            "training start (expected one finite, differentiable cost per query); fix "
            f"{type(problem).__name__}.plan_cost, or train on the critic: ablation=full")
    why = slow_path_of(cost)
    if why is not None:
        batch = int(cfg["buffer"]["batch_size"])
        log.warning("the plan cost takes a slow path (%s): measured %.1f ms per replayed state "
                    "(cost and gradient), so about %.2f s per update of buffer.batch_size=%d",
                    why, per_state * 1e3, per_state * batch, batch)


def run_finetune(cfg: Mapping, policy: TensorDictModule, run_dir: str | Path, seed: int,
                 lambda_: float, extra_time_s: float = 0.0, resume: bool = True,
                 log_fn: Callable[[dict, int], None] | None = None,
                 progress_bar: bool = True, problem: Problem | None = None) -> dict:
    """Builds the fine-tuning objects from ``cfg`` and runs
    :func:`~torchrl_warmstart.learning.finetune.finetune` (``policy`` is trained in place).

    Args:
        cfg: the resolved train config (groups env, solver, expert, loss, buffer,
            collector, policy).
        policy: the actor (from BC, or freshly initialized for ``no_bc``).
        run_dir: where ``finetune_state.pt`` (the resume point) is written.
        seed: seeds torch, the env and the collector.
        lambda_: weight of the DDPG actor loss (1: no imitation, the gate stays off).
        extra_time_s: wall time to keep training after ``total_frames``.
        resume: continue from ``run_dir/finetune_state.pt`` when it exists.
        log_fn: ``log_fn(metrics, step)``.
        progress_bar: a tqdm bar over collected frames.
        problem: the run's problem (``train`` passes the one it validated the config
            with); default: built once from ``cfg``'s groups.

    Returns:
        :func:`finetune`'s final metrics.
    """
    parts = make_finetune_parts(cfg, policy, seed, lambda_, extra_time_s, progress_bar,
                                problem=problem)
    return finetune(**parts, run_dir=run_dir, resume=resume, log_fn=log_fn)
