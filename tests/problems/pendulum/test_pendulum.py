"""The pendulum on the state-space base: its callables, plant and config errors."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from torchrl_warmstart.config import load_group
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.problems import make_problem
from torchrl_warmstart.problems.pendulum.problem import PendulumProblem
from torchrl_warmstart.problems.state_space import ops


def _problem(**env):
    return make_problem({**load_group("env", "pendulum"), **env},
                        load_group("solver", "pendulum_mppi"), load_group("expert", "pendulum_mppi"))


def test_the_mppi_rollout_is_the_plant_step():
    p = _problem()
    scene = p.load_scene("heavy")
    solver = p.make_solver(seed=0)
    u = torch.randn(3, 25, 1, dtype=torch.float32) * 2
    x0 = np.array([0.4, -1.0])
    ctx = solver.prepare(p.decode_query({"state": x0, "scene": np.array([0])}, [scene]))
    states = solver.model.rollout(ctx, u)
    for k in range(3):
        x = x0
        for t in range(25):
            x = PendulumProblem.step(x, u[k, t].double().numpy(), scene.params)
            np.testing.assert_allclose(states[k, t].numpy(), x, rtol=1e-4, atol=1e-4)


def test_cost_terms_are_weighted_by_the_solver_group():
    p = make_problem(load_group("env", "pendulum"),
                     {**load_group("solver", "pendulum_mppi"),
                      "weights": {"angle": 2.0, "velocity": 0.5, "torque": 0.1}})
    model = p.make_solver().model
    states = torch.tensor([[[math.pi + 0.1, 1.0], [math.pi - 0.3, -2.0]]])
    u = torch.tensor([[[1.0], [-2.0]]])
    cost, quality, terms = model.assess((None, p.load_scene("default").params), states, u)
    assert terms["angle"].item() == pytest.approx(2.0 * (0.01 + 0.09), rel=1e-5)
    assert terms["velocity"].item() == pytest.approx(0.5 * 5.0)
    assert terms["torque"].item() == pytest.approx(0.1 * 5.0)
    assert cost.item() == pytest.approx(sum(t.item() for t in terms.values()))
    assert quality.item() == pytest.approx(0.2, rel=1e-5)
    assert float(ops.angle_error(torch.tensor(3 * math.pi), math.pi)) == pytest.approx(0.0, abs=1e-6)


def test_plant_clips_the_torque_and_succeeds_when_held_upright():
    p = _problem(hold_steps=3, u_max=[2.0], noise_std=0.0)
    env = p.make_plant(p.load_scenes(["default"]), seed=0)
    td = env.reset()
    nxt = env.step(td.set("action", torch.tensor([9.0])))["next"]
    assert nxt["observation"][-1].item() == 2.0  # last torque, clipped
    env.x = np.array([math.pi, 0.0])
    outcomes = []
    for _ in range(3):
        nxt = env.step(td.set("action", torch.zeros(1)))["next"]
        outcomes.append((bool(nxt["upright"]), bool(nxt["swung_up"]), bool(nxt["terminated"])))
    assert outcomes == [(True, False, False), (True, False, False), (True, True, True)]


@pytest.mark.parametrize("env, match", [
    ({"torque": 3.0}, r"unknown key\(s\) \['torque'\] in config group 'env'"),
    ({"scenes": {"default": {"mas": 1.0}}}, r"env.scenes.default"),
    ({"u_max": [1.0, 1.0]}, r"env.u_max=\[1.0, 1.0\] must be 1 positive"),
])
def test_config_errors_name_the_key(env, match):
    with pytest.raises(ConfigError, match=match):
        _problem(**env)


def test_unknown_scene_names_the_presets():
    with pytest.raises(ConfigError, match="unknown pendulum 'tall'.*default"):
        _problem().load_scene("tall")
