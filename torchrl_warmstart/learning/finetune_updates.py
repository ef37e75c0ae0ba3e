"""The two gradient updates of Phase 2: DDPG with the critic, and the solver's own cost.

- :func:`ddpg_update`: a :class:`~torchrl_warmstart.learning.dagger.DAggerDDPGLoss` (or any
  DDPG-like loss writing ``loss_value``, ``loss_actor`` and optionally ``loss_imitation``):
  the critic at every update, the actor once the critic is warmed up, then the target
  networks (as in TorchRL's ``sota-implementations/ddpg``).
- :func:`cost_update`: a critic-free
  :class:`~torchrl_warmstart.learning.plan_cost_loss.PlanCostLoss` (``loss.actor_objective=
  cost``): the actor on the problem's differentiable plan cost plus the imitation term.

Both take one sampled batch and return the loss's output tensordict.

Examples:
    >>> update = update_for(optimizers)  # cost_update when there is no critic  # doctest: +SKIP
    >>> out = update(loss, rb.sample(), optimizers, target_updater, actor_on=True)  # doctest: +SKIP
"""
from __future__ import annotations

from typing import Any, Callable

from tensordict import TensorDictBase
from torchrl.objectives import LossModule, SoftUpdate

__all__ = ["ddpg_update", "cost_update", "update_for", "LOGGED"]

#: the loss outputs the loop averages per batch (those a loss writes)
LOGGED = ("loss_value", "loss_actor", "loss_imitation", "imitation_fraction", "plan_cost",
          "plan_cost_median", "plan_quality")


def ddpg_update(loss: LossModule, sample: TensorDictBase, optimizers: Any,
                target_updater: SoftUpdate | None, actor_on: bool) -> TensorDictBase:
    """One update of the critic (always) and the actor (``actor_on``), then the targets."""
    out = loss(sample)
    total = out["loss_value"]
    if actor_on:
        total = total + (out["loss_actor"] + out.get("loss_imitation", 0.0))
    optimizers.actor.zero_grad()
    optimizers.critic.zero_grad()
    total.backward()
    optimizers.critic.step()
    if actor_on:
        optimizers.actor.step()
    if target_updater is not None:
        target_updater.step()
    return out


def cost_update(loss: LossModule, sample: TensorDictBase, optimizers: Any,
                target_updater: SoftUpdate | None, actor_on: bool) -> TensorDictBase:
    """One update of the actor on the plan cost and the imitation term (no critic)."""
    out = loss(sample)
    optimizers.actor.zero_grad()
    if actor_on:
        (out["loss_actor"] + out.get("loss_imitation", 0.0)).backward()
        optimizers.actor.step()
    if target_updater is not None:
        target_updater.step()
    return out


def update_for(optimizers: Any) -> Callable[..., TensorDictBase]:
    """:func:`cost_update` for a critic-free loss (``optimizers.critic is None``), else
    :func:`ddpg_update`."""
    return cost_update if optimizers.critic is None else ddpg_update
