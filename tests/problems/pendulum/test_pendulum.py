"""The pendulum problem's own pieces: model = plant, cost and quality, scenes, config errors."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from torchrl_warmstart.config import load_group
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.mpc.mppi import MPPISolver
from torchrl_warmstart.problems import make_problem
from torchrl_warmstart.problems.pendulum.env import PendulumEnv
from torchrl_warmstart.problems.pendulum.model import (PendulumCostWeights, PendulumMPPIModel,
                                                       PendulumParams, PendulumQuery,
                                                       pendulum_step, upright_error)


def _problem(**env):
    cfg = dict(load_group("env", "pendulum"))
    cfg.update(env)
    return make_problem(cfg, load_group("solver", "pendulum_mppi"),
                        load_group("expert", "pendulum_mppi"))


def test_model_rollout_is_the_plant_step():
    p = PendulumParams("heavy", mass=1.5, length=1.2, damping=0.3)
    u = torch.randn(3, 25, 1, dtype=torch.float64) * 2
    x0 = np.array([0.4, -1.0])
    ctx = PendulumMPPIModel().prepare(PendulumQuery(x0, p), 25, torch.device("cpu"), torch.float64)
    states = PendulumMPPIModel().rollout(ctx, u)
    for k in range(3):
        x = x0
        for t in range(25):
            x = pendulum_step(x, float(u[k, t, 0]), p)
            np.testing.assert_allclose(states[k, t].numpy(), x, rtol=1e-10, atol=1e-12)


def test_cost_terms_and_quality():
    model = PendulumMPPIModel(PendulumCostWeights(angle=2.0, velocity=0.5, torque=0.1))
    states = torch.tensor([[[math.pi + 0.1, 1.0], [math.pi - 0.3, -2.0]]])
    u = torch.tensor([[[1.0], [-2.0]]])
    cost, quality, terms = model.assess(None, states, u)
    assert terms["angle"].item() == pytest.approx(2.0 * (0.01 + 0.09), rel=1e-5)
    assert terms["velocity"].item() == pytest.approx(0.5 * 5.0)
    assert terms["torque"].item() == pytest.approx(0.1 * 5.0)
    assert cost.item() == pytest.approx(sum(t.item() for t in terms.values()))
    assert quality.item() == pytest.approx(0.2, rel=1e-5)  # mean |angle error| (rad)
    assert float(upright_error(torch.tensor(3 * math.pi))) == pytest.approx(0.0, abs=1e-6)


def test_plant_applies_the_clipped_torque_and_succeeds_when_held_upright():
    env = PendulumEnv([PendulumParams()], torque_max=2.0, hold_steps=3, seed=0)
    td = env.reset()
    td.set("action", torch.tensor([9.0]))
    nxt = env.step(td)["next"]
    np.testing.assert_allclose(nxt["state"].double().numpy(),
                               pendulum_step(np.zeros(2), 2.0, PendulumParams()), rtol=1e-6)
    assert nxt["observation"][-1].item() == 2.0  # last torque, clipped
    # placed at the upright at rest, zero torque keeps it there: success on the 3rd step
    env._state = np.array([math.pi, 0.0])
    outcomes = []
    for _ in range(3):
        nxt = env.step(td.set("action", torch.zeros(1)))["next"]
        outcomes.append((bool(nxt["upright"]), bool(nxt["swung_up"]), bool(nxt["terminated"])))
    assert outcomes == [(True, False, False), (True, False, False), (True, True, True)]


def test_scenes_are_named_presets_and_train_test_are_disjoint():
    p = _problem()
    train, test = p.scene_names("train"), p.scene_names("test")
    assert not set(train) & set(test)
    heavy, long_ = p.load_scenes(["heavy", "long"])
    assert heavy.mass > 1.0 and long_.length > 1.0 and heavy.dt == long_.dt == 0.05
    with pytest.raises(ConfigError, match="unknown pendulum scene 'tall'.*default"):
        p.load_scene("tall")


@pytest.mark.parametrize("env, match", [
    ({"torque": 3.0}, r"unknown key\(s\) \['torque'\] in config group 'env'"),
    ({"scenes": {"default": {"mas": 1.0}}}, r"env.scenes.default"),
    ({"train_scenes": "default"}, r"env.train_scenes='default' must be a non-empty list"),
])
def test_config_errors_name_the_key(env, match):
    with pytest.raises(ConfigError, match=match):
        _problem(**env).scene_names("train")


def test_solver_errors_name_the_key():
    with pytest.raises(ConfigError, match="reward_mode"):
        make_problem(load_group("env", "pendulum"),
                     {**load_group("solver", "pendulum_mppi"), "reward_mode": "time"})
    with pytest.raises(ConfigError, match="noise_sigma"):
        make_problem(load_group("env", "pendulum"),
                     {**load_group("solver", "pendulum_mppi"), "noise_sigma": [1.0, 1.0]})


@pytest.mark.usefixtures("one_torch_thread")
def test_the_mpc_swings_the_pendulum_up_and_the_warm_start_matters():
    """Closed loop on the default pendulum: MPPI with the previous solution as guess swings
    it up; from all zeros at the same budget it is slower or fails (why a warm start)."""
    p = PendulumParams()
    steps = {}
    for method in ("previous", "zeros"):
        solver = MPPISolver(PendulumMPPIModel(), horizon=25, u_max=[4.0], noise_sigma=[2.0],
                            num_samples=128, seed=0)
        x, guess, held = np.zeros(2), np.zeros((25, 1)), 0
        for step in range(300):
            sol = solver.solve(PendulumQuery(x, p), guess).solution
            guess = np.r_[sol[1:], sol[-1:]] if method == "previous" else np.zeros((25, 1))
            x = pendulum_step(x, sol[0, 0], p)
            held = held + 1 if abs(upright_error(x[0])) < 0.1 else 0
            if held >= 20:
                break
        steps[method] = step + 1 if held >= 20 else math.inf
    assert steps["previous"] < 300
    assert steps["previous"] < steps["zeros"]
