from __future__ import annotations

import numpy as np
import pytest
import torch

from torchrl_warmstart.problems.vehicle.dynamics import (BicycleParams, bicycle_rollout_np,
                                                         bicycle_rollout_torch, bicycle_step_np,
                                                         bicycle_step_torch)


def test_numpy_and_torch_paths_agree():
    rng = np.random.default_rng(0)
    states = np.c_[rng.normal(0, 5, (64, 2)), rng.uniform(-np.pi, np.pi, 64), rng.uniform(0, 10, 64)]
    controls = np.c_[rng.uniform(-1.2, 1.2, (64, 25)), rng.uniform(-5, 5, (64, 25))]
    controls = np.stack([controls[:, :25], controls[:, 25:]], -1)
    ref = np.stack([bicycle_rollout_np(s, u) for s, u in zip(states, controls)])
    got = bicycle_rollout_torch(torch.as_tensor(states), torch.as_tensor(controls)).numpy()
    assert np.allclose(ref, got, atol=1e-10)


def test_single_step_values():
    p = BicycleParams()
    s = bicycle_step_np(np.array([1.0, 2.0, np.pi / 2, 5.0]), np.array([0.3, 2.0]))
    assert s[0] == pytest.approx(1.0, abs=1e-12)
    assert s[1] == pytest.approx(2.0 + 5.0 * p.dt)
    assert s[2] == pytest.approx(np.pi / 2 + 5.0 / p.wheelbase * np.tan(0.3) * p.dt)
    assert s[3] == pytest.approx(5.0 + 2.0 * p.dt)


def test_speed_is_capped_and_nonnegative():
    traj = bicycle_rollout_np(np.array([0, 0, 0, 9.99]), np.tile([0.0, 5.0], (50, 1)))
    assert traj[:, 3].max() == pytest.approx(10.0)
    traj = bicycle_rollout_np(np.array([0, 0, 0, 0.05]), np.tile([0.0, -5.0], (50, 1)))
    assert traj[:, 3].min() == 0.0
    s = bicycle_step_torch(torch.tensor([0.0, 0.0, 0.0, 9.99]), torch.tensor([0.0, 5.0]))
    assert float(s[3]) == pytest.approx(10.0)


def test_plant_noise_has_configured_std():
    p = BicycleParams(noise_std=0.01)
    rng = np.random.default_rng(0)
    s0 = np.array([0.0, 0.0, 0.0, 5.0])
    clean = bicycle_step_np(s0, np.zeros(2), p)
    noisy = np.stack([bicycle_step_np(s0, np.zeros(2), p, rng=rng) for _ in range(4000)])
    diff = noisy[:, :3] - clean[:3]
    assert np.allclose(diff.std(0), 0.01, rtol=0.08)
    assert np.allclose(diff.mean(0), 0.0, atol=1e-3)
    # the MPC's internal model is noise-free
    assert np.array_equal(bicycle_step_np(s0, np.zeros(2), p), clean)
