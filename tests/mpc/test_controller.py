"""The deployable controller and the lean solve path: same numbers as the TorchRL env."""
from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import TransformedEnv

from torchrl_warmstart.envs import MPCTransform
from torchrl_warmstart.mpc import (CobylaSolver, NoStop, PreviousSolutionWarmStart, QualityBelow,
                                   SolveStatus, available_backends)
from torchrl_warmstart.mpc import cobyla as cobyla_mod
from torchrl_warmstart.mpc.controller import WarmStartedMPC, shift_plan
from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective
from torchrl_warmstart.problems.path_tracking.env import PathTrackingEnv
from torchrl_warmstart.problems.path_tracking.io import PathTrackingIO
from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery
from torchrl_warmstart.problems.runner import rollout_episode

BACKENDS = [b for b in ("scipy_fortran", "nlopt", "nlopt_bobyqa") if b in available_backends()]


def _query(track, s=20.0, dy=0.0, v=8.0):
    pose = track.pose_at(s)
    return PathTrackingQuery(track, np.array([pose[0], pose[1] + dy, pose[2], v]), np.zeros(2))


def _reference_solve(solver: CobylaSolver, query, guess):
    """The solve as a plain loop over scipy's Fortran COBYLA, stop and cap by exception."""
    kernel, args = solver.objective.bind(query)
    z0 = (np.clip(guess, -solver.u_scale, solver.u_scale) / solver.u_scale).ravel()
    if solver.blocking is not None:
        kernel, args = solver.blocking.bind(kernel, args)
        z0 = solver.blocking.project(z0)
    seen = []

    def fun(z, _con=None):
        c, q = kernel(z, *args)
        seen.append((c, q, z.copy()))
        if solver.stop(c, q, len(seen)) or len(seen) >= solver.max_evals:
            raise cobyla_mod._Stop()
        return c

    try:
        cobyla_mod._run_scipy_fortran(fun, z0, solver.rhobeg, solver.rhoend, solver.max_evals)
    except cobyla_mod._Stop:
        pass
    best = min(range(len(seen)), key=lambda i: seen[i][0])
    return len(seen), seen[best][0], seen[best][2]


@pytest.mark.parametrize("blocking", [None, 5])
@pytest.mark.parametrize("cap", [1, 3, 40])
def test_lean_solve_equals_the_reference_loop(gen_track, blocking, cap):
    solver = CobylaSolver(PathTrackingObjective(), max_evals=cap, stop=QualityBelow(0.3), blocking=blocking)
    rng = np.random.default_rng(0)
    for s in (5.0, 20.0, 33.0):
        q = _query(gen_track, s, dy=float(rng.normal(0, 0.2)))
        guess = rng.normal(0, 0.2, (25, 2))
        res = solver.solve(q, guess)
        n, cost, z = _reference_solve(solver, q, guess)
        plan = z if blocking is None else solver.blocking.expand(z)
        assert (res.n_evals, res.cost) == (n, cost)
        np.testing.assert_array_equal(
            res.solution, np.clip(plan, -1, 1).reshape(25, 2) * solver.u_scale)


def test_a_guess_meeting_the_rule_never_starts_the_backend(gen_track, monkeypatch):
    q = _query(gen_track)
    good = CobylaSolver(PathTrackingObjective(), max_evals=200, stop=NoStop(), blocking=5).solve(q, np.zeros((25, 2)))
    solver = CobylaSolver(PathTrackingObjective(), max_evals=100, stop=QualityBelow(good.quality + 1e-6), blocking=5)

    def boom(*_a, **_k):
        raise AssertionError("the backend was started")

    monkeypatch.setattr(cobyla_mod._ScipyFortranBackend, "run", boom)
    res = solver.solve(q, good.solution)
    assert res.n_evals == 1 and res.status == SolveStatus.EARLY_STOP and res.early_stop
    capped = CobylaSolver(PathTrackingObjective(), max_evals=1, stop=NoStop(), blocking=5).solve(q, np.zeros((25, 2)))
    assert capped.n_evals == 1 and capped.status == SolveStatus.MAX_EVALS


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("cap", [2, 7, 30])
def test_every_backend_stops_exactly_at_the_cap(gen_track, backend, cap):
    solver = CobylaSolver(PathTrackingObjective(), max_evals=cap, stop=NoStop(), blocking=5, backend=backend,
                          rhoend=1e-12)
    res = solver.solve(_query(gen_track, dy=0.3), np.zeros((25, 2)))
    assert res.n_evals == cap and res.status == SolveStatus.MAX_EVALS


