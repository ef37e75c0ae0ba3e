"""Behavior cloning of the expert MPC: the policy regresses the expert's full solution.

The loss is the paper's mean squared error between the policy's guess and the expert's
solution ``("expert", "solution")``, computed on controls divided by their bounds
(``u / action_high``, i.e. steer in units of 1.2 rad and throttle in units of 5 m/s^2).
Steer (rad) and throttle (m/s^2) have different units and ranges: in physical units a
throttle error would weigh ``(5 / 1.2)^2 ~ 17`` times a steer error of the same
relative size, and the network would learn the throttle plan at the expense of the
steering that keeps the car on track. Normalized by the bounds, both live in
``[-1, 1]``, which is also the coordinate system the COBYLA solver searches in (its
decision variables are ``u / u_max``), so the loss measures the distance the solver
has to travel from the guess.
"""
from __future__ import annotations

import copy
import importlib.util
import math
import os
import time
from typing import Callable

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule

from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.learning.checkpoint import save_checkpoint
from torchrl_warmstart.learning.policy import WarmStartMLP
from torchrl_warmstart.mpc.warmstart import reads_previous

__all__ = ["previous_expert_plans", "train_bc", "split_indices", "normalized_mse"]

log = get_logger(__name__)


def split_indices(n: int, val_fraction: float, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """A seeded random (train, validation) split of ``range(n)``.

    The validation set gets ``round(val_fraction * n)`` items, at least 1 when
    ``val_fraction > 0`` and ``n > 1``, and never all of them.

    Examples:
        >>> tr, va = split_indices(10, 0.2, seed=0)
        >>> len(tr), len(va), sorted(tr.tolist() + va.tolist()) == list(range(10))
        (8, 2, True)
    """
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
    perm = torch.randperm(n, generator=torch.Generator().manual_seed(int(seed)))
    n_val = int(round(val_fraction * n))
    if val_fraction > 0 and n > 1:
        n_val = min(max(n_val, 1), n - 1)
    else:
        n_val = 0
    return perm[n_val:], perm[:n_val]


def normalized_mse(pred: torch.Tensor, target: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """MSE between ``pred`` and ``target`` (``(..., H, C)``) after dividing both by ``high``.

    Examples:
        >>> high = torch.tensor([1.2, 5.0])
        >>> normalized_mse(torch.tensor([[1.2, 0.0]]), torch.tensor([[0.0, 5.0]]), high).item()
        1.0
    """
    return torch.mean(((pred - target) / high) ** 2)


def _mlp_of(policy: TensorDictModule) -> WarmStartMLP:
    net = getattr(policy, "module", policy)
    if not isinstance(net, WarmStartMLP):
        raise TypeError(f"train_bc expects a policy from make_policy(), got {type(policy).__name__}")
    return net


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def set_postfix(self, **kwargs) -> None:
        pass

    def close(self) -> None:
        pass


def _epoch_bar(epochs: int, enabled: bool):
    """A bar over epochs, advanced as each one ends (``epochs/epochs`` after the last).

    Not ``tqdm(range(...))``: an iterating bar counts an epoch only when the next one
    starts and shows its count only at its own refreshes, so the loss postfix set after
    every epoch redrew ``0/N`` until the end.
    """
    if enabled and importlib.util.find_spec("tqdm") is not None:
        from tqdm.auto import tqdm

        return tqdm(total=epochs, desc="bc", unit="epoch")
    return _NoBar()


@torch.no_grad()
def _eval_loss(net: WarmStartMLP, obs: torch.Tensor, target: torch.Tensor, high: torch.Tensor,
               batch_size: int, prev: torch.Tensor | None = None) -> float:
    if obs.shape[0] == 0:
        return float("nan")
    total = 0.0
    for i in range(0, obs.shape[0], batch_size):
        o, t = obs[i:i + batch_size], target[i:i + batch_size]
        out = net(o) if prev is None else net(o, prev[i:i + batch_size])
        total += float(normalized_mse(out, t, high)) * o.shape[0]
    return total / obs.shape[0]


def train_bc(policy: TensorDictModule, data: TensorDictBase, epochs: int, batch_size: int,
             lr: float, val_fraction: float, seed: int,
             checkpoint_path: str | os.PathLike | None = None,
             log_fn: Callable[[dict, int], None] | None = None,
             progress_bar: bool = True) -> dict:
    """Trains ``policy`` to imitate the expert solutions in ``data`` (in place).

    Steps: drop pairs whose ``("expert", "valid")`` is False; split the rest into train
    and validation sets (seeded); fit the policy's observation normalizer on the
    training observations; minimize :func:`normalized_mse` with Adam in shuffled
    minibatches (seeded); after every epoch evaluate on the validation set and keep the
    best weights (lowest validation loss; the training loss when there is no validation
    set). At the end the policy holds the best weights and, if ``checkpoint_path`` is
    given, so does that checkpoint (it is rewritten atomically at every improvement).

    ``log_fn(metrics, step)`` is called once before training (``step=0``, initial
    losses) and after every epoch (``step`` = epoch number) with ``train/bc_loss``
    (mean training loss of the epoch), ``train/bc_val_loss``, ``train/bc_best_val_loss``,
    ``train/epoch``, ``train/grad_steps``, ``train/lr`` and ``train/epoch_time_s``.

    Args:
        policy: from :func:`~torchrl_warmstart.learning.policy.make_policy`.
        data: ``"observation"`` ``(N, obs_dim)`` and ``("expert", "solution")``
            ``(N, H, 2)`` (optionally ``("expert", "valid")``), e.g. from
            :func:`~torchrl_warmstart.learning.expert.load_expert_data`.
        epochs: passes over the training set (0: only fit the normalizer and evaluate).
        batch_size: minibatch size (capped at the training set size).
        lr: Adam learning rate.
        val_fraction: fraction of pairs held out for validation, in ``[0, 1)``.
        seed: seeds the split and the minibatch order (weights are initialized by
            whoever built the policy).
        checkpoint_path: where the best policy is saved (None: not saved).
        log_fn: metrics callback (e.g. a TorchRL logger's ``log_scalar`` loop).
        progress_bar: a tqdm bar over epochs.

    Returns:
        Final metrics: ``train/bc_loss`` (last epoch), ``train/bc_val_loss`` (best),
        ``train/bc_val_loss_initial``, ``train/bc_best_epoch``, ``train/epochs``,
        ``train/n_train``, ``train/n_val``, ``train/grad_steps``.

    Examples:
        >>> from tensordict import TensorDict
        >>> from torchrl_warmstart.learning.policy import make_policy
        >>> _ = torch.manual_seed(0)
        >>> policy = make_policy(4, 3, torch.tensor([1.2, 5.0]), hidden=(32,))
        >>> obs = torch.randn(256, 4)
        >>> sol = torch.tanh(obs[:, :1, None].expand(256, 3, 2)) * torch.tensor([1.2, 5.0])
        >>> data = TensorDict({"observation": obs, ("expert", "solution"): sol}, [256])
        >>> m = train_bc(policy, data, epochs=30, batch_size=64, lr=3e-3, val_fraction=0.25,
        ...              seed=0, progress_bar=False)
        >>> m["train/bc_val_loss"] < 0.2 * m["train/bc_val_loss_initial"]
        True
    """
    net = _mlp_of(policy)
    if epochs < 0 or batch_size < 1 or lr <= 0:
        raise ValueError(f"train_bc needs epochs >= 0, batch_size >= 1, lr > 0; got {epochs}, "
                         f"{batch_size}, {lr}")
    keys = data.keys(True)
    for key in ("observation", ("expert", "solution")):
        if key not in keys:
            raise KeyError(f"train_bc: data has no {key!r} entry (expected expert data from "
                           "collect_expert_data / load_expert_data)")
    try:
        dev = next(net.parameters()).device
    except StopIteration:  # pragma: no cover - the MLP always has parameters
        dev = torch.device("cpu")
    obs = data.get("observation").reshape(-1, net.obs_dim).float()
    target = data.get(("expert", "solution")).float()
    target = target.reshape(obs.shape[0], net.horizon, net.control_dim)
    residual = reads_previous(net)
    if residual:  # the previous plan each guess corrects (see previous_expert_plans)
        if ("mpc", "solution") not in keys:
            raise KeyError("train_bc: a residual policy needs the previous plan ('mpc', "
                           "'solution') in the data (learning.bc.previous_expert_plans)")
        prev = data.get(("mpc", "solution")).float().reshape(target.shape)
    else:
        prev = torch.zeros(obs.shape[0], 0)
    if ("expert", "valid") in keys:
        valid = data.get(("expert", "valid")).reshape(obs.shape[0]).bool()
        obs, target, prev = obs[valid], target[valid], prev[valid]
    finite = torch.isfinite(obs).all(-1) & torch.isfinite(target).flatten(1).all(-1)
    if not bool(finite.all()):
        log.warning("train_bc: dropping %d pair(s) with non-finite values", int((~finite).sum()))
        obs, target, prev = obs[finite], target[finite], prev[finite]
    n = obs.shape[0]
    if n < 1:
        raise ValueError("train_bc: no valid pair in data")
    tr, va = split_indices(n, float(val_fraction), seed)
    obs_tr, tgt_tr = obs[tr].to(dev), target[tr].to(dev)
    obs_va, tgt_va = obs[va].to(dev), target[va].to(dev)
    prev_tr = prev[tr].to(dev) if residual else None
    prev_va = prev[va].to(dev) if residual else None
    high = net.action_high.to(dev)
    net.normalizer.fit(obs_tr)
    batch_size = min(int(batch_size), obs_tr.shape[0])
    eval_bs = max(batch_size, 4096)
    has_val = obs_va.shape[0] > 0
    gen = torch.Generator().manual_seed(int(seed) + 1)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    config = {"epochs": int(epochs), "batch_size": batch_size, "lr": float(lr),
              "val_fraction": float(val_fraction), "seed": int(seed), "n_train": int(len(tr)),
              "n_val": int(len(va))}

    net.eval()
    train0 = _eval_loss(net, obs_tr, tgt_tr, high, eval_bs, prev_tr)
    val0 = _eval_loss(net, obs_va, tgt_va, high, eval_bs, prev_va) if has_val else train0
    best, best_epoch, best_train = val0, 0, train0
    best_state = copy.deepcopy(net.state_dict())
    grad_steps = 0
    if log_fn is not None:
        log_fn({"train/bc_loss": train0, "train/bc_val_loss": val0,
                "train/bc_best_val_loss": best, "train/epoch": 0, "train/grad_steps": 0,
                "train/lr": float(lr)}, 0)
    log.info("behavior cloning: %d train / %d val pairs, %d epochs, batch %d, lr %g; initial "
             "loss %.4f (val %.4f)", len(tr), len(va), epochs, batch_size, lr, train0, val0)

    def save(epoch: int, train_loss: float) -> None:
        if checkpoint_path is not None:
            save_checkpoint(checkpoint_path, policy, {
                "source": "bc", "epoch": epoch, "train/bc_loss": train_loss,
                "train/bc_val_loss": best, "bc": config})

    save(0, train0)
    train_loss = train0
    bar = _epoch_bar(int(epochs), progress_bar)
    for epoch in range(1, int(epochs) + 1):
        t0 = time.perf_counter()
        net.train()
        perm = torch.randperm(obs_tr.shape[0], generator=gen).to(dev)
        total, count = 0.0, 0
        for i in range(0, perm.numel(), batch_size):
            idx = perm[i:i + batch_size]
            out = net(obs_tr[idx]) if not residual else net(obs_tr[idx], prev_tr[idx])
            loss = normalized_mse(out, tgt_tr[idx], high)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            grad_steps += 1
            total += float(loss.detach()) * idx.numel()
            count += idx.numel()
        train_loss = total / max(count, 1)
        if not math.isfinite(train_loss):
            log.warning("train_bc: training loss became %s at epoch %d; stopping and keeping the "
                        "best weights (epoch %d)", train_loss, epoch, best_epoch)
            break
        net.eval()
        val = _eval_loss(net, obs_va, tgt_va, high, eval_bs, prev_va) if has_val else train_loss
        if val < best:
            best, best_epoch, best_train = val, epoch, train_loss
            best_state = copy.deepcopy(net.state_dict())
            save(epoch, train_loss)
        metrics = {"train/bc_loss": train_loss, "train/bc_val_loss": val,
                   "train/bc_best_val_loss": best, "train/epoch": epoch,
                   "train/grad_steps": grad_steps, "train/lr": float(lr),
                   "train/epoch_time_s": time.perf_counter() - t0}
        bar.set_postfix(loss=f"{train_loss:.4f}", val=f"{val:.4f}", best=f"{best:.4f}",
                        refresh=False)
        bar.update(1)
        if log_fn is not None:
            log_fn(metrics, epoch)
        log.debug("bc epoch %d: loss %.5f val %.5f", epoch, train_loss, val)
    bar.close()
    net.load_state_dict(best_state)
    net.eval()
    save(best_epoch, best_train)
    log.info("behavior cloning done: best val loss %.4f at epoch %d (initial %.4f)", best,
             best_epoch, val0)
    return {"train/bc_loss": train_loss, "train/bc_val_loss": best,
            "train/bc_val_loss_initial": val0, "train/bc_best_epoch": best_epoch,
            "train/epochs": int(epochs), "train/n_train": int(len(tr)),
            "train/n_val": int(len(va)), "train/grad_steps": grad_steps}


def previous_expert_plans(data: TensorDictBase) -> TensorDictBase:
    """Adds ``("mpc", "solution")``, the plan a residual policy corrects, to expert data:
    the expert's solution of the previous step of the same episode (zeros at an episode's
    first step, as the MPC transform's entry at a reset), so that behaviour cloning sees
    the input the policy sees in closed loop (where it is the fast MPC's solution).

    Examples:
        >>> from tensordict import TensorDict
        >>> d = TensorDict({("expert", "solution"): torch.arange(3.).view(3, 1, 1).expand(3, 2, 2),
        ...                 ("episode", "shard"): torch.zeros(3, 1, dtype=torch.long),
        ...                 ("episode", "id"): torch.tensor([[0], [0], [1]]),
        ...                 ("episode", "step"): torch.tensor([[0], [1], [0]])}, [3])
        >>> previous_expert_plans(d)["mpc", "solution"][:, 0, 0].tolist()
        [0.0, 0.0, 0.0]
    """
    sol = data.get(("expert", "solution"))
    ep = [data.get(("episode", k)).reshape(-1) for k in ("shard", "id", "step")]
    prev = torch.zeros_like(sol)
    same = (ep[0][1:] == ep[0][:-1]) & (ep[1][1:] == ep[1][:-1]) & (ep[2][1:] == ep[2][:-1] + 1)
    prev[1:][same] = sol[:-1][same]
    data.set(("mpc", "solution"), prev)
    return data
