"""Phase 2 (the paper's Algorithm 2): DDPG fine-tuning of the warm start with gated DAgger.

Built from TorchRL pieces: :class:`~torchrl.collectors.Collector` drives the MPC env
(the transform's action is the guess), :class:`~torchrl.modules.AdditiveGaussianModule`
explores around the policy's guess, :class:`DAggerDDPGLoss` (a
:class:`~torchrl.objectives.DDPGLoss`) adds the imitation term on gated expert labels,
:class:`~torchrl.objectives.SoftUpdate` tracks the target networks. The loop reads like
TorchRL's ``sota-implementations/ddpg``.
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Callable, Mapping

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.collectors import Collector
from torchrl.envs import Compose, InitTracker, RewardSum, StepCounter, TransformedEnv
from torchrl.modules import AdditiveGaussianModule
from torchrl.objectives import SoftUpdate, ValueEstimators

from torchrl_warmstart._logging import atomic_write, get_logger
from torchrl_warmstart.problems import make_problem
from torchrl_warmstart.envs.mpc_transform import MPCTransform
from torchrl_warmstart.learning.critic import make_critic
from torchrl_warmstart.learning.dagger import (DAggerDDPGLoss, ensure_expert_keys,
                                               make_gated_replay_buffer)
from torchrl_warmstart.learning.dagger_gate import DAggerGate

__all__ = ["make_finetune_env", "make_exploration", "make_loss", "finetune"]

log = get_logger(__name__)


def make_finetune_env(cfg: Mapping, seed: int, dagger: bool = True) -> TransformedEnv:
    """The training env: random-start segments of the training tracks, the fast MPC as the
    transform, and the DAgger gate querying the expert when a guess is poor.

    With ``dagger=False`` the gate never queries (threshold = inf) but keeps the keys.
    """
    problem = make_problem(cfg["env"], cfg["solver"], cfg["expert"])
    scenes = problem.load_scenes(problem.scene_names("train"))
    # sampling solvers draw from their own generator: seed the fast solver and the expert
    solver = problem.make_solver(seed=seed)
    expert = problem.make_expert(seed=seed + 1)
    plant = problem.make_plant(scenes, seed=seed, solver=solver, random_start=True,
                               max_steps=int(cfg["collector"]["max_episode_steps"]))
    threshold = problem.gate_threshold() if dagger else math.inf
    return TransformedEnv(plant, Compose(
        MPCTransform(solver, reward_mode=problem.reward_mode()),
        DAggerGate(expert, threshold),
        InitTracker(),
        StepCounter(),
        RewardSum(),
    ))


def make_exploration(policy: TensorDictModule, env: TransformedEnv, collector_cfg: Mapping,
                     annealing_frames: int) -> TensorDictSequential:
    """Policy + Gaussian noise on the guess, ``sigma`` in units of each control's bound."""
    high = env.action_spec.space.high[0].tolist()  # (m,): one bound per control
    noise = AdditiveGaussianModule(
        spec=env.action_spec, sigma_init=float(collector_cfg["exploration_sigma_init"]),
        sigma_end=float(collector_cfg["exploration_sigma_end"]),
        annealing_num_steps=max(int(annealing_frames), 1), mean=0.0, std=high)
    return TensorDictSequential(policy, noise)


def make_loss(cfg: Mapping, policy: TensorDictModule, critic: TensorDictModule,
              lambda_: float, action_high: torch.Tensor) -> tuple[DAggerDDPGLoss, SoftUpdate]:
    """DDPG + DAgger loss (labels read from ``next``, where the gate writes them) and its
    target-network updater."""
    loss = DAggerDDPGLoss(policy, critic, lambda_=float(lambda_), action_scale=action_high,
                          normalize_q=bool(cfg["loss"].get("normalize_q", True)),
                          loss_function=str(cfg["loss"]["loss_function"]), delay_actor=True,
                          delay_value=True)
    # the label of the guess action[t] is written by the gate at step t, i.e. in "next"
    loss.set_keys(expert_action=("next", "expert", "solution"),
                  expert_valid=("next", "expert", "valid"))
    loss.make_value_estimator(ValueEstimators.TD0, gamma=float(cfg["loss"]["gamma"]))
    return loss, SoftUpdate(loss, tau=float(cfg["loss"]["tau"]))


