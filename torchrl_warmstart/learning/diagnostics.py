"""Why does (or doesn't) RL fine-tuning move the warm start? Evidence from a finished run.

:func:`finetune_diagnostics` reads a run's ``finetune_state.pt`` (the final replay buffer,
actor and critic) and measures what the DDPG part of the loss can work with:

- **reward**: mean and std of the per-step reward, and of the solver evaluations and the
  problem's tracking term it is made of (``<tracking_key>_abs``, when the problem has one)
  and of the plan quality;
- **gate**: the share of transitions the DAgger gate labelled with the expert;
- **critic fit**: R^2 of ``Q(s, a)`` against its TD target ``r + gamma Q'(s', pi'(s'))``
  on the buffer, and the rank correlation of ``Q(s, a)`` with the reward;
- **guess leverage**: how much the critic thinks the guess matters. Per state, the std of
  ``Q(s, pi(s) + eps)`` over exploration-sized perturbations ``eps`` (``sigma`` times the
  control bounds), relative to the std of ``Q(s, pi(s))`` across states. Near 0: to the
  critic the reward is a function of the state, and the actor's gradient is small noise;
- **gradient agreement**: on the labelled transitions, the cosine between the actor's
  DDPG ascent direction ``dQ/da`` at ``pi(s)`` and the imitation direction
  ``expert - pi(s)``; mean and share of positive cosines (0.5: unrelated).

Example:
    python -m torchrl_warmstart.learning.diagnostics runs/f1_cobyla/full/seed0 runs/f1_cobyla/no_dagger/seed0
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any, Sequence

import torch
from omegaconf import OmegaConf

from torchrl_warmstart.infra.config_schema import CollectorConfig
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.problems.registry import DEFAULT_PROBLEM, get_problem_class

__all__ = ["finetune_diagnostics", "diagnostics_table", "main"]

log = get_logger(__name__)


def _sub(state: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    return {k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}


def _networks(loss_state: dict[str, torch.Tensor]):
    from torchrl_warmstart.learning.critic import GuessCritic
    from torchrl_warmstart.learning.policy import WarmStartMLP

    nets = {}
    for name in ("actor_network_params.module.", "target_actor_network_params.module."):
        sd = _sub(loss_state, name)
        high = sd["action_high"]
        widths = [sd[f"mlp.{i}.weight"].shape[0] for i in range(0, 100, 2)
                  if f"mlp.{i}.weight" in sd]  # Linear layers at even indices (ReLU between)
        hidden, obs_dim = widths[:-1], sd["mlp.0.weight"].shape[1]
        horizon = widths[-1] // high.numel()
        net = WarmStartMLP(obs_dim, horizon, high, hidden=tuple(hidden))
        net.load_state_dict(sd, strict=True)
        nets[name.split("_network")[0]] = net.eval()
    for name in ("value_network_params.module.", "target_value_network_params.module."):
        sd = _sub(loss_state, name)
        high = sd["action_high"]
        hidden = [sd[f"net.{i}.weight"].shape[0] for i in range(0, 100, 2)
                  if f"net.{i}.weight" in sd][:-1]
        obs_dim = sd["obs_mean"].numel()
        horizon = (sd["net.0.weight"].shape[1] - obs_dim) // high.numel()
        q = GuessCritic(obs_dim, horizon, high, hidden=tuple(hidden))
        q.load_state_dict(sd, strict=True)
        nets[name.split("_network")[0]] = q.eval()
    gamma = loss_state.get("_value_estimator.gamma")
    return nets, float(gamma) if gamma is not None else 0.9


def _spearman(a: torch.Tensor, b: torch.Tensor) -> float:
    ra = a.argsort().argsort().double()
    rb = b.argsort().argsort().double()
    return float(torch.corrcoef(torch.stack([ra, rb]))[0, 1])


@torch.no_grad()
def _guess_leverage(actor, critic, obs: torch.Tensor, sigma: float, n_probe: int,
                    gen: torch.Generator) -> float:
    a = actor(obs)
    q0 = critic(obs, a).squeeze(-1)
    high = critic.action_high
    noise = torch.randn((n_probe,) + a.shape, generator=gen) * sigma * high
    probes = (a.unsqueeze(0) + noise).clamp(-high, high)
    qp = critic(obs.expand(n_probe, *obs.shape).reshape(-1, obs.shape[-1]),
                probes.reshape(-1, *a.shape[1:])).reshape(n_probe, -1)
    return float(qp.std(0).mean() / q0.std().clamp_min(1e-12))


def finetune_diagnostics(run_dir: str | os.PathLike, sigma: float | None = None,
                         n_probe: int = 16, max_samples: int = 4000, seed: int = 0
                         ) -> dict[str, Any]:
    """The evidence above for one run (``<run_dir>/finetune_state.pt``).

    Args:
        run_dir: a training run that fine-tuned (not ``no_rl``).
        sigma: perturbation scale for the guess leverage, a fraction of the control bounds
            (default: the run's ``collector.exploration_sigma_init``, else 0.05).
        n_probe: perturbations per state.
        max_samples: transitions used (a fixed random subset of the buffer).
        seed: of that subset and the perturbations.

    Raises:
        FileNotFoundError: the run has no ``finetune_state.pt`` (it did not fine-tune).
    """
    from torchrl_warmstart.learning.finetune_state import load_finetune_state

    run_dir = Path(run_dir)
    path = run_dir / "finetune_state.pt"
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: diagnostics need a run that fine-tuned "
                                "(ablations full, no_bc, no_dagger; not no_rl)")
    st = load_finetune_state(path)
    data = st["buffer"]["data"]
    if data is None or not len(data):
        raise ValueError(f"{path} holds an empty replay buffer")
    cfg = OmegaConf.load(run_dir / "config.yaml") if (run_dir / "config.yaml").is_file() else None
    if sigma is None:
        # the schema's default where the run's config.yaml does not say (written once there)
        default = CollectorConfig.exploration_sigma_init
        sigma = default if cfg is None else float(cfg.collector.get("exploration_sigma_init",
                                                                    default))
    tracking = None
    if cfg is not None:
        tracking = get_problem_class(OmegaConf.select(cfg, "env.name", default=None)
                                     or DEFAULT_PROBLEM).tracking_key
    gen = torch.Generator().manual_seed(seed)
    idx = torch.randperm(len(data), generator=gen)[:max_samples]
    d = data[idx]
    nets, gamma = _networks(st["loss"])
    actor, critic = nets["actor"], nets["value"]
    t_actor, t_critic = nets["target_actor"], nets["target_value"]
    obs, act = d["observation"].float(), d["action"].float()
    r = d["next", "reward"].float().squeeze(-1)
    done = d["next", "terminated"].squeeze(-1) if ("next", "terminated") in d.keys(True) \
        else torch.zeros_like(r, dtype=torch.bool)
    with torch.no_grad():
        q = critic(obs, act).squeeze(-1)
        nobs = d["next", "observation"].float()
        y = r + gamma * (~done).float() * t_critic(nobs, t_actor(nobs)).squeeze(-1)
    out: dict[str, Any] = {"run": str(run_dir), "transitions": int(len(data)),
                           "used": int(len(d)), "gamma": gamma, "sigma": sigma}
    out["reward_mean"], out["reward_std"] = float(r.mean()), float(r.std())
    terms = [(("next", "mpc", "n_evals"), "n_evals"), (("next", "mpc", "quality"), "plan_quality")]
    if tracking is not None:
        terms.insert(1, (("next", tracking), f"{tracking}_abs"))
    for key, name in terms:
        if key in d.keys(True):
            v = d[key].float().abs().squeeze(-1)
            out[f"{name}_mean"], out[f"{name}_std"] = float(v.mean()), float(v.std())
    if ("next", "expert", "valid") in d.keys(True):
        out["gate_rate"] = float(d["next", "expert", "valid"].float().mean())
    out["critic_td_r2"] = float(1 - ((q - y) ** 2).mean() / y.var().clamp_min(1e-12))
    out["critic_reward_spearman"] = _spearman(q, r)
    out["guess_leverage"] = _guess_leverage(actor, critic, obs, sigma, n_probe, gen)
    if ("next", "expert", "valid") in d.keys(True):
        m = d["next", "expert", "valid"].squeeze(-1).bool()
        if m.any():
            o = obs[m]
            a = actor(o).detach().requires_grad_(True)
            critic(o, a).sum().backward()
            g = a.grad.flatten(1)
            to_expert = (d["next", "expert", "solution"][m].float() - a.detach()).flatten(1)
            cos = torch.nn.functional.cosine_similarity(g, to_expert, dim=1)
            out["grad_expert_cos_mean"] = float(cos.mean())
            out["grad_expert_cos_positive"] = float((cos > 0).float().mean())
            out["labelled_used"] = int(m.sum())
    return out


_COLUMNS = ("run", "transitions", "reward_mean", "reward_std", "n_evals_mean", "n_evals_std",
            "gate_rate", "critic_td_r2", "critic_reward_spearman", "guess_leverage",
            "grad_expert_cos_mean", "grad_expert_cos_positive")


def diagnostics_table(rows: Sequence[dict[str, Any]]) -> str:
    """A markdown table of :func:`finetune_diagnostics` rows."""
    cols = [c for c in _COLUMNS if any(c in r for r in rows)]

    def fmt(v: Any) -> str:
        return f"{v:.3g}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(fmt(r.get(c, "")) for c in cols) + " |" for r in rows]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: diagnostics of each run; ``--out`` writes them as JSON."""
    p = argparse.ArgumentParser(prog="python -m torchrl_warmstart.learning.diagnostics",
                                description="Evidence of what RL fine-tuning can learn.")
    p.add_argument("runs", nargs="+")
    p.add_argument("--out", default=None)
    p.add_argument("--sigma", type=float, default=None)
    args = p.parse_args(argv)
    rows = []
    for run in args.runs:
        try:
            rows.append(finetune_diagnostics(run, sigma=args.sigma))
        except (FileNotFoundError, ValueError) as err:
            sys.stderr.write(f"error: {err}\n")
            return 2
    sys.stdout.write(diagnostics_table(rows) + "\n")
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
