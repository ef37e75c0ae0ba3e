"""Phase 2 of the paper: DDPG on the MPC env plus DAgger-style imitation of an expert.

The loss is ``L = lambda * L_actor + (1 - lambda) * L_imitation`` (Li et al., "Faster
Model Predictive Control via Self-Supervised Initialization Learning"): the DDPG actor
loss (the critic's value of the guess) and the mean squared error between the actor's
guess and the expert solver's solution, the latter taken only over the samples the
:class:`~torchrl_warmstart.envs.dagger_gate.DAggerGate` labelled (those whose
guess was worse than its threshold).

Where the labels live. The gate writes its outputs into ``"next"`` (like the MPC
transform's ``("mpc", ...)``): in a rollout, the label of the transition at index ``t``
(the expert's solution for the state the guess ``action[t]`` was made at) is
``("next", "expert", "solution")[t]``; the root ``("expert", "solution")[t]`` is the
label of step ``t - 1`` carried over by :func:`~torchrl.envs.utils.step_mdp` (zeros
after a reset). :class:`DAggerDDPGLoss` reads ``("expert", "solution")`` and
``("expert", "valid")`` by default, so either call :func:`align_expert_labels` on the
collected data before extending the buffer (this module's convention), or point the
loss at the ``"next"`` entries with ``loss.set_keys(expert_action=("next", "expert",
"solution"), expert_valid=("next", "expert", "valid"))``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, dispatch
from tensordict.utils import NestedKey, unravel_key
from torchrl.data import LazyMemmapStorage, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers.samplers import RandomSampler
from torchrl.objectives import DDPGLoss, LossModule
from torchrl.objectives.common import AUTO_LOSS_MASK_KEYS

from torchrl_warmstart.infra.io import check_free_space
from torchrl_warmstart.infra.logging import get_logger

__all__ = [
    "DAggerDDPGLoss",
    "EXPERT_KEYS",
    "GUESS_QUALITY_KEY",
    "align_expert_labels",
    "ensure_expert_keys",
    "loss_mask_keys",
    "make_gated_replay_buffer",
]

log = get_logger(__name__)

#: the gate's measure of a guess's plan quality, in the problem's own unit
GUESS_QUALITY_KEY = "guess_quality"
#: the entries :class:`~torchrl_warmstart.envs.dagger_gate.DAggerGate` writes under
#: ``"expert"``, with their per-sample shapes (``H`` for ``"solution"``) and dtypes
EXPERT_KEYS = ("solution", "valid", GUESS_QUALITY_KEY, "solve_time")


def loss_mask_keys(loss: LossModule) -> tuple[NestedKey, ...]:
    """The input entries a TorchRL loss reads as loss masks, from its public
    :attr:`~torchrl.objectives.LossModule.loss_mask_key`: none (``None``), TorchRL's own
    validity masks (``"auto"``: :data:`torchrl.objectives.common.AUTO_LOSS_MASK_KEYS`) or
    that one entry.

    Examples:
        >>> loss_mask_keys(DAggerDDPGLoss(actor, value))  # doctest: +SKIP
        (('collector', 'mask'), 'shifted_valid')
    """
    key = getattr(loss, "loss_mask_key", None)
    if key is None:
        return ()
    if isinstance(key, str) and key == "auto":
        return tuple(AUTO_LOSS_MASK_KEYS)
    return (key,)


def _expert_zeros(batch_size: torch.Size, horizon: int, control_dim: int,
                  device: torch.device | None, quality_key: str) -> dict[str, torch.Tensor]:
    b = tuple(batch_size)
    return {
        "solution": torch.zeros(*b, horizon, control_dim, dtype=torch.float32, device=device),
        "valid": torch.zeros(*b, 1, dtype=torch.bool, device=device),
        quality_key: torch.zeros(*b, 1, dtype=torch.float32, device=device),
        "solve_time": torch.zeros(*b, 1, dtype=torch.float32, device=device),
    }


class DAggerDDPGLoss(DDPGLoss):
    """DDPG loss with a masked imitation term: ``lambda * L_actor + (1 - lambda) * L_imit``.

    Output (a TensorDict, sum the ``loss_*`` entries for the objective):

    - ``loss_actor``: ``lambda_`` times DDPG's actor loss (``-Q(s, pi(s))``).
    - ``loss_imitation``: ``(1 - lambda_)`` times ``imitation_mse``.
    - ``loss_value``: DDPG's critic loss, unscaled.
    - diagnostics (not losses): ``imitation_mse`` (raw), ``imitation_fraction`` (share of
      the batch with a valid label), and DDPG's ``pred_value``, ``target_value``,
      ``td_error``, ``pred_value_max``, ``target_value_max``.

    As in TorchRL's ``sota-implementations/ddpg``, the actor optimizer steps on
    ``loss_actor + loss_imitation`` and the critic optimizer on ``loss_value``:
    ``loss_imitation`` only reaches the actor's parameters, ``loss_actor`` only the
    actor's (the critic is read with detached parameters), ``loss_value`` only the
    critic's. The inherited methods ``loss.loss_actor(td)`` and ``loss.loss_value(td)``
    return DDPG's unscaled terms; :meth:`loss_imitation` the unscaled MSE.

    The imitation MSE. For every sample the actor's guess ``a`` and the expert label
    ``e`` (both ``(..., H, 2)``) are divided by ``action_scale`` and averaged,
    ``mean(((a - e) / action_scale) ** 2)`` over the control dims; the MSE is the mean of
    that over the samples whose ``expert_valid`` flag is ``True`` (and, like DDPG's
    terms, that TorchRL's automatic loss masks such as ``("collector", "mask")`` keep).
    Dividing by the action bounds (pass ``env.action_spec.space.high``, shape ``(H, 2)``,
    or ``torch.tensor([steer_max, throttle_max])``) makes a steering error of 1.2 rad and a
    throttle error of 5 m/s^2 weigh the same; with the default (ones) the throttle, on a
    ~4x larger scale, would dominate. When no sample of the batch is valid the MSE is
    exactly 0 and its gradient exactly zero (no NaN); invalid samples never contribute,
    whatever their label holds (zeros, garbage or NaN). The imitation term ignores
    prioritized-replay weights and ``reduction`` (it is always a masked mean).

    Args:
        actor_network: the deterministic warm-start policy (writes ``"action"``).
        value_network: the Q-value operator (reads the observation and ``"action"``).
        lambda_: weight of the actor loss in ``[0, 1]``; ``1`` is plain DDPG ("no
            DAgger"), ``0`` pure imitation.
        action_scale: the per-control normalization of the MSE, shape ``(2,)`` or
            ``(H, 2)`` (default: ones).
        normalize_q: divide the DDPG actor loss ``-Q`` by its detached mean magnitude
            (as TD3+BC does), so that ``lambda_`` balances two terms of similar scale.
        **kwargs: forwarded to :class:`~torchrl.objectives.DDPGLoss` (``loss_function``,
            ``delay_actor``, ``delay_value``, ``separate_losses``, ``reduction``,
            ``use_prioritized_weights``). The discount is set as for DDPG, with
            ``loss.make_value_estimator(ValueEstimators.TD0, gamma=...)``.

    Raises:
        ValueError: ``lambda_`` outside ``[0, 1]`` or ``action_scale`` not positive.

    Tensordict keys (``set_keys``): DDPG's plus ``action`` (the actor's output,
    ``"action"``), ``expert_action`` (``("expert", "solution")``) and ``expert_valid``
    (``("expert", "valid")``, shape ``batch + (1,)`` or ``batch``). See the module
    docstring for where a rollout holds its labels.

    Examples:
        >>> from torch import nn
        >>> from torchrl.data import Bounded
        >>> from torchrl.modules import Actor, ValueOperator
        >>> from torchrl.objectives import SoftUpdate, ValueEstimators
        >>> H, n_obs = 25, 8
        >>> high = torch.tensor([1.2, 5.0]).expand(H, 2)
        >>> spec = Bounded(-high, high, (H, 2))
        >>> actor = Actor(nn.Sequential(nn.Linear(n_obs, 2 * H), nn.Unflatten(-1, (H, 2))),
        ...               spec=spec)
        >>> class Q(nn.Module):
        ...     def __init__(self):
        ...         super().__init__()
        ...         self.lin = nn.Linear(n_obs + 2 * H, 1)
        ...     def forward(self, obs, act):
        ...         return self.lin(torch.cat([obs, act.flatten(-2)], -1))
        >>> value = ValueOperator(Q(), in_keys=["observation", "action"])
        >>> loss = DAggerDDPGLoss(actor, value, lambda_=0.5, action_scale=high)
        >>> loss.make_value_estimator(ValueEstimators.TD0, gamma=0.99)
        >>> updater = SoftUpdate(loss, tau=0.005)
        >>> B = 4
        >>> data = TensorDict({
        ...     "observation": torch.randn(B, n_obs), "action": spec.rand((B,)),
        ...     ("expert", "solution"): spec.rand((B,)),
        ...     ("expert", "valid"): torch.tensor([[True], [False], [True], [False]]),
        ...     ("next", "observation"): torch.randn(B, n_obs),
        ...     ("next", "reward"): torch.randn(B, 1),
        ...     ("next", "done"): torch.zeros(B, 1, dtype=torch.bool),
        ...     ("next", "terminated"): torch.zeros(B, 1, dtype=torch.bool)}, [B])
        >>> out = loss(data)
        >>> out["imitation_fraction"].item()
        0.5
        >>> (out["loss_actor"] + out["loss_imitation"]).backward()  # the actor's step
    """

    @dataclass
    class _AcceptedKeys(DDPGLoss._AcceptedKeys):
        """Maintains default values for all configurable tensordict keys.

        DDPG's keys (``state_action_value``, ``priority``, ``reward``, ``done``,
        ``terminated``, ``priority_weight``) plus:

        Attributes:
            action (NestedKey): where the actor writes its guess. Defaults to ``"action"``.
            expert_action (NestedKey): the expert's label, same shape as the action.
                Defaults to ``("expert", "solution")``.
            expert_valid (NestedKey): whether the sample has a label (bool, shape
                ``batch + (1,)`` or ``batch``). Defaults to ``("expert", "valid")``.
        """

        action: NestedKey = "action"
        expert_action: NestedKey = ("expert", "solution")
        expert_valid: NestedKey = ("expert", "valid")

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys
    out_keys = [
        "loss_actor",
        "loss_imitation",
        "loss_value",
        "imitation_mse",
        "imitation_fraction",
        "pred_value",
        "target_value",
        "pred_value_max",
        "target_value_max",
    ]

    def __init__(self, actor_network: TensorDictModule, value_network: TensorDictModule, *,
                 lambda_: float = 0.5, action_scale: torch.Tensor | None = None,
                 normalize_q: bool = False, **kwargs) -> None:
        super().__init__(actor_network, value_network, **kwargs)
        self.lambda_ = lambda_
        self.normalize_q = bool(normalize_q)
        if action_scale is None:
            action_scale = torch.ones(2)
        scale = torch.as_tensor(action_scale, dtype=torch.float32).detach().clone()
        if scale.ndim not in (1, 2) or scale.numel() == 0:
            raise ValueError(f"action_scale must have shape (2,) or (H, 2), got "
                             f"{tuple(scale.shape)}")
        if not bool(torch.isfinite(scale).all()) or not bool((scale > 0).all()):
            raise ValueError(f"action_scale must be finite and > 0 (the control bounds), got "
                             f"{scale.tolist()}")
        self.register_buffer("action_scale", scale)

    # ------------------------------------------------------------------ lambda
    @property
    def lambda_(self) -> float:
        """The weight of the DDPG actor loss, in ``[0, 1]`` (settable, e.g. for a schedule)."""
        return self._lambda

    @lambda_.setter
    def lambda_(self, value: float) -> None:
        if isinstance(value, torch.Tensor):
            value = value.item()
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"lambda_ must be a number in [0, 1], got {value!r}")
        value = float(value)
        if not math.isfinite(value) or not 0.0 <= value <= 1.0:
            raise ValueError(f"lambda_ must be in [0, 1] (1 = DDPG only, no DAgger; 0 = "
                             f"imitation only), got {value}")
        self._lambda = value

    # ------------------------------------------------------------------ keys
    def _set_in_keys(self):
        super()._set_in_keys()
        keys = set(self._in_keys)
        keys.add(unravel_key(self.tensor_keys.expert_action))
        keys.add(unravel_key(self.tensor_keys.expert_valid))
        self._in_keys = sorted(keys, key=str)

    # ------------------------------------------------------------------ losses
    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """Computes the losses on a batch sampled from the replay buffer.

        Also writes DDPG's ``"td_error"`` priority into ``tensordict``.

        Args:
            tensordict: the DDPG inputs plus ``expert_action`` and ``expert_valid``
                (these may be absent only when ``lambda_ == 1``).

        Returns:
            A TensorDict with ``loss_actor``, ``loss_imitation``, ``loss_value`` and the
            diagnostics listed in the class docstring.
        """
        loss_value, metadata = self.loss_value(tensordict)
        loss_actor, metadata_actor = self.loss_actor(tensordict)
        metadata.update(metadata_actor)
        if self.normalize_q:
            # TD3+BC-style: divide -Q by its (detached) mean magnitude, so that lambda
            # weighs two terms of comparable scale whatever the reward's units
            loss_actor = loss_actor / loss_actor.detach().abs().clamp_min(1e-6)
        mse, fraction = self.loss_imitation(tensordict)
        lam = self._lambda
        td_out = TensorDict(
            source={
                "loss_actor": lam * loss_actor,
                "loss_imitation": (1.0 - lam) * mse,
                "loss_value": loss_value,
                "imitation_mse": mse.detach(),
                "imitation_fraction": fraction,
                **metadata,
            },
            batch_size=[],
        )
        self._clear_weakrefs(
            tensordict,
            td_out,
            "value_network_params",
            "target_value_network_params",
            "target_actor_network_params",
            "actor_network_params",
        )
        return td_out

    def loss_imitation(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """The unweighted masked MSE between the actor's guess and the expert's label.

        Returns:
            ``(mse, fraction)``: the scalar MSE (differentiable w.r.t. the actor's
            parameters only) and the share of valid samples (no gradient).

        Raises:
            KeyError: the label entries are missing while ``lambda_ < 1`` (use
                :func:`ensure_expert_keys`).
        """
        keys = self.tensor_keys
        expert = tensordict.get(keys.expert_action, default=None)
        valid = tensordict.get(keys.expert_valid, default=None)
        dev = self.action_scale.device
        if expert is None or valid is None:
            if self._lambda < 1.0:
                missing = [k for k, v in ((keys.expert_action, expert),
                                          (keys.expert_valid, valid)) if v is None]
                raise KeyError(f"DAggerDDPGLoss(lambda_={self._lambda}) needs the expert "
                               f"entries {missing} in the batch; pass every tensordict "
                               "through ensure_expert_keys() before extending the buffer")
            zero = torch.zeros((), device=dev)
            return zero, zero.clone()

        td_copy = tensordict.select(*self.actor_in_keys, strict=False).detach()
        with self.actor_network_params.to_module(self.actor_network,
                                                 preserve_module_state=False):
            td_copy = self.actor_network(td_copy)
        action = td_copy.get(keys.action)
        batch = tensordict.batch_size
        if expert.shape != action.shape:
            raise ValueError(f"expert label {keys.expert_action!r} has shape "
                             f"{tuple(expert.shape)}, the actor's guess {tuple(action.shape)}")
        mask = valid.to(torch.bool)
        if mask.shape == batch + (1,):
            mask = mask.squeeze(-1)
        elif mask.shape != batch:
            raise ValueError(f"{keys.expert_valid!r} has shape {tuple(valid.shape)}; "
                             f"expected the batch {tuple(batch)} or batch + (1,)")
        for mask_key in loss_mask_keys(self):
            extra = tensordict.get(mask_key, default=None)
            if extra is not None:
                mask = mask & self._expand_loss_mask(extra.to(torch.bool), mask)
        # Invalid samples: compare the guess with its own detached copy, so that their
        # squared error and its gradient are exactly zero whatever the label holds.
        event = (slice(None),) * len(batch) + (None,) * (action.ndim - len(batch))
        target = torch.where(mask[event], expert.to(action.dtype), action.detach())
        scale = self.action_scale.to(action.dtype)
        sq = ((action - target) / scale).pow(2)
        per_sample = sq.reshape(*batch, -1).mean(-1) if len(batch) else sq.mean()
        per_sample = torch.where(mask, per_sample, torch.zeros_like(per_sample))
        n_valid = mask.sum()
        mse = per_sample.sum() / n_valid.clamp_min(1).to(per_sample.dtype)
        fraction = (n_valid.to(torch.float32) / max(mask.numel(), 1)).detach()
        return mse, fraction


def ensure_expert_keys(td: TensorDictBase, horizon: int, control_dim: int = 2,
                       quality_key: str = GUESS_QUALITY_KEY) -> TensorDictBase:
    """Adds the ``"expert"`` entries a gated replay buffer expects, where they are missing.

    Fills ``("expert", "solution")`` (zeros, ``batch + (H, 2)``), ``("expert", "valid")``
    (``False``, ``batch + (1,)``), ``("expert", quality_key)`` and ``("expert",
    "solve_time")`` (zeros, ``batch + (1,)``) — everything
    :class:`~torchrl_warmstart.envs.dagger_gate.DAggerGate` writes — at the root
    and, when ``td`` has a ``"next"`` entry, under ``"next"`` too, so that a rollout of an
    ungated env has the layout of a gated one. Existing entries are left alone.

    Args:
        td: any tensordict (modified in place).
        horizon: ``H``.
        control_dim: controls per step.
        quality_key: the name of the gate's guess-quality entry (``"guess_quality"``).

    Returns:
        ``td``.

    Examples:
        >>> td = ensure_expert_keys(TensorDict({"observation": torch.zeros(3, 4)}, [3]), 25)
        >>> td["expert", "solution"].shape, td["expert", "valid"].any().item()
        (torch.Size([3, 25, 2]), False)
    """
    prefixes: list[tuple] = [()]
    if isinstance(td.get("next", default=None), TensorDictBase):
        prefixes.append(("next",))
    for prefix in prefixes:
        sub = td.get(prefix) if prefix else td
        zeros = _expert_zeros(sub.batch_size, horizon, control_dim, sub.device, quality_key)
        for name, value in zeros.items():
            key = prefix + ("expert", name)
            if td.get(key, default=None) is None:
                td.set(key, value)
    return td


def align_expert_labels(td: TensorDictBase) -> TensorDictBase:
    """Copies each transition's labels from ``("next", "expert")`` to the root ``"expert"``.

    The gate writes the label of the guess ``action[t]`` into ``("next", "expert")[t]``;
    after this call the root ``("expert", ...)[t]`` holds it too, where
    :class:`DAggerDDPGLoss` reads it by default (the root entries it overwrites are the
    previous step's labels, of no use to the loss). A tensordict without
    ``("next", "expert")`` is returned unchanged.

    Args:
        td: a rollout or a collector batch (modified in place).

    Returns:
        ``td``.

    Examples:
        >>> td = TensorDict({("next", "expert", "valid"): torch.ones(2, 1, dtype=torch.bool)},
        ...                 [2])
        >>> align_expert_labels(td)["expert", "valid"].all().item()
        True
    """
    nxt = td.get(("next", "expert"), default=None)
    if nxt is not None:
        td.set("expert", nxt.clone())
    return td


class _SpaceCheckedMemmapStorage(LazyMemmapStorage):
    """A :class:`~torchrl.data.LazyMemmapStorage` that checks, when its files are created
    (the first ``extend``), that the disk can hold them at full capacity: memory-mapped
    files are sparse, and a page written on a full disk kills the process with SIGBUS."""

    def _init(self, data):
        if isinstance(data, TensorDictBase) and self.scratch_dir is not None:
            need = int(data.bytes()) * int(self.max_size)
            check_free_space(Path(self.scratch_dir) / "replay_buffer", need)
        return super()._init(data)


def make_gated_replay_buffer(capacity: int, batch_size: int,
                             scratch_dir: str | Path | None = None,
                             prefetch: int | None = None) -> TensorDictReplayBuffer:
    """The replay buffer of Phase 2: uniform sampling over the last ``capacity`` transitions.

    A :class:`~torchrl.data.TensorDictReplayBuffer` on a
    :class:`~torchrl.data.LazyTensorStorage` (in memory) or, with ``scratch_dir``, a
    :class:`~torchrl.data.LazyMemmapStorage` (memory-mapped files there), with a
    :class:`~torchrl.data.replay_buffers.samplers.RandomSampler`.

    Pitfall: a lazy storage fixes its layout (keys, shapes, dtypes) at the first
    ``extend``. Every tensordict extended afterwards must carry the same entries, so even
    data for which no expert label was queried (an ungated env, a warm-up phase) must
    hold ``("expert", "solution")`` and ``("expert", "valid")`` — zeros and ``False`` —
    or the buffer raises on a missing key or, the other way round, silently drops the
    labels of later data. Pass every tensordict through :func:`ensure_expert_keys` (and
    :func:`align_expert_labels` for collector data) before ``extend``.

    Args:
        capacity: the number of transitions kept.
        batch_size: the default ``sample()`` size.
        scratch_dir: memory-map the storage into this folder (``None``: in memory); the
            free space for the full capacity is checked when the files are created (a
            :class:`~torchrl_warmstart.infra.io.DiskFullError` instead of a SIGBUS later).
        prefetch: number of batches sampled ahead in a background thread.

    Returns:
        The replay buffer.

    Examples:
        >>> rb = make_gated_replay_buffer(100, 4)
        >>> td = ensure_expert_keys(TensorDict({"observation": torch.zeros(10, 3)}, [10]), 25)
        >>> _ = rb.extend(td)
        >>> rb.sample()["expert", "valid"].shape
        torch.Size([4, 1])
    """
    if capacity < 1 or batch_size < 1:
        raise ValueError(f"capacity and batch_size must be >= 1, got {capacity}, {batch_size}")
    if scratch_dir is not None:
        Path(scratch_dir).mkdir(parents=True, exist_ok=True)
        storage = _SpaceCheckedMemmapStorage(int(capacity), scratch_dir=str(scratch_dir))
    else:
        storage = LazyTensorStorage(int(capacity))
    log.debug("gated replay buffer: capacity %d, batch %d, storage %s", capacity, batch_size,
              type(storage).__name__)
    return TensorDictReplayBuffer(storage=storage, sampler=RandomSampler(),
                                  batch_size=int(batch_size), prefetch=prefetch)