@pytest.mark.parametrize("backend", BACKENDS)
def test_backends_stop_early_and_keep_working_after(gen_track, backend):
    """A forced stop (nlopt) or an interruption (f2py) leaves the cached backend usable."""
    q = _query(gen_track, dy=0.2)
    solver = CobylaSolver(PathTrackingObjective(), max_evals=60, stop=QualityBelow(1e9), blocking=5, backend=backend)
    assert solver.solve(q, np.zeros((25, 2))).n_evals == 1
    solver.stop = NoStop()
    solver.max_evals = 25  # a changed cap rebuilds the backend
    first = solver.solve(q, np.zeros((25, 2)))
    again = pickle.loads(pickle.dumps(solver)).solve(q, np.zeros((25, 2)))
    assert first.n_evals == again.n_evals == 25 and first.cost == again.cost


def test_controller_drives_the_plant_exactly_as_the_torchrl_env(gen_track):
    """Same guesses, evaluations and solutions as the MPC env's rollout (previous start)."""
    steps = 25
    env = TransformedEnv(PathTrackingEnv(gen_track, seed=3),
                         MPCTransform(CobylaSolver(PathTrackingObjective(), max_evals=30,
                                                   blocking=5), tracking_key="xte"))
    env.set_seed(3)
    ro = rollout_episode(env, PreviousSolutionWarmStart(), steps)

    plant = PathTrackingEnv(gen_track, seed=3)
    plant.set_seed(3)
    plant.reset()
    io = PathTrackingIO(plant.lookahead_points, plant.lookahead_spacing)
    ctrl = WarmStartedMPC(CobylaSolver(PathTrackingObjective(), max_evals=30, blocking=5), "previous", io=io)
    ctrl.reset(gen_track)
    for t in range(steps):
        obs = io.observe(plant.state_np, plant._last_u)
        np.testing.assert_array_equal(obs, ro["observation"][t].numpy())
        u = ctrl(plant.state_np, plant._last_u)
        assert ctrl.last_result.n_evals == int(ro["next", "mpc", "n_evals"][t])
        np.testing.assert_array_equal(np.float32(ctrl.last_result.solution),
                                      ro["next", "mpc", "solution"][t].numpy())
        plant.step(TensorDict({"action": torch.as_tensor(u, dtype=torch.float32)}, []))
    assert ctrl.policy_time >= 0.0


def test_controller_runs_a_policy_function_and_checks_its_arguments(gen_track):
    calls = []

    def policy(obs):
        calls.append(obs.shape)
        return np.zeros((25, 2))

    ctrl = WarmStartedMPC(CobylaSolver(PathTrackingObjective(), max_evals=10, blocking=5), policy,
                          io=PathTrackingIO(track=gen_track))
    state = np.r_[gen_track.pose_at(0.0), 5.0]
    assert ctrl(state).shape == (2,) and calls == [(25,)]
    with pytest.raises(ValueError, match="warm_start"):
        WarmStartedMPC(CobylaSolver(PathTrackingObjective(), max_evals=10), "best")
    with pytest.raises(ValueError, match="io="):
        WarmStartedMPC(CobylaSolver(PathTrackingObjective(), max_evals=10))(state)
    np.testing.assert_array_equal(shift_plan(np.arange(6.0).reshape(3, 2))[-1], [4.0, 5.0])


