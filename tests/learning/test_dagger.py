"""DAgger phase: the DDPG + imitation loss, the gated replay buffer, the expert gate.

Loss tests follow TorchRL's ``test/test_objectives.py``: small actor and critic on
synthetic tensordicts, output keys, which loss reaches which parameters, key renaming.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.data import Bounded
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import check_env_specs
from torchrl.modules import Actor, ValueOperator
from torchrl.objectives import SoftUpdate, ValueEstimators

from torchrl_warmstart.envs import MPCTransform
from torchrl_warmstart.problems.path_tracking.env import PathTrackingEnv
from torchrl_warmstart.learning.dagger import (DAggerDDPGLoss, align_expert_labels,
                                               ensure_expert_keys, make_gated_replay_buffer)
from torchrl_warmstart.envs.dagger_gate import DAggerGate
from torchrl_warmstart.mpc import CobylaSolver
from torchrl_warmstart.problems.path_tracking.tracks import generate_track
from torchrl_warmstart.mpc.stop import QualityBelow
from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective

H, N_OBS, B = 4, 5, 6
U_HIGH = torch.tensor([1.2, 5.0])


# ---------------------------------------------------------------------- loss fixtures
class _Q(nn.Module):
    def __init__(self, n_obs: int, horizon: int):
        super().__init__()
        self.lin = nn.Linear(n_obs + 2 * horizon, 1)

    def forward(self, obs, act):
        return self.lin(torch.cat([obs, act.flatten(-2)], -1))


def _spec(horizon: int = H) -> Bounded:
    high = U_HIGH.expand(horizon, 2).clone()
    return Bounded(-high, high, (horizon, 2))


def _actor(horizon: int = H, n_obs: int = N_OBS) -> Actor:
    module = nn.Sequential(nn.Linear(n_obs, 2 * horizon), nn.Unflatten(-1, (horizon, 2)))
    return Actor(module, spec=_spec(horizon))


def _value(horizon: int = H, n_obs: int = N_OBS) -> ValueOperator:
    return ValueOperator(_Q(n_obs, horizon), in_keys=["observation", "action"])


def _loss(lambda_: float = 0.5, **kwargs) -> DAggerDDPGLoss:
    torch.manual_seed(0)
    loss = DAggerDDPGLoss(_actor(), _value(), lambda_=lambda_, **kwargs)
    loss.make_value_estimator(ValueEstimators.TD0, gamma=0.9)
    SoftUpdate(loss, tau=0.01)  # as a training script would (no "no updater" warning)
    return loss


def _data(valid=(True, False, True, True, False, False), seed: int = 1,
          expert_key=("expert", "solution"), valid_key=("expert", "valid")) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    n = len(valid)
    spec = _spec()
    return TensorDict({
        "observation": torch.randn(n, N_OBS, generator=g),
        "action": (torch.rand(n, H, 2, generator=g) * 2 - 1) * spec.space.high,
        expert_key: (torch.rand(n, H, 2, generator=g) * 2 - 1) * spec.space.high,
        valid_key: torch.tensor(valid, dtype=torch.bool).unsqueeze(-1),
        ("next", "observation"): torch.randn(n, N_OBS, generator=g),
        ("next", "reward"): torch.randn(n, 1, generator=g),
        ("next", "done"): torch.zeros(n, 1, dtype=torch.bool),
        ("next", "terminated"): torch.zeros(n, 1, dtype=torch.bool),
    }, [n])


def _grads(params) -> list[torch.Tensor | None]:
    return [p.grad for p in params.values(True, True)]


def _has_grad(params) -> bool:
    return any(g is not None and g.abs().sum() > 0 for g in _grads(params))


def _zero_grad(loss: DAggerDDPGLoss) -> None:
    for p in loss.parameters():
        p.grad = None


# ---------------------------------------------------------------------- loss tests
def test_loss_out_keys_and_values():
    loss = _loss(lambda_=0.3)
    out = loss(_data())
    for key in loss.out_keys:
        assert key in out.keys(), key
    assert "td_error" in out.keys()
    assert {k for k in out.keys() if k.startswith("loss_")} == {
        "loss_actor", "loss_imitation", "loss_value"}
    for key in out.keys():
        assert torch.isfinite(out[key]).all(), key
    assert out["imitation_fraction"].item() == pytest.approx(0.5)
    assert out["loss_imitation"].item() == pytest.approx(0.7 * out["imitation_mse"].item())
    # loss_actor is lambda times DDPG's actor loss
    ddpg_actor, _ = loss.loss_actor(_data())
    assert out["loss_actor"].item() == pytest.approx(0.3 * ddpg_actor.item(), rel=1e-6)
    for key in ("loss_actor", "loss_imitation", "loss_value", "imitation_mse"):
        assert out[key].shape == torch.Size([])


@pytest.mark.parametrize("which,actor_grad,value_grad", [
    ("loss_value", False, True),
    ("loss_actor", True, False),
    ("loss_imitation", True, False),
])
def test_loss_backprops_only_where_it_should(which, actor_grad, value_grad):
    loss = _loss(lambda_=0.5)
    out = loss(_data())
    _zero_grad(loss)
    out[which].backward()
    assert _has_grad(loss.actor_network_params) is actor_grad
    assert _has_grad(loss.value_network_params) is value_grad
    for g in _grads(loss.actor_network_params) + _grads(loss.value_network_params):
        assert g is None or torch.isfinite(g).all()


def test_actor_step_objective_matches_sota_split():
    """actor optimizer on loss_actor + loss_imitation, critic optimizer on loss_value."""
    loss = _loss(lambda_=0.5)
    actor_opt = torch.optim.Adam(loss.actor_network_params.values(True, True), lr=1e-2)
    value_opt = torch.optim.Adam(loss.value_network_params.values(True, True), lr=1e-2)
    data = _data()
    before_v = [p.detach().clone() for p in loss.value_network_params.values(True, True)]
    out = loss(data)
    (out["loss_actor"] + out["loss_imitation"]).backward()
    actor_opt.step()
    actor_opt.zero_grad()
    after_v = list(loss.value_network_params.values(True, True))
    assert all(torch.equal(a, b) for a, b in zip(before_v, after_v))
    out = loss(data)
    out["loss_value"].backward()
    value_opt.step()
    assert not all(torch.equal(a, b) for a, b in
                   zip(before_v, loss.value_network_params.values(True, True)))


def test_masked_mse_matches_hand_computation():
    h = 2
    actor = _actor(horizon=h)
    lin = next(m for m in actor.modules() if isinstance(m, nn.Linear))
    a = [[0.6, -1.0], [0.0, 2.5]]  # the actor's guess for every sample (weights zero)
    with torch.no_grad():
        lin.weight.zero_()
        lin.bias.copy_(torch.tensor(a).flatten())
    loss = DAggerDDPGLoss(actor, _value(horizon=h), lambda_=0.25,
                          action_scale=torch.tensor([1.2, 5.0]))
    loss.make_value_estimator(ValueEstimators.TD0, gamma=0.9)
    SoftUpdate(loss, tau=0.01)
    e = [[[0.0, 0.0], [0.0, 0.0]],      # valid
         [[9.0, 9.0], [9.0, 9.0]],      # not valid: ignored
         [[1.2, -5.0], [-1.2, 5.0]]]    # valid
    valid = [True, False, True]
    data = TensorDict({
        "observation": torch.randn(3, N_OBS),
        "action": torch.zeros(3, h, 2),
        ("expert", "solution"): torch.tensor(e),
        ("expert", "valid"): torch.tensor(valid).unsqueeze(-1),
        ("next", "observation"): torch.randn(3, N_OBS),
        ("next", "reward"): torch.randn(3, 1),
        ("next", "done"): torch.zeros(3, 1, dtype=torch.bool),
        ("next", "terminated"): torch.zeros(3, 1, dtype=torch.bool),
    }, [3])
    scale = [1.2, 5.0]
    per = []
    for i in (0, 2):
        sq = [((a[k][c] - e[i][k][c]) / scale[c]) ** 2 for k in range(h) for c in range(2)]
        per.append(sum(sq) / len(sq))
    expected = sum(per) / 2
    out = loss(data)
    assert out["imitation_mse"].item() == pytest.approx(expected, rel=1e-6)
    assert out["loss_imitation"].item() == pytest.approx(0.75 * expected, rel=1e-6)
    assert out["imitation_fraction"].item() == pytest.approx(2 / 3)
    # a valid mask without the trailing singleton dim gives the same
    data.set(("expert", "valid"), torch.tensor(valid))
    assert loss(data)["imitation_mse"].item() == pytest.approx(expected, rel=1e-6)


def test_action_scale_of_horizon_shape_equals_per_control_scale():
    data = _data()
    mse_a = _loss(action_scale=U_HIGH)(data)["imitation_mse"]
    mse_b = _loss(action_scale=U_HIGH.expand(H, 2))(data)["imitation_mse"]
    mse_1 = _loss()(data)["imitation_mse"]
    assert mse_a.item() == pytest.approx(mse_b.item(), rel=1e-6)
    assert mse_a.item() != pytest.approx(mse_1.item())


def test_no_valid_sample_gives_zero_without_nan():
    loss = _loss(lambda_=0.2)
    data = _data(valid=(False,) * 4)
    data.set(("expert", "solution"), torch.full((4, H, 2), float("nan")))  # garbage labels
    out = loss(data)
    assert out["imitation_mse"].item() == 0.0
    assert out["loss_imitation"].item() == 0.0
    assert out["imitation_fraction"].item() == 0.0
    _zero_grad(loss)
    out["loss_imitation"].backward()
    for g in _grads(loss.actor_network_params):
        assert g is not None and torch.isfinite(g).all() and (g == 0).all()
    # NaN labels on invalid samples do not leak into a mixed batch either
    data = _data()
    data.get(("expert", "solution"))[~data.get(("expert", "valid")).squeeze(-1)] = float("nan")
    out = loss(data)
    _zero_grad(loss)
    (out["loss_actor"] + out["loss_imitation"]).backward()
    assert torch.isfinite(out["imitation_mse"])
    assert all(torch.isfinite(g).all() for g in _grads(loss.actor_network_params))


def test_lambda_one_is_plain_ddpg():
    loss = _loss(lambda_=1.0)
    data = _data()
    out = loss(data)
    assert out["loss_imitation"].item() == 0.0
    assert out["imitation_mse"].item() > 0  # still reported
    ddpg_actor, _ = loss.loss_actor(data)
    assert out["loss_actor"].item() == pytest.approx(ddpg_actor.item())
    # no expert entries needed without DAgger
    out = loss(data.exclude("expert"))
    assert out["loss_imitation"].item() == 0.0
    with pytest.raises(KeyError, match="ensure_expert_keys"):
        _loss(lambda_=0.5)(data.exclude("expert"))


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan"), "0.5", None, True])
def test_invalid_lambda_raises(bad):
    with pytest.raises(ValueError, match="lambda_"):
        DAggerDDPGLoss(_actor(), _value(), lambda_=bad)
    loss = _loss()
    with pytest.raises(ValueError, match="lambda_"):
        loss.lambda_ = bad
    assert loss.lambda_ == 0.5


def test_invalid_action_scale_raises():
    with pytest.raises(ValueError, match="action_scale"):
        DAggerDDPGLoss(_actor(), _value(), action_scale=torch.tensor([1.0, 0.0]))


def test_gamma_goes_through_the_value_estimator():
    with pytest.raises(TypeError):
        DAggerDDPGLoss(_actor(), _value(), gamma=0.9)
    loss = _loss()
    assert loss.value_estimator.gamma.item() == pytest.approx(0.9)


def test_set_keys_renames_expert_entries():
    loss = _loss(lambda_=0.5)
    ref = loss(_data())
    loss.set_keys(expert_action=("label", "u"), expert_valid=("label", "ok"))
    assert ("label", "u") in loss.in_keys and ("label", "ok") in loss.in_keys
    assert ("expert", "solution") not in loss.in_keys
    renamed = _data(expert_key=("label", "u"), valid_key=("label", "ok"))
    out = loss(renamed)
    assert out["imitation_mse"].item() == pytest.approx(ref["imitation_mse"].item(), rel=1e-6)
    with pytest.raises(KeyError):
        loss(_data())
    loss.set_keys(expert_action=None, expert_valid=None)  # back to the defaults
    assert loss.tensor_keys.expert_action == ("expert", "solution")
    assert loss(_data())["imitation_mse"].item() == pytest.approx(
        ref["imitation_mse"].item(), rel=1e-6)
    with pytest.raises(ValueError):
        loss.set_keys(not_a_key="x")


def test_default_keys():
    keys = DAggerDDPGLoss.default_keys()
    assert keys.expert_action == ("expert", "solution")
    assert keys.expert_valid == ("expert", "valid")
    assert keys.state_action_value == "state_action_value"  # DDPG's are kept


def test_loss_on_multi_dim_batch():
    loss = _loss()
    data = torch.stack([_data(seed=1), _data(seed=2)], 0)  # [2, 6]
    out = loss(data)
    assert out["imitation_fraction"].item() == pytest.approx(0.5)
    flat = loss(data.reshape(-1))
    assert out["imitation_mse"].item() == pytest.approx(flat["imitation_mse"].item(), rel=1e-6)


# ---------------------------------------------------------------------- buffer helpers
def test_ensure_expert_keys_fills_only_missing():
    td = TensorDict({"observation": torch.zeros(3, 2), ("next", "observation"): torch.zeros(3, 2)},
                    [3])
    ensure_expert_keys(td, horizon=7)
    for prefix in ((), ("next",)):
        assert td[prefix + ("expert", "solution")].shape == (3, 7, 2)
        assert td[prefix + ("expert", "valid")].shape == (3, 1)
        assert td[prefix + ("expert", "valid")].dtype == torch.bool
        assert not td[prefix + ("expert", "valid")].any()
        assert td[prefix + ("expert", "guess_quality")].shape == (3, 1)
    td.set(("expert", "valid"), torch.ones(3, 1, dtype=torch.bool))
    ensure_expert_keys(td, horizon=7)
    assert td["expert", "valid"].all()
    # an existing quality entry is kept, not overwritten with zeros
    given = TensorDict({("expert", "guess_quality"): torch.full((3, 1), 2.0)}, [3])
    assert (ensure_expert_keys(given, 7)["expert", "guess_quality"] == 2.0).all()


def test_gated_buffer_roundtrip(tmp_path):
    for scratch in (None, tmp_path / "rb"):
        rb = make_gated_replay_buffer(50, 4, scratch_dir=scratch)
        td = ensure_expert_keys(TensorDict({"observation": torch.randn(10, 3)}, [10]), 25)
        td.set(("expert", "valid"), torch.arange(10).unsqueeze(-1) % 2 == 0)
        rb.extend(td)
        s = rb.sample()
        assert s.batch_size == (4,)
        assert s["expert", "solution"].shape == (4, 25, 2)
        assert s["expert", "valid"].dtype == torch.bool
    with pytest.raises(ValueError):
        make_gated_replay_buffer(0, 4)


# ---------------------------------------------------------------------- gate
@pytest.fixture(scope="module")
def track():
    return generate_track(0)


def _gated_env(track, threshold: float, seed: int = 0) -> TransformedEnv:
    plant = PathTrackingEnv(track, seed=seed, v0=5.0)
    gate = DAggerGate(CobylaSolver(PathTrackingObjective(), max_evals=60), threshold=threshold)
    fast = CobylaSolver(PathTrackingObjective(), max_evals=20, stop=QualityBelow(0.1))
    return TransformedEnv(plant, Compose(MPCTransform(fast, reward_mode="evals",
                                                      tracking_key="xte"), gate))


def test_gate_specs(track):
    env = _gated_env(track, threshold=1.0)
    check_env_specs(env)
    spec = env.observation_spec["expert"]
    assert spec["solution"].shape == (25, 2) and spec["solution"].dtype == torch.float32
    assert spec["valid"].dtype == torch.bool and spec["valid"].shape == (1,)
    assert spec["guess_quality"].dtype == torch.float32
    assert spec["solve_time"].dtype == torch.float32
    assert env.action_spec.shape == (25, 2)  # the gate leaves the guess spec alone
    td = env.reset()
    assert not td["expert", "valid"].any() and (td["expert", "solution"] == 0).all()


def test_gate_must_be_outside_the_mpc_transform(track):
    gate = DAggerGate(CobylaSolver(PathTrackingObjective(), max_evals=60), threshold=0.0)
    env = TransformedEnv(PathTrackingEnv(track, seed=0),
                         Compose(gate, MPCTransform(CobylaSolver(
                             PathTrackingObjective(), max_evals=20, stop=QualityBelow(0.1)),
                             tracking_key="xte")))
    with pytest.raises(ValueError, match="after"):
        env.action_spec


def test_threshold_zero_always_queries(track):
    env = _gated_env(track, threshold=0.0)
    gate = env.transform[-1]
    td = env.rollout(4, break_when_any_done=False)
    nxt = td["next", "expert"]
    assert nxt["valid"].all()
    assert gate.n_queries == gate.n_steps == 4
    assert (nxt["solve_time"] > 0).all()
    assert (nxt["guess_quality"] > 0).all()
    assert (nxt["solution"].abs().sum((-1, -2)) > 0).all()
    high = env.action_spec.space.high
    assert (nxt["solution"].abs() <= high + 1e-5).all()
    # the labels of step t reach the root of step t + 1 (step_mdp), zeros after reset
    assert torch.equal(td["expert", "solution"][1:], nxt["solution"][:-1])
    assert not td["expert", "valid"][0].any()


def test_huge_threshold_never_queries(track):
    env = _gated_env(track, threshold=1e9)
    gate = env.transform[-1]
    td = env.rollout(4, break_when_any_done=False)
    nxt = td["next", "expert"]
    assert not nxt["valid"].any()
    assert (nxt["solution"] == 0).all() and (nxt["solve_time"] == 0).all()
    assert (nxt["guess_quality"] > 0).all()  # quality is measured even when not queried
    assert gate.n_queries == 0 and gate.n_steps == 4


def test_gate_sees_the_guess_not_the_control(track):
    """Compose runs _inv_call last-to-first: the gate reads the (H, 2) guess."""
    env = _gated_env(track, threshold=1e9)
    gate = env.transform[-1]
    expert = CobylaSolver(PathTrackingObjective(), max_evals=200)

    def step_with(guess):
        td = env.reset()
        query = env.base_env.mpc_query()
        expected = gate.guess_quality(query, guess.numpy())
        td.set("action", guess)
        out = env.step(td)
        return out["next", "expert", "guess_quality"].item(), expected, query

    zeros = torch.zeros(25, 2)
    xte_zero, exp_zero, query = step_with(zeros)
    good = torch.as_tensor(expert.solve(query, np.zeros((25, 2))).solution, dtype=torch.float32)
    xte_good, exp_good, _ = step_with(good)
    assert xte_zero == pytest.approx(exp_zero, rel=1e-5)
    assert xte_good == pytest.approx(exp_good, rel=1e-5)
    assert xte_good < 0.5 * xte_zero


def test_gate_threshold_splits_queries(track):
    env = _gated_env(track, threshold=0.0)
    td = env.rollout(3, break_when_any_done=False)
    thr = float(td["next", "expert", "guess_quality"].median())
    env = _gated_env(track, threshold=thr)
    td = env.rollout(3, break_when_any_done=False)  # same seed: same random guesses
    nxt = td["next", "expert"]
    assert torch.equal(nxt["valid"], nxt["guess_quality"] > thr)
    assert env.transform[-1].n_queries == int(nxt["valid"].sum())


def test_invalid_threshold_raises():
    with pytest.raises(ValueError, match="threshold"):
        DAggerGate(CobylaSolver(PathTrackingObjective(), max_evals=60), threshold=math.nan)


def test_rollouts_through_gated_buffer_keep_keys(track):
    env = _gated_env(track, threshold=0.0)
    td = align_expert_labels(env.rollout(4, break_when_any_done=False))
    assert torch.equal(td["expert", "valid"], td["next", "expert", "valid"])
    assert td["expert", "valid"].all()
    rb = make_gated_replay_buffer(100, 5)
    rb.extend(td)
    # an ungated rollout, filled with empty labels, fits the same layout
    plain = TransformedEnv(PathTrackingEnv(track, seed=1, v0=5.0),
                           MPCTransform(CobylaSolver(PathTrackingObjective(), max_evals=20,
                                                     stop=QualityBelow(0.1)),
                                        reward_mode="evals", tracking_key="xte"))
    quality = "guess_quality"  # the gate's quality entry
    td2 = ensure_expert_keys(plain.rollout(3, break_when_any_done=False), horizon=25,
                             quality_key=quality)
    rb.extend(align_expert_labels(td2))
    assert len(rb) == 7
    s = rb.sample()
    for key in [("expert", "solution"), ("expert", "valid"), ("expert", quality),
                ("expert", "solve_time"), ("next", "expert", "solution"), ("mpc", "solution"),
                "observation", "action", ("next", "reward")]:
        assert key in s.keys(True, True), key
    assert s["expert", "solution"].shape == (5, 25, 2)
    assert s["expert", "valid"].shape == (5, 1) and s["expert", "valid"].dtype == torch.bool
    all_ = rb[:]
    assert int(all_["expert", "valid"].sum()) == 4  # the 4 gated ones, not the 3 plain ones

    # and the loss trains on it
    n_obs = env.observation_spec["observation"].shape[-1]
    torch.manual_seed(0)
    loss = DAggerDDPGLoss(_actor(25, n_obs), _value(25, n_obs), lambda_=0.5,
                          action_scale=env.action_spec.space.high)
    loss.make_value_estimator(ValueEstimators.TD0, gamma=0.99)
    SoftUpdate(loss, tau=0.01)
    out = loss(rb[:])
    assert out["imitation_fraction"].item() == pytest.approx(4 / 7)
    (out["loss_actor"] + out["loss_imitation"] + out["loss_value"]).backward()
    assert all(torch.isfinite(v).all() for v in out.values())