def _rng_state() -> dict:
    return {"torch": torch.get_rng_state()}


def finetune(cfg: Mapping, policy: TensorDictModule, run_dir: str | Path, seed: int,
             lambda_: float, extra_time_s: float = 0.0, resume: bool = True,
             log_fn: Callable[[dict, int], None] | None = None,
             progress_bar: bool = True) -> dict:
    """Fine-tunes ``policy`` in place; checkpoints every ``collector.checkpoint_every`` updates.

    Args:
        cfg: the resolved train config (groups env, solver, expert, loss, buffer, collector).
        policy: the actor (from BC, or freshly initialized for ``no_bc``).
        run_dir: where ``finetune_state.pt`` (resume point) is written.
        seed: seeds torch, the env and the collector.
        lambda_: weight of the DDPG actor loss (1: no imitation, the gate stays off).
        extra_time_s: wall time to keep training after ``total_frames`` (the ``no_bc``
            ablation gets the expert data-collection time).
        resume: continue from ``run_dir/finetune_state.pt`` when it exists.
        log_fn: ``log_fn(metrics, step)`` with ``train/...`` and ``time/...`` metrics.
        progress_bar: tqdm bar over collected frames.

    Returns:
        Final metrics (frames, updates, DAgger query rate, wall times).
    """
    from tqdm.auto import tqdm

    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    col = cfg["collector"]
    torch.manual_seed(seed)
    dagger = bool(cfg["loss"].get("dagger", True)) and float(lambda_) < 1.0
    env = make_finetune_env(cfg, seed=seed, dagger=dagger)
    problem = make_problem(cfg["env"], cfg["solver"], cfg["expert"])
    obs_dim = env.observation_spec["observation"].shape[-1]
    horizon = env.action_spec.shape[-2]
    high = env.action_spec.space.high[0].clone()
    norm = policy.module.normalizer
    critic = make_critic(obs_dim, horizon, high, hidden=tuple(cfg["policy"]["critic_hidden"]),
                         obs_mean=norm.mean, obs_std=norm.std)
    total_frames = int(col["total_frames"])
    exploration = make_exploration(policy, env, col, annealing_frames=total_frames)
    loss, updater = make_loss(cfg, policy, critic, lambda_, high)
    actor_params = list(loss.actor_network_params.flatten_keys().values())
    critic_params = list(loss.value_network_params.flatten_keys().values())
    opt_actor = torch.optim.Adam(actor_params, lr=float(cfg["loss"]["actor_lr"]))
    opt_critic = torch.optim.Adam(critic_params, lr=float(cfg["loss"]["critic_lr"]))
    buf_cfg = cfg["buffer"]
    rb = make_gated_replay_buffer(int(buf_cfg["capacity"]), int(buf_cfg["batch_size"]),
                                  scratch_dir=buf_cfg.get("scratch_dir"))

    state_path = run_dir / "finetune_state.pt"
    rb_path = run_dir / "finetune_buffer"
    frames = updates = 0
    wall_done = 0.0
    if resume and state_path.is_file():
        st = torch.load(state_path, weights_only=False)
        loss.load_state_dict(st["loss"])
        opt_actor.load_state_dict(st["opt_actor"])
        opt_critic.load_state_dict(st["opt_critic"])
        exploration[-1].load_state_dict(st["exploration"])
        frames, updates, wall_done = st["frames"], st["updates"], st["wall_s"]
        torch.set_rng_state(st["rng"]["torch"])
        if rb_path.is_dir():
            rb.loads(str(rb_path))
        log.info("resumed fine-tuning at %d frames / %d updates", frames, updates)

    def save_state() -> None:
        if len(rb):
            rb.dumps(str(rb_path))
        st = {"loss": loss.state_dict(), "opt_actor": opt_actor.state_dict(),
              "opt_critic": opt_critic.state_dict(), "exploration": exploration[-1].state_dict(),
              "frames": frames, "updates": updates, "wall_s": wall_done + (time.time() - t_start),
              "rng": _rng_state()}
        atomic_write(state_path, lambda p: torch.save(st, p))

    fpb = int(col["frames_per_batch"])
    num_updates = max(int(round(fpb * float(col["utd_ratio"]))), 1)
    ckpt_every = int(col["checkpoint_every"])
    # An untrained critic's gradient would wreck the BC policy in the first updates:
    # train the critic alone until it has seen critic_warmup_frames transitions.
    warmup = int(col.get("critic_warmup_frames", 0))
    collector = Collector(env, exploration, frames_per_batch=fpb, total_frames=-1,
                          init_random_frames=int(col.get("init_random_frames", 0)))
    collector.set_seed(seed + 1000 * (frames // fpb + 1))
    bar = tqdm(total=total_frames, initial=min(frames, total_frames), desc="fine-tune",
               unit="frame", disable=not progress_bar, mininterval=1.0)
    t_start = time.time()
    t_frames_done = None  # wall time when total_frames was reached
    n_queries = n_steps = 0
    metrics: dict[str, Any] = {}
    last_ckpt = updates
    sample_time = time.time()
    for data in collector:
        t_sampled = time.time() - sample_time
        exploration[-1].step(data.numel())
        data = ensure_expert_keys(data.reshape(-1), horizon, env.action_spec.shape[-1])
        rb.extend(data)
        frames += data.numel()
        bar.update(data.numel())
        valid = data["next", "expert", "valid"]
        n_queries += int(valid.sum())
        n_steps += data.numel()
        t_train = time.time()
        a_losses, i_losses, q_losses, i_frac = [], [], [], []
        for _ in range(num_updates):
            sample = rb.sample()
            out = loss(sample)
            actor_on = frames > warmup
            total = out["loss_value"]
            if actor_on:
                total = total + out["loss_actor"] + out["loss_imitation"]
            opt_actor.zero_grad()
            opt_critic.zero_grad()
            total.backward()
            opt_critic.step()
            if actor_on:
                opt_actor.step()
            updater.step()
            updates += 1
            q_losses.append(out["loss_value"].item())
            a_losses.append(out["loss_actor"].item())
            i_losses.append(out["loss_imitation"].item())
            i_frac.append(float(out["imitation_fraction"]))
        t_train = time.time() - t_train
        nxt = data["next"]
        metrics = {
            "train/loss_value": sum(q_losses) / len(q_losses),
            "train/loss_actor": sum(a_losses) / len(a_losses),
            "train/loss_imitation": sum(i_losses) / len(i_losses),
            "train/imitation_fraction": sum(i_frac) / len(i_frac),
            "train/reward": float(nxt["reward"].mean()),
            "train/n_evals": float(nxt["mpc", "n_evals"].float().mean()),
            "train/solve_time_ms": float(nxt["mpc", "solve_time"].mean() * 1e3),
            **{f"train/{k}": v for k, v in problem.step_metrics(nxt).items()},
            "train/guess_quality": float(nxt["expert", "guess_quality"].mean()),
            "train/dagger_query_rate": float(valid.float().mean()),
            "train/exploration_sigma": float(exploration[-1].sigma),
            "train/actor_updates_on": float(frames > warmup),
            "train/frames": frames,
            "time/sampling_s": t_sampled,
            "time/training_s": t_train,
        }
        if log_fn is not None:
            log_fn(metrics, frames)
        bar.set_postfix(evals=f"{metrics['train/n_evals']:.1f}",
                        dagger=f"{metrics['train/dagger_query_rate']:.2f}")
        if updates - last_ckpt >= ckpt_every:
            save_state()
            last_ckpt = updates
        if frames >= total_frames:
            if t_frames_done is None:
                t_frames_done = time.time()
            if time.time() - t_frames_done >= extra_time_s:
                break
        sample_time = time.time()
    collector.shutdown()
    bar.close()
    save_state()
    return {"frames": frames, "updates": updates,
            "dagger_queries": n_queries, "dagger_query_rate": n_queries / max(n_steps, 1),
            "wall_s": wall_done + time.time() - t_start, **{k: v for k, v in metrics.items()
                                                             if k.startswith("train/")}}
