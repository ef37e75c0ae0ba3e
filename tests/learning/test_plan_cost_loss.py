"""The cost objective (loss.actor_objective=cost) and the residual policy (policy.residual)."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from torchrl_warmstart.config import finetune_builders as fb
from torchrl_warmstart.config import load_group
from torchrl_warmstart.learning.checkpoint import load_policy, save_checkpoint
from torchrl_warmstart.learning.fast_policy import NumpyWarmStart
from torchrl_warmstart.learning.finetune import finetune
from torchrl_warmstart.learning.plan_cost_loss import PlanCostLoss, masked_imitation_mse
from torchrl_warmstart.learning.policy import make_policy
from torchrl_warmstart.mpc.warmstart import shift_solution
from torchrl_warmstart.problems import make_problem
from tests.learning.test_finetune import _cfg
from tests.problems.test_plan_cost import _random_queries

HIGH = torch.tensor([1.2, 5.0])


def _problem():
    return make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"),
                        load_group("expert", "cobyla"))


def _batch(n=32, seed=0):
    problem = _problem()
    names = ["Zandvoort", "Sochi"]
    query, _, _ = _random_queries(problem, names, n, seed=seed)
    torch.manual_seed(seed)
    td = TensorDict({"observation": torch.randn(n, 25), "query": query,
                     ("expert", "solution"): torch.zeros(n, 25, 2),
                     ("expert", "valid"): torch.zeros(n, 1, dtype=torch.bool)}, [n])
    return problem, names, td


def test_cost_objective_lowers_the_solvers_cost_of_the_guess():
    problem, names, td = _batch()
    torch.manual_seed(0)
    policy = make_policy(25, 25, HIGH, hidden=(32, 32))
    loss = PlanCostLoss(policy, problem.plan_cost(names), lambda_=1.0, action_scale=HIGH)
    opt = torch.optim.Adam(policy.parameters(), lr=3e-3)
    first = float(loss(td)["plan_cost_median"])
    for _ in range(40):
        out = loss(td)
        opt.zero_grad()
        (out["loss_actor"] + out["loss_imitation"]).backward()
        opt.step()
    after = loss(td)
    assert float(after["plan_cost_median"]) < 0.7 * first
    # the logged cost is the solver's own first evaluation of the guess
    with torch.no_grad():
        guess = policy(td.select("observation").clone())["action"].double()
    solver = problem.make_solver(budget=1)
    scenes = problem.load_scenes(names)
    rows = [{k: v[i].numpy() for k, v in td["query"].items()} for i in range(4)]
    twin, _ = problem.plan_cost(names, dtype=torch.float64)(td["query"][:4], guess[:4])
    for r, g, c in zip(rows, guess[:4].numpy(), twin.numpy()):
        assert solver.solve(problem.decode_query(r, scenes), g).cost == pytest.approx(c, rel=1e-5)


def test_imitation_term_is_the_masked_mse_and_missing_query_is_named():
    problem, names, td = _batch(8)
    td["expert", "valid"][:3] = True
    td["expert", "solution"][:3] = 0.5
    policy = make_policy(25, 25, HIGH, hidden=(16,))
    loss = PlanCostLoss(policy, problem.plan_cost(names), lambda_=0.25, action_scale=HIGH)
    out = loss(td)
    with torch.no_grad():
        a = policy(td.select("observation").clone())["action"]
    mse, frac = masked_imitation_mse(a, td["expert", "solution"], td["expert", "valid"][:, 0],
                                     HIGH)
    assert out["loss_imitation"].item() == pytest.approx(0.75 * mse.item(), rel=1e-5)
    assert out["imitation_fraction"].item() == pytest.approx(3 / 8)
    with pytest.raises(KeyError, match="PlanQueryRecorder"):
        loss(td.exclude("query"))
    with pytest.raises(ValueError, match="lambda_"):
        PlanCostLoss(policy, problem.plan_cost(names), lambda_=1.5)


def test_cost_finetune_parts_have_no_critic_and_train_the_actor(tmp_path):
    cfg = _cfg(critic_warmup_frames=1000)  # ignored: the cost's gradient needs no warm-up
    cfg["loss"].update(actor_objective="cost", cost_lambda=0.5)
    env = fb.make_finetune_env(cfg, seed=0, record_query=True)
    torch.manual_seed(0)
    policy = make_policy(env.observation_spec["observation"].shape[-1], 25,
                         env.action_spec.space.high[0].clone(), hidden=(16, 16))
    before = [p.detach().clone() for p in policy.parameters()]
    parts = fb.make_finetune_parts(cfg, policy, seed=0, lambda_=0.02, progress_bar=False)
    assert isinstance(parts["loss"], PlanCostLoss) and parts["loss"].lambda_ == 0.5
    assert parts["target_updater"] is None and parts["optimizers"].critic is None
    assert parts["settings"].critic_warmup_frames == 0
    metrics = finetune(**parts, run_dir=tmp_path)
    assert metrics["frames"] >= 40 and np.isfinite(metrics["train/plan_cost"])
    assert any(not torch.equal(a, b) for a, b in zip(before, policy.parameters()))


def test_residual_policy_starts_as_previous_and_round_trips(tmp_path):
    policy = make_policy(25, 25, HIGH, hidden=(16, 16), residual=True)
    torch.manual_seed(1)
    prev = (torch.rand(3, 25, 2) * 2 - 1) * HIGH
    td = TensorDict({"observation": torch.randn(3, 25), ("mpc", "solution"): prev}, [3])
    out = policy(td.clone())["action"]
    assert torch.allclose(out, shift_solution(prev), atol=1e-6)
    with torch.no_grad():  # a trained one corrects it; the numpy twin and a reload agree
        for p in policy.module.mlp.parameters():
            p.add_(torch.randn_like(p) * 0.1)
    out = policy(td.clone())["action"]
    assert not torch.allclose(out, shift_solution(prev), atol=1e-3)
    assert bool((out.abs() <= HIGH + 1e-6).all())
    fast = NumpyWarmStart(policy)
    assert fast.in_keys == ["observation", ("mpc", "solution")]
    assert torch.allclose(fast(td.clone())["action"], out, atol=1e-5)
    save_checkpoint(tmp_path / "p.pt", policy)
    again = load_policy(tmp_path / "p.pt")
    assert again.module.residual
    assert torch.allclose(again(td.clone())["action"], out, atol=1e-6)
    with pytest.raises(ValueError, match="previous solution"):
        policy.module(td["observation"])


def test_quality_term_adds_the_obstacle_cost_outside_the_log():
    """Issue 26.1: ``loss.cost_quality_weight`` adds the guess's obstacle + border cost to
    log(J + eps) unscaled, so its gradient is not divided by J near an obstacle; 0 is the
    log alone, and a negative weight is refused."""
    from torchrl_warmstart.infra.config_schema import LossConfig
    from torchrl_warmstart.infra.errors import ConfigError
    from tests.problems.test_plan_cost import _nav_queries

    problem = make_problem(load_group("env", "nav"), load_group("solver", "mppi"),
                           load_group("expert", "mppi"))
    names = problem.scene_names("train")
    query, _ = _nav_queries(problem, problem.load_scenes(names), 32)
    high = torch.tensor([0.6, 5.0])
    torch.manual_seed(0)
    policy = make_policy(24, 25, high, hidden=(32,))
    td = TensorDict({"observation": torch.randn(32, 24), "query": query,
                     ("expert", "solution"): torch.zeros(32, 25, 2),
                     ("expert", "valid"): torch.zeros(32, 1, dtype=torch.bool)}, [32])
    cost = problem.plan_cost(names)
    plain = PlanCostLoss(policy, cost, lambda_=1.0, action_scale=high)
    weighted = PlanCostLoss(policy, cost, lambda_=1.0, action_scale=high, quality_weight=0.5)
    with torch.no_grad():
        j, q = cost(td["query"], policy(td.select("observation").clone())["action"])
    assert float(q.max()) > 0  # some guesses touch a margin: the term is exercised
    with torch.no_grad():
        assert float(plain(td)["loss_actor"]) == pytest.approx(
            float(torch.log(j + 0.01).mean()), rel=1e-5)
        assert float(weighted(td)["loss_actor"]) == pytest.approx(
            float((torch.log(j + 0.01) + 0.5 * q).mean()), rel=1e-5)
    grads = []
    for loss in (plain, weighted):
        policy.zero_grad()
        loss(td)["loss_actor"].backward()
        grads.append(torch.cat([p.grad.flatten() for p in policy.parameters()]))
    assert float((grads[1] - grads[0]).abs().max()) > 1e-4  # the quality term has a gradient
    with pytest.raises(ValueError, match="quality_weight must be >= 0"):
        PlanCostLoss(policy, cost, quality_weight=-1.0)
    with pytest.raises(ConfigError, match="cost_quality_weight"):
        LossConfig(cost_quality_weight=-0.1)
