"""Full laps on the real tracks (slow: ~1 minute each). Run with `pytest -m slow`."""
from __future__ import annotations

import pytest
import torch
from torchrl.envs import TransformedEnv

from torchrl_warmstart.envs import MPCTransform
from torchrl_warmstart.mpc import CobylaSolver, PreviousSolutionWarmStart, ZerosWarmStart
from torchrl_warmstart.mpc.stop import QualityBelow
from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective
from torchrl_warmstart.problems.path_tracking.env import PathTrackingEnv
from torchrl_warmstart.problems.path_tracking.tracks import get_track


@pytest.mark.slow
@pytest.mark.parametrize("name", ["Zandvoort", "Nuerburgring"])
def test_previous_solution_completes_a_lap_at_cap_100(f1tenth_dir, name):
    env = TransformedEnv(PathTrackingEnv(get_track(name, f1tenth_dir), seed=0),
                         MPCTransform(CobylaSolver(PathTrackingObjective(), max_evals=100,
                                                   stop=QualityBelow(0.1)), tracking_key="xte"))
    with torch.no_grad():
        r = env.rollout(10_000, PreviousSolutionWarmStart(), break_when_any_done=True)
    assert r["next", "lap_completed"][-1].item()
    assert r["next", "xte"].abs().mean() < 0.1


@pytest.mark.slow
def test_zeros_leave_the_nuerburgring_at_cap_100(f1tenth_dir):
    # what we measured (README): zeros cannot take the first hairpin at cap 100
    env = TransformedEnv(PathTrackingEnv(get_track("Nuerburgring", f1tenth_dir), seed=0),
                         MPCTransform(CobylaSolver(PathTrackingObjective(), max_evals=100,
                                                   stop=QualityBelow(0.1)), tracking_key="xte"))
    with torch.no_grad():
        r = env.rollout(10_000, ZerosWarmStart(25), break_when_any_done=True)
    assert not r["next", "lap_completed"][-1].item()
    assert r["next", "progress"][-1].item() < 0.2


def _default_env(track, seed=0, **solver_overrides):
    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.config.builders import make_env, make_solver

    env_cfg = load_group("env", "f1tenth")  # composed with its defaults (the stop rule)
    solver_cfg = load_group("solver", "cobyla")
    solver = make_solver(solver_cfg, env_cfg, **solver_overrides)
    return make_env(env_cfg, solver_cfg, [track], seed=seed, solver=solver)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["Hockenheim", "hairpin_0"])
def test_default_problem_takes_the_tightest_hairpins_at_cap_100(f1tenth_dir, name):
    # Hockenheim's 1.39 m hairpin (the tightest of the ten tracks) and a generated 1.2 m one:
    # the curvature-limited speed reference gives the previous-solution MPC enough re-solves
    # per metre of corner (without it the car leaves Hockenheim at 46% of the lap)
    env = _default_env(get_track(name, f1tenth_dir))
    with torch.no_grad():
        r = env.rollout(10_000, PreviousSolutionWarmStart(), break_when_any_done=True)
    assert r["next", "lap_completed"][-1].item()
    assert r["next", "xte"].abs().max() < 0.8


@pytest.mark.slow
@pytest.mark.parametrize("start", ["zeros", "previous"])
def test_every_classical_start_takes_a_0_8_m_hairpin_at_cap_100(start):
    # issue 19 item 5: a generated track whose three hairpins are R 0.8-1.0 m (the tightest
    # 0.8 m needs atan(2.89 / 0.8) = 1.30 rad: env.steer_max = 1.4), the converge rule with the
    # start's trust radius (under the default cost rule zeros leaves it: docs/stop_rules.md),
    # cap 100, full lap from rest, seed 0
    import numpy as np
    from omegaconf import OmegaConf

    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.mpc.stop import start_solver_overrides
    from torchrl_warmstart.problems import make_problem

    env_cfg = OmegaConf.to_container(load_group("env", "f1tenth"), resolve=True)
    solver_cfg = OmegaConf.to_container(load_group("solver", "cobyla"), resolve=True)
    solver_cfg["stop"] = OmegaConf.to_container(load_group("solver/stop", "converge"), resolve=True)
    assert env_cfg["steer_max"] >= np.arctan(2.89 / 0.8)
    problem = make_problem(env_cfg, solver_cfg)
    solver = problem.make_solver(budget=100, **start_solver_overrides(solver_cfg["stop"], start))
    env = problem.make_env([get_track("hairpin_0_r0.8-1.0")], seed=0, solver=solver)
    policy = ZerosWarmStart(25) if start == "zeros" else PreviousSolutionWarmStart()
    with torch.no_grad():
        r = env.rollout(10_000, policy, break_when_any_done=True)
    assert r["next", "lap_completed"][-1].item()
    assert r["next", "xte"].abs().mean() < 0.06
