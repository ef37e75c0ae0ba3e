"""The self-supervised actor objective: minimize the solver's own cost of the guess.

``loss.actor_objective=cost`` replaces DDPG's critic by the problem's differentiable plan
cost (:meth:`ProblemDefinition.plan_cost
<torchrl_warmstart.problems.definition.ProblemDefinition.plan_cost>`): the value the MPC
computes for the guess at its first evaluation, at the very state the guess is made for (the replay data carries the query, see
:class:`~torchrl_warmstart.envs.plan_query.PlanQueryRecorder`). The loss is scale free,
``log(J + eps)`` (every state weighs by its relative improvement, whatever its cost
level), and is combined with the gated DAgger imitation term exactly as the critic path
combines it: ``lambda * L_cost + (1 - lambda) * L_imitation``.

No critic, no target networks, no TD error: the gradient of the guess's cost is exact
(a torch twin of the kernel) instead of a learned Q's, which cannot see the guess well
(the README's guess-leverage diagnostics).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule, dispatch
from tensordict.utils import NestedKey, unravel_key
from torch import nn
from torchrl.objectives import LossModule

__all__ = ["PlanCostLoss", "COST_TRANSFORMS", "masked_imitation_mse"]

#: the scale-free functions of the plan cost ``J`` the actor can minimize
COST_TRANSFORMS = ("log", "ratio")


def masked_imitation_mse(action: torch.Tensor, expert: torch.Tensor, mask: torch.Tensor,
                         scale: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(mse, fraction)``: the bound-normalized squared error of ``action`` to ``expert``
    averaged over the samples where ``mask`` (``batch``) is true, exactly zero (value and
    gradient) where none is; invalid labels (zeros, NaN) never contribute.

    Examples:
        >>> a = torch.zeros(2, 3, 2, requires_grad=True)
        >>> e = torch.tensor([[[1., 5.]] * 3, [[float("nan")] * 2] * 3])
        >>> mse, frac = masked_imitation_mse(a, e, torch.tensor([True, False]),
        ...                                  torch.tensor([1., 5.]))
        >>> mse.item(), frac.item()
        (1.0, 0.5)
    """
    batch = mask.shape
    event = (slice(None),) * len(batch) + (None,) * (action.ndim - len(batch))
    target = torch.where(mask[event], expert.to(action.dtype), action.detach())
    sq = ((action - target) / scale.to(action.dtype)).pow(2)
    per_sample = sq.reshape(*batch, -1).mean(-1) if len(batch) else sq.mean()
    per_sample = torch.where(mask, per_sample, torch.zeros_like(per_sample))
    n_valid = mask.sum()
    mse = per_sample.sum() / n_valid.clamp_min(1).to(per_sample.dtype)
    return mse, (n_valid.to(torch.float32) / max(mask.numel(), 1)).detach()