def test_transform_outputs_match_their_spec(gen_track):
    env = TransformedEnv(PathTrackingEnv(gen_track, seed=0),
                         MPCTransform(CobylaSolver(PathTrackingObjective(), max_evals=10,
                                                   blocking=5),
                                      reward_mode="evals", tracking_key="xte"))
    ro = env.rollout(3)
    spec = env.observation_spec["mpc"]
    for key in ("solution", "solve_time", "n_evals", "early_stop", "quality", "cost"):
        assert ro["next", "mpc", key].dtype == spec[key].dtype
        assert ro["next", "mpc", key].shape[1:] == spec[key].shape
    n = ro["next", "mpc", "n_evals"].float()
    expected = -(n / 10.0 + ro["next", "xte"].abs())
    torch.testing.assert_close(ro["next", "reward"], expected, rtol=0, atol=0)
    # the reset entry is a fresh zero td each episode (not a shared template)
    a, b = env.reset(), env.reset()
    a["mpc", "solution"].fill_(1.0)
    assert float(b["mpc", "solution"].abs().sum()) == 0.0


# ------------------------------------------------------------------ bad input (issue 29)
def _deployed(track=None):
    from torchrl_warmstart.problems.path_tracking.tracks import generate_track

    track = track or generate_track(0)
    ctrl = WarmStartedMPC(CobylaSolver(PathTrackingObjective(), max_evals=5, blocking=5),
                          "previous", io=PathTrackingIO(track=None))
    return ctrl, track


@pytest.mark.parametrize("state,error,words", [
    (np.zeros(6), ValueError, "shape (6,), expected (4,)"),
    (np.zeros((2, 4)), ValueError, "shape (2, 4)"),
    ("0 0 0 0", TypeError, "string"),
    (["a", "b", "c", "d"], TypeError, "not a numeric state"),
    ([0.0, 0.0, np.inf, 5.0], ValueError, "non-finite"),
    (np.array([0.0, np.nan, 0.0, 5.0]), ValueError, "NaN/inf"),
])
def test_a_bad_state_is_refused_naming_the_problem(state, error, words):
    ctrl, track = _deployed()
    ctrl.reset(track)
    with pytest.raises(error, match=None) as ei:
        ctrl(state)
    assert words in str(ei.value)
    assert ctrl.last_result is None  # nothing was solved


def test_a_state_far_from_the_track_is_refused_not_driven_at_full_lock():
    ctrl, track = _deployed()
    ctrl.reset(track)
    far = np.r_[track.pose_at(0.0)[:2] + 1e6, 0.0, 5.0]
    with pytest.raises(ValueError, match="from the centerline .* max_offset"):
        ctrl(far)
    on = np.r_[track.pose_at(0.0), 5.0]
    assert np.all(np.abs(ctrl(on)) < np.array([1.2, 5.0]) + 1e-9)  # still usable after


def test_a_step_before_reset_says_to_reset():
    ctrl, _ = _deployed()
    with pytest.raises(RuntimeError, match=r"reset\(track\)"):
        ctrl(np.zeros(4))


def test_a_residual_policy_gets_the_previous_plan_and_refuses_without_one():
    from torchrl_warmstart.learning.fast_policy import NumpyWarmStart
    from torchrl_warmstart.learning.policy import make_policy

    net = make_policy(25, 25, torch.tensor([1.2, 5.0]), hidden=(16, 16), residual=True)
    fast = NumpyWarmStart(net)
    with pytest.raises(ValueError, match="previous"):
        fast.forward_numpy(np.zeros(25, dtype=np.float32))
    ctrl, track = _deployed()
    ctrl = WarmStartedMPC(ctrl.solver, fast.controller_warm_start(), io=PathTrackingIO())
    ctrl.reset(track)
    u = ctrl(np.r_[track.pose_at(0.0), 5.0])
    assert ctrl.needs_previous and u.shape == (2,)
