from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import check_env_specs

from torchrl_warmstart.envs import MPCTransform
from torchrl_warmstart.mpc import CobylaSolver, PreviousSolutionWarmStart, ZerosWarmStart
from torchrl_warmstart.mpc.stop import QualityBelow
from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective
from torchrl_warmstart.problems.path_tracking.env import PathTrackingEnv, observation_size


def _env(track, cap=40, reward_mode="time", **kw):
    return TransformedEnv(PathTrackingEnv(track, seed=0, **kw),
                          MPCTransform(CobylaSolver(PathTrackingObjective(), max_evals=cap,
                                                    stop=QualityBelow(0.1)),
                                       reward_mode=reward_mode, tracking_key="xte"))


def test_plant_and_mpc_env_specs(gen_track):
    check_env_specs(PathTrackingEnv(gen_track, seed=0))
    env = _env(gen_track)
    check_env_specs(env)
    assert env.action_spec.shape == (25, 2)
    assert env.observation_spec["observation"].shape == (observation_size(10),)
    assert torch.allclose(env.action_spec.space.high[0], torch.tensor([1.2, 5.0]))


def test_observation_content(gen_track):
    env = PathTrackingEnv(gen_track, seed=0)
    td = env.reset()
    obs = td["observation"]
    assert obs[0].abs() < 1e-6 and obs[1].abs() < 1e-6  # start on the centerline, aligned
    pts = obs[5:].view(10, 2)
    # upcoming centerline points lie ahead of the car, ~0.5 m apart
    assert torch.all(pts[:, 0] > 0)
    assert torch.allclose(pts[0].norm(), torch.tensor(0.5), atol=0.05)


def test_transform_applies_first_control_and_rewards(gen_track):
    env = _env(gen_track, cap=50, reward_mode="evals")
    td = env.reset()
    td = ZerosWarmStart(25)(td)
    td = env.step(td)
    nxt = td["next"]
    sol = nxt["mpc", "solution"]
    assert sol.shape == (25, 2)
    # the outer action is still the guess, the applied control is the solution's first row
    assert td["action"].shape == (25, 2)
    n = nxt["mpc", "n_evals"].float()
    expected = -(n / 50.0 + nxt["xte"].abs())
    assert torch.allclose(nxt["reward"], expected)
    # the plant applied exactly the solution's first control
    assert np.allclose(env.base_env._last_u, sol[0].double().numpy(), atol=1e-6)


def test_time_reward_uses_solve_time(gen_track):
    env = _env(gen_track, cap=30, reward_mode="time")
    r = env.rollout(3, ZerosWarmStart(25))
    expected = -(r["next", "mpc", "solve_time"] + r["next", "xte"].abs())
    assert torch.allclose(r["next", "reward"], expected)


def test_previous_solution_reduces_evaluations(gen_track):
    zeros = _env(gen_track, cap=100).rollout(150, ZerosWarmStart(25), break_when_any_done=True)
    prev = _env(gen_track, cap=100).rollout(150, PreviousSolutionWarmStart(),
                                            break_when_any_done=True)
    assert prev["next", "mpc", "cost"].mean() < zeros["next", "mpc", "cost"].mean()


def test_short_closed_loop_stays_on_track_and_progresses(gen_track):
    env = _env(gen_track, cap=100)
    r = env.rollout(400, PreviousSolutionWarmStart(), break_when_any_done=True)
    assert r.shape[0] == 400  # no off-track termination
    prog = r["next", "progress"].squeeze(-1)
    assert prog[-1] > 0.3  # ~60 m of a 160 m lap in 8 s from rest
    assert r["next", "xte"].abs().mean() < 0.3


def test_off_track_terminates_without_lap(gen_track):
    env = PathTrackingEnv(gen_track, seed=0, v0=8.0)
    r = env.rollout(500, lambda td: td.set("action", torch.tensor([1.2, 0.0])),
                    break_when_any_done=True)
    assert r["next", "terminated"][-1].item()
    assert not r["next", "lap_completed"][-1].item()
    assert r.shape[0] < 500


def test_lap_completion_is_recorded(gen_track):
    env = _env(gen_track, cap=100, v0=10.0)
    r = env.rollout(3000, PreviousSolutionWarmStart(), break_when_any_done=True)
    assert r["next", "lap_completed"][-1].item()
    assert r["next", "terminated"][-1].item()
    assert r["next", "progress"][-1].item() >= 1.0


def test_track_choice_and_noise_are_seeded(gen_track):
    from torchrl_warmstart.problems.path_tracking.tracks import generate_track

    tracks = [gen_track, generate_track(1)]
    a = PathTrackingEnv(tracks, seed=3, random_start=True)
    b = PathTrackingEnv(tracks, seed=3, random_start=True)
    ra = a.rollout(20, lambda td: td.set("action", torch.zeros(2)))
    rb = b.rollout(20, lambda td: td.set("action", torch.zeros(2)))
    assert torch.equal(ra["next", "state"], rb["next", "state"])