class PlanCostLoss(LossModule):
    """``lambda * f(J(pi(s))) + (1 - lambda) * L_imitation``: the actor minimizes its guess's
    plan cost, with the gated DAgger term of :class:`~torchrl_warmstart.learning.dagger.DAggerDDPGLoss`.

    Output (sum the ``loss_*`` entries for the actor's step):

    - ``loss_actor``: ``lambda_`` times the mean of ``f(J) + quality_weight * Q`` over the
      batch, with ``f(J) = log(J + eps)`` (``transform="log"``) or ``J / (J_expert + eps)``
      (``transform="ratio"``: the guess's cost relative to the expert's plan cost at that
      state, over the samples that have one; needs ``expert_cost``) and ``Q`` the problem's
      plan quality of the guess (navigation: its obstacle + border cost). Under the log a
      term's gradient is divided by ``J``, so near an obstacle, where ``J`` is large, the
      margin's pull fades exactly where it matters; ``quality_weight`` adds it back
      unscaled (``0``, the default: the log alone).
    - ``loss_imitation``: ``(1 - lambda_)`` times ``imitation_mse`` (masked by
      ``expert_valid``; ``0`` with no valid label).
    - diagnostics: ``plan_cost`` (mean ``J``), ``plan_cost_median``, ``plan_quality`` (mean of
      the problem's plan quality of the guess), ``imitation_mse``, ``imitation_fraction``.

    Args:
        actor_network: the deterministic warm-start policy (writes ``"action"``).
        plan_cost: ``plan_cost(query_td, plan) -> (cost, quality)`` (the problem's
            :meth:`~torchrl_warmstart.problems.definition.ProblemDefinition.plan_cost`).
        lambda_: weight of the cost term in ``[0, 1]`` (``1``: purely self-supervised).
        action_scale: per-control normalization of the MSE, ``(m,)`` or ``(H, m)``.
        eps: the offset of ``log(J + eps)`` (in the cost's units) or of the ratio's
            denominator.
        transform: ``"log"`` or ``"ratio"``.
        quality_weight: weight of the plan quality ``Q``, added to ``f(J)`` outside the log
            (``>= 0``; ``0``: none).

    Tensordict keys (``set_keys``): ``action`` (``"action"``), ``query`` (``"query"``, the
    encoded MPC query of the step), ``expert_action`` (``("expert", "solution")``),
    ``expert_valid`` (``("expert", "valid")``), ``expert_cost`` (``("expert", "cost")``,
    read with ``transform="ratio"`` only).

    Examples:
        >>> from torchrl.data import Bounded
        >>> from torchrl.modules import Actor
        >>> H, n_obs = 5, 3
        >>> high = torch.tensor([1.2, 5.0]).expand(H, 2)
        >>> actor = Actor(nn.Sequential(nn.Linear(n_obs, 2 * H), nn.Unflatten(-1, (H, 2))),
        ...               spec=Bounded(-high, high, (H, 2)))
        >>> target = torch.tensor([0.3, 1.0])
        >>> def cost(query, plan):  # a toy plan cost: distance to a target plan
        ...     j = ((plan - target) ** 2).sum((-2, -1))
        ...     return j, j.detach()
        >>> loss = PlanCostLoss(actor, cost, lambda_=0.5, action_scale=high)
        >>> data = TensorDict({"observation": torch.randn(4, n_obs),
        ...                    ("query", "state"): torch.zeros(4, 1),
        ...                    ("expert", "solution"): torch.zeros(4, H, 2),
        ...                    ("expert", "valid"): torch.zeros(4, 1, dtype=torch.bool)}, [4])
        >>> out = loss(data)
        >>> out["imitation_fraction"].item()
        0.0
        >>> (out["loss_actor"] + out["loss_imitation"]).backward()
    """

    @dataclass
    class _AcceptedKeys:
        """Maintains default values for all configurable tensordict keys.

        Attributes:
            action (NestedKey): where the actor writes its guess. Defaults to ``"action"``.
            query (NestedKey): the encoded MPC query of the step. Defaults to ``"query"``.
            expert_action (NestedKey): the expert's label. Defaults to ``("expert", "solution")``.
            expert_valid (NestedKey): whether the sample has a label. Defaults to
                ``("expert", "valid")``.
            expert_cost (NestedKey): the expert's plan cost at the state (``"ratio"``).
                Defaults to ``("expert", "cost")``.
        """

        action: NestedKey = "action"
        query: NestedKey = "query"
        expert_action: NestedKey = ("expert", "solution")
        expert_valid: NestedKey = ("expert", "valid")
        expert_cost: NestedKey = ("expert", "cost")

    tensor_keys: _AcceptedKeys
    actor_network: TensorDictModule
    actor_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams
    default_keys = _AcceptedKeys
    out_keys = ["loss_actor", "loss_imitation", "plan_cost", "plan_cost_median", "plan_quality",
                "imitation_mse", "imitation_fraction"]

    def __init__(self, actor_network: TensorDictModule, plan_cost: nn.Module | callable, *,
                 lambda_: float = 0.5, action_scale: torch.Tensor | None = None,
                 eps: float = 0.01, transform: str = "log", quality_weight: float = 0.0) -> None:
        super().__init__()
        self.convert_to_functional(actor_network, "actor_network", create_target_params=False)
        self.actor_in_keys = list(actor_network.in_keys)
        self.plan_cost = plan_cost
        if not (isinstance(lambda_, (int, float)) and 0.0 <= float(lambda_) <= 1.0):
            raise ValueError(f"lambda_ must be in [0, 1] (1: the cost only), got {lambda_!r}")
        self.lambda_ = float(lambda_)
        if not (math.isfinite(eps) and eps > 0):
            raise ValueError(f"eps must be > 0 (the offset of log(J + eps)), got {eps}")
        self.eps = float(eps)
        if transform not in COST_TRANSFORMS:
            raise ValueError(f"transform={transform!r}; choose one of {COST_TRANSFORMS}")
        self.transform = transform
        if not (math.isfinite(quality_weight) and quality_weight >= 0):
            raise ValueError(f"quality_weight must be >= 0 (0: the cost transform alone), got "
                             f"{quality_weight}")
        self.quality_weight = float(quality_weight)
        scale = torch.ones(2) if action_scale is None else torch.as_tensor(
            action_scale, dtype=torch.float32).detach().clone()
        if not bool(torch.isfinite(scale).all()) or not bool((scale > 0).all()):
            raise ValueError(f"action_scale must be finite and > 0, got {scale.tolist()}")
        self.register_buffer("action_scale", scale)

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        pass

    def _set_in_keys(self):
        keys = {unravel_key(k) for k in self.actor_in_keys}
        t = self.tensor_keys
        keys |= {unravel_key(t.query), unravel_key(t.expert_action), unravel_key(t.expert_valid)}
        self._in_keys = sorted(keys, key=str)

    @property
    def in_keys(self):
        if getattr(self, "_in_keys", None) is None:
            self._set_in_keys()
        return self._in_keys

    @in_keys.setter
    def in_keys(self, values):
        self._in_keys = values

    def guess(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The actor's guess for the batch (differentiable w.r.t. its parameters)."""
        td = tensordict.select(*self.actor_in_keys, strict=False).detach()
        with self.actor_network_params.to_module(self.actor_network):
            td = self.actor_network(td)
        return td.get(self.tensor_keys.action)

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """Computes the losses on a batch (replay or expert data with its ``"query"``)."""
        keys = self.tensor_keys
        query = tensordict.get(keys.query, default=None)
        if query is None:
            raise KeyError(f"PlanCostLoss needs the encoded MPC query {keys.query!r} in the "
                           "batch: build the env with a PlanQueryRecorder (loss.actor_objective="
                           "cost does) or add it to expert data with problem.plan_queries(data)")
        action = self.guess(tensordict)
        cost, quality = self.plan_cost(query, action)
        cost = cost.to(action.dtype)
        if self.transform == "log":
            f = torch.log(cost + self.eps)
            keep = torch.isfinite(f)
        else:
            ref = tensordict.get(keys.expert_cost, default=None)
            if ref is None:
                raise KeyError(f"transform='ratio' needs the expert's cost {keys.expert_cost!r}")
            ref = ref.reshape(cost.shape).to(cost.dtype)
            f = cost / (ref + self.eps)
            keep = torch.isfinite(f) & torch.isfinite(ref) & (ref > 0)
        if self.quality_weight:
            q = quality.to(f.dtype).reshape(f.shape)
            keep = keep & torch.isfinite(q)
            f = f + self.quality_weight * torch.where(keep, q, torch.zeros_like(q))
        f = torch.where(keep, f, torch.zeros_like(f))
        obj = f.sum() / keep.sum().clamp_min(1)
        expert = tensordict.get(keys.expert_action, default=None)
        valid = tensordict.get(keys.expert_valid, default=None)
        batch = tensordict.batch_size
        if expert is None or valid is None or self.lambda_ >= 1.0:
            mse = torch.zeros((), device=action.device)
            fraction = torch.zeros((), device=action.device)
        else:
            mask = valid.to(torch.bool)
            if mask.shape == batch + (1,):
                mask = mask.squeeze(-1)
            mse, fraction = masked_imitation_mse(action, expert, mask, self.action_scale)
        lam = self.lambda_
        c = cost.detach()
        return TensorDict({
            "loss_actor": lam * obj,
            "loss_imitation": (1.0 - lam) * mse,
            "plan_cost": c.mean(),
            "plan_cost_median": c.median(),
            "plan_quality": quality.detach().to(c.dtype).mean(),
            "imitation_mse": mse.detach(),
            "imitation_fraction": fraction,
        }, batch_size=[])
