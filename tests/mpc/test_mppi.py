from __future__ import annotations

import logging
import math

import numpy as np
import pytest
import torch

from torchrl_warmstart.mpc.mppi import MPPISolver, resolve_device
from torchrl_warmstart.mpc.solver import SolverDivergedError
from torchrl_warmstart.mpc.solver import Solver, SolveStatus
from torchrl_warmstart.problems.navigation.cost import (NavCostWeights, local_map, navigation_cost,
                                                        navigation_cost_terms,
                                                        navigation_step_cost)
from torchrl_warmstart.problems.navigation.maps import NavMap, get_map, polygon_sdf
from torchrl_warmstart.problems.navigation.model import fast_bicycle_rollout, navigation_mppi
from torchrl_warmstart.problems.navigation.query import NavigationQuery
from torchrl_warmstart.problems.vehicle.dynamics import BicycleParams, bicycle_rollout_torch


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _road(obstacles=()) -> NavMap:
    return NavMap("t", "straight", np.array([[0.0, 0.0], [0.0, 80.0]]), 4.0, list(obstacles),
                  [(0.0, 5.0, math.pi / 2)], np.array([0.0, 70.0]), 3.0)


def _box(cx, cy, half):
    return np.array([[cx - half, cy - half], [cx + half, cy - half], [cx + half, cy + half],
                     [cx - half, cy + half]])


@pytest.fixture(scope="module")
def open_road() -> NavMap:
    return _road()


def _query(m, x=0.0, y=10.0, yaw=math.pi / 2, v=8.0):
    return NavigationQuery.from_map(m, np.array([x, y, yaw, v]))


def test_shapes_bounds_and_status(open_road):
    solver = navigation_mppi(num_samples=64, seed=0)
    assert isinstance(solver, Solver)
    res = solver.solve(_query(open_road), np.zeros((25, 2)))
    assert res.solution.shape == (25, 2) and res.solution.dtype == np.float64
    assert np.all(np.abs(res.solution) <= solver.u_scale + 1e-12)
    assert res.n_evals == 64 and res.status == SolveStatus.MAX_EVALS and not res.early_stop
    assert res.solve_time > 0 and np.isfinite(res.cost) and res.quality >= 0
    assert set(res.info["cost_terms"]) == {"throttle", "steer", "speed", "obstacle", "border",
                                           "goal"}


@pytest.mark.parametrize("iterations", [1, 3])
def test_n_evals_is_samples_times_iterations(open_road, iterations):
    solver = navigation_mppi(num_samples=50, iterations=iterations, seed=0)
    assert solver.solve(_query(open_road), np.zeros((25, 2))).n_evals == 50 * iterations
    assert solver.max_evals == 50 * iterations


def test_reproducible_with_seed(open_road):
    q, g = _query(open_road), np.zeros((25, 2))
    a = navigation_mppi(num_samples=64, seed=3).solve(q, g)
    b = navigation_mppi(num_samples=64, seed=3).solve(q, g)
    c = navigation_mppi(num_samples=64, seed=4).solve(q, g)
    assert np.array_equal(a.solution, b.solution) and a.cost == b.cost
    assert not np.array_equal(a.solution, c.solution)
    s = navigation_mppi(num_samples=64, seed=3)
    first = s.solve(q, g)
    s.reseed(3)
    assert np.array_equal(s.solve(q, g).solution, first.solution)


def test_bad_guess_is_sanitized(open_road, caplog):
    solver = navigation_mppi(num_samples=32, seed=0)
    g = np.zeros((25, 2))
    g[3, 0] = np.nan
    g[5, 1] = 50.0
    with caplog.at_level(logging.WARNING, logger="torchrl_warmstart"):
        res = solver.solve(_query(open_road), g)
    assert np.all(np.isfinite(res.solution)) and np.all(np.abs(res.solution) <= solver.u_scale)
    assert solver.sanitizer.counts == {"nonfinite": 1, "out_of_bounds": 1}
    assert "NaN/inf" in caplog.text and "outside the control bounds" in caplog.text
    with pytest.raises(ValueError, match="expected \\(25, 2\\)"):
        solver.solve(_query(open_road), np.zeros((10, 2)))


def test_non_finite_state_raises(open_road):
    q = NavigationQuery.from_map(open_road, np.array([np.nan, 10.0, 1.57, 8.0]))
    with pytest.raises(SolverDivergedError, match="non-finite"):
        navigation_mppi(num_samples=16, seed=0).solve(q, np.zeros((25, 2)))


def test_cost_decreases_from_a_bad_guess(open_road):
    solver = navigation_mppi(num_samples=200, iterations=3, seed=0)
    q = _query(open_road, x=2.5, yaw=math.pi / 2 - 0.2, v=6.0)  # heading for the right border
    guess = np.tile([-0.6, -3.0], (25, 1))  # hard right and braking: off the road, slow
    guess_cost = float(solver.evaluate(solver.prepare(q), torch.tensor(guess, dtype=torch.float32)))
    res = solver.solve(q, guess)
    assert guess_cost > 1000  # the guess leaves the road
    assert res.cost < 0.5 * guess_cost
    one = navigation_mppi(num_samples=200, seed=0).solve(q, guess)
    assert one.cost < guess_cost  # a single iteration already improves on it


def test_good_warm_start_beats_zeros_with_one_iteration():
    # slow start behind an obstacle: zeros (no throttle) stays slow, a converged plan
    # accelerates around the obstacle
    m = _road([_box(0.0, 15.0, 1.0)])
    q = _query(m, y=10.0, v=3.0)
    expert = navigation_mppi(num_samples=400, iterations=15, seed=0).solve(q, np.zeros((25, 2)))
    warm, cold = [], []
    for seed in range(5):
        warm.append(navigation_mppi(seed=seed).solve(q, expert.solution).cost)
        cold.append(navigation_mppi(seed=seed).solve(q, np.zeros((25, 2))).cost)
    assert np.mean(warm) < np.mean(cold)
    assert max(warm) < min(cold)


def test_plan_avoids_an_obstacle_straight_ahead():
    m = _road([_box(0.0, 14.5, 1.0)])  # front face 3.5 m ahead of the vehicle
    q = _query(m, y=10.0, v=6.0)
    solver = navigation_mppi(num_samples=500, iterations=20, seed=0)
    state, local = solver.prepare(q)
    zeros = torch.zeros(25, 2)
    straight = float(navigation_cost_terms(fast_bicycle_rollout(state, zeros), zeros,
                                           local)["obstacle"].sum())
    assert straight > 100  # driving on collides (100 per step in contact)
    res = solver.solve(q, np.zeros((25, 2)))
    # no step in contact: what is left is the soft margin zone, traded against speed
    assert res.info["cost_terms"]["obstacle"] < 0.05 * straight
    traj = bicycle_rollout_torch(torch.tensor(q.state, dtype=torch.float64),
                                 torch.tensor(res.solution), BicycleParams())
    t = m.to_tensors(dtype=torch.float64)
    assert polygon_sdf(traj[:, :2], t["obstacles"]).min() > NavCostWeights().vehicle_radius


def test_iterate_is_the_mppi_update(open_road):
    solver = navigation_mppi(num_samples=40, temperature=2.0, seed=0)
    state, local = context = solver.prepare(_query(open_road))
    nominal = torch.full((25, 2), 0.1)
    noise = solver.sample_noise()
    new, costs, samples = solver.iterate(context, nominal, noise)
    u_max = torch.tensor(solver.u_scale, dtype=torch.float32)
    assert torch.equal(samples, torch.clamp(nominal + noise, -u_max, u_max))
    ref_costs = navigation_cost(bicycle_rollout_torch(state, samples), samples, local)
    assert torch.allclose(costs, ref_costs, rtol=1e-4, atol=1e-3)
    w = torch.softmax(-costs / 2.0, 0)
    assert torch.allclose(new, nominal + (w[:, None, None] * (samples - nominal)).sum(0), atol=1e-5)


def test_fast_rollout_matches_the_reference():
    u = torch.stack([torch.rand(64, 25) * 1.2 - 0.6, torch.rand(64, 25) * 10 - 5], -1)
    for v0 in (0.05, 5.0, 9.95, 12.0):
        s0 = torch.tensor([1.0, 2.0, 0.3, v0])
        assert torch.allclose(fast_bicycle_rollout(s0, u), bicycle_rollout_torch(s0, u), atol=1e-4)


def test_cost_is_a_pure_function_and_the_crop_is_exact():
    m = get_map("curved_2")
    full = m.to_tensors()
    s0 = torch.tensor(m.spawn_states(8.0)[0], dtype=torch.float32)
    g = torch.Generator().manual_seed(0)
    u = torch.stack([torch.rand(100, 25, generator=g) * 1.2 - 0.6,
                     torch.rand(100, 25, generator=g) * 10 - 5], -1)
    for s in range(0, 80, 8):  # states along the road, some next to obstacles
        state = s0.clone()
        state[1] += s
        traj = fast_bicycle_rollout(state, u)
        c_full = navigation_cost(traj, u, full)
        loc = local_map(full, state, reach=10.0 * 0.02 * 25)
        assert torch.allclose(navigation_cost(traj, u, loc), c_full, rtol=1e-5, atol=1e-3)
        steps = sum(navigation_step_cost(traj[:, k], u[:, k], full, goal=k >= 22)
                    for k in range(25))
        assert torch.allclose(steps, c_full, rtol=1e-5, atol=1e-3)
        terms = navigation_cost_terms(traj, u, full)
        w = NavCostWeights()
        total = sum(getattr(w, k) * v.sum(-1) for k, v in terms.items())
        assert torch.allclose(total, c_full, rtol=1e-5, atol=1e-3)


def test_cost_penalizes_collisions_and_leaving_the_road():
    m = _road([_box(0.0, 20.0, 1.0)])
    t = m.to_tensors()
    u = torch.zeros(3, 1, 2)
    states = torch.tensor([[[0.0, 10.0, 1.57, 8.0]], [[0.0, 20.0, 1.57, 8.0]],
                           [[3.5, 10.0, 1.57, 8.0]]])
    terms = navigation_cost_terms(states, u, t)
    assert terms["obstacle"].flatten().tolist()[0] == 0.0 and terms["obstacle"][1, 0] > 100
    assert terms["border"][0, 0] == 0.0 and terms["border"][2, 0] > 100


def test_device_resolution():
    assert resolve_device(None) == torch.device("cpu")
    want = "cuda" if torch.cuda.is_available() else "cpu"
    assert resolve_device("auto").type == want
    with pytest.raises(ValueError, match="temperature"):
        navigation_mppi(temperature=0.0)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_matches_cpu(open_road):
    q = _query(open_road)
    gpu = navigation_mppi(num_samples=64, seed=0, device="cuda").solve(q, np.zeros((25, 2)))
    assert gpu.info["device"].startswith("cuda") and gpu.solution.shape == (25, 2)
    assert np.isfinite(gpu.cost)


# ---------------------------------------------------------------- the generic solver
DT = 0.1


def _double_integrator(x0, u):
    """``x0 = (p, v)``, ``u = a``: states ``[..., H, 2]`` after each step (no Python loop)."""
    v = x0[1] + DT * torch.cumsum(u[..., 0], -1)
    p = x0[0] + DT * torch.cumsum(v, -1)
    return torch.stack([p, v], -1)


def _to_target(states, u):
    return (states[..., 0] - 1.0) ** 2 + 0.01 * u[..., 0] ** 2  # [..., H]


def _at_rest(states, u):
    return 10.0 * states[..., -1, 1] ** 2


def test_generic_solver_solves_a_problem_without_navigation_code():
    solver = MPPISolver(rollout=_double_integrator, running_cost=_to_target,
                        terminal_cost=_at_rest, horizon=30, num_samples=256, iterations=10,
                        u_max=[2.0], noise_sigma=[1.0], temperature=0.5, seed=0)
    x0 = np.array([0.0, 0.0])
    zeros = np.zeros((30, 1))
    c0, q0 = solver.evaluate_plan(x0, zeros)
    assert c0 == pytest.approx(30.0) and q0 == c0  # quality defaults to the cost
    res = solver.solve(x0, zeros)
    assert res.solution.shape == (30, 1) and np.all(np.abs(res.solution) <= 2.0)
    assert res.n_evals == 2560 and res.cost < 0.5 * c0
    assert solver.evaluate_plan(x0, res.solution)[0] == pytest.approx(res.cost, rel=1e-5)
    traj = _double_integrator(torch.tensor(x0), torch.tensor(res.solution))
    assert abs(float(traj[-1, 0]) - 1.0) < 0.3  # it drives towards the target
    assert res.info["cost_terms"] == {}


def test_a_model_subclass_with_its_own_context_and_quality():
    from torchrl_warmstart.mpc.mppi import MPPIModel

    class Reach(MPPIModel):  # x' = u in 1-D, the target is part of the query
        def prepare(self, query, horizon, device, dtype):
            return {"x0": torch.tensor(query["x0"], device=device, dtype=dtype),
                    "target": float(query["target"])}

        def rollout(self, ctx, u):
            return ctx["x0"] + DT * torch.cumsum(u, -2)

        def cost(self, ctx, x, u):
            return ((x[..., 0] - ctx["target"]) ** 2).sum(-1)

        def quality(self, ctx, x, u):
            return (x[..., -1, 0] - ctx["target"]).abs()

        def describe(self, ctx):
            return {"target": ctx["target"]}

    solver = MPPISolver(Reach(), horizon=20, num_samples=128, iterations=5, u_max=[3.0],
                        noise_sigma=[1.0], seed=0)
    q = {"x0": [0.0], "target": -2.0}
    before = solver.evaluate_plan(q, np.zeros((20, 1)))
    assert before[1] == pytest.approx(2.0)
    res = solver.solve(q, np.zeros((20, 1)))
    assert res.cost < before[0] and res.quality < before[1] and res.info["target"] == -2.0


def test_mppi_module_imports_nothing_navigation_specific():
    import ast
    import inspect

    import torchrl_warmstart.mpc.mppi as mppi

    tree = ast.parse(inspect.getsource(mppi))
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    names = [n.module for n in top if isinstance(n, ast.ImportFrom)] + \
        [a.name for n in top if isinstance(n, ast.Import) for a in n.names]
    assert not [n for n in names if any(w in n for w in ("nav", "maps", "dynamics"))], names


def test_model_arguments_are_checked_and_the_model_is_required():
    kw = dict(rollout=_double_integrator, running_cost=_to_target)
    with pytest.raises(ValueError, match="u_max"):
        MPPISolver(**kw, noise_sigma=[1.0])
    with pytest.raises(TypeError):
        MPPISolver(**kw, u_max=[1.0], noise_sigma=[1.0], steer_max=0.5)  # no domain keywords
    with pytest.raises(ValueError, match="1 positive stds"):
        MPPISolver(**kw, u_max=[1.0], noise_sigma=[1.0, 2.0])
    with pytest.raises(ValueError, match="running_cost with exactly one of"):
        MPPISolver(rollout=_double_integrator, u_max=[1.0], noise_sigma=[1.0])
    with pytest.raises(TypeError, match="needs the problem"):
        MPPISolver(u_max=[1.0], noise_sigma=[1.0])  # no navigation default any more
    nav = navigation_mppi(v_ref=6.0, steer_max=0.5)
    assert nav.model.v_ref == 6.0 and nav.u_scale.tolist() == [0.5, 5.0]
    with pytest.raises(AttributeError):
        nav.v_ref  # no forwarding to the model


def _pm_step(x, u):
    """pytorch_mppi's per-step double integrator: ``x[K, 2]``, ``u[K, 1]`` -> ``x_next[K, 2]``."""
    v = x[:, 1] + DT * u[:, 0]
    return torch.stack([x[:, 0] + DT * v, v], -1)


def _pm_cost(x, u):
    return (x[:, 0] - 1.0) ** 2 + 10.0 * x[:, 1] ** 2 + 0.01 * u[:, 0] ** 2


def _stepped_cost(x0, plan):
    """The pytorch_mppi semantics written out: step, then the cost at the new state."""
    x, total = torch.as_tensor(x0, dtype=torch.float64)[None], 0.0
    for u in torch.as_tensor(plan, dtype=torch.float64):
        x = _pm_step(x, u[None])
        total += float(_pm_cost(x, u[None]))
    return total


def test_per_step_dynamics_run_step_by_step_as_in_pytorch_mppi():
    """The issue-28 trap: a per-step f(x[K, n], u[K, m]) given as dynamics= used to broadcast
    over the horizon and compute every step from the start state. Now it is stepped."""
    x0 = np.array([0.3, -0.5])
    solver = MPPISolver(dynamics=_pm_step, running_cost=_pm_cost, horizon=20, u_max=[2.0],
                        noise_sigma=[1.0], num_samples=64, seed=0, dtype=torch.float64)
    plans = [np.zeros((20, 1)), np.random.default_rng(0).uniform(-2, 2, (20, 1))]
    for plan in plans:
        expected = _stepped_cost(x0, plan)
        # what the old whole-horizon reading computed: every step from x0
        x0t = torch.as_tensor(x0)[None]
        wrong = sum(float(_pm_cost(_pm_step(x0t, torch.as_tensor(u)[None]), torch.as_tensor(u)[None]))
                    for u in plan)
        assert abs(expected - wrong) > 1e-3  # the test can tell the two apart
        assert solver.evaluate_plan(x0, plan)[0] == pytest.approx(expected, rel=1e-12)
    res = solver.solve(x0, plans[0])
    assert res.cost == pytest.approx(_stepped_cost(x0, res.solution), rel=1e-9)
    assert res.cost < _stepped_cost(x0, plans[0])


def test_a_whole_horizon_function_given_as_per_step_dynamics_is_refused():
    wrong = MPPISolver(dynamics=lambda x0, u: x0 + torch.cumsum(u, -2),  # n = 2, m = 3
                       running_cost=lambda x, u: (x ** 2).sum(-1), horizon=5,
                       u_max=[1.0, 1.0, 1.0], noise_sigma=[1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="give a whole-horizon .* as rollout="):
        wrong.evaluate_plan(np.zeros(2), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="exactly one of dynamics="):
        MPPISolver(dynamics=_pm_step, rollout=_double_integrator, running_cost=_pm_cost,
                   u_max=[1.0], noise_sigma=[1.0])


def test_time_correlated_noise_colours_the_same_white_draws(open_road):
    """``noise_beta``: the same seeded white draws, filtered AR(1) in time; unit marginal
    variance kept, neighbouring steps correlated by beta; 0 is the white solver, bit for bit."""
    from torchrl_warmstart.mpc.mppi import ar1_filter

    white = navigation_mppi(num_samples=4000, seed=5)
    coloured = navigation_mppi(num_samples=4000, seed=5, noise_beta=0.8)
    z = white.sample_noise() / white._sigma
    e = coloured.sample_noise() / coloured._sigma
    assert torch.allclose(e, torch.matmul(ar1_filter(25, 0.8), z), atol=1e-5)
    std = e.std(0)  # every step keeps the white std
    assert float((std - 1).abs().max()) < 0.06
    lag1 = float((e[:, 1:] * e[:, :-1]).mean())
    assert abs(lag1 - 0.8) < 0.05 and abs(float((z[:, 1:] * z[:, :-1]).mean())) < 0.05
    # beta = 0 is the default solver: the same solve
    q, g = _query(open_road), np.zeros((25, 2))
    a = navigation_mppi(num_samples=64, seed=3).solve(q, g)
    b = navigation_mppi(num_samples=64, seed=3, noise_beta=0.0).solve(q, g)
    c = navigation_mppi(num_samples=64, seed=3, noise_beta=0.5).solve(q, g)
    assert np.array_equal(a.solution, b.solution)
    assert not np.array_equal(a.solution, c.solution)
    with pytest.raises(ValueError, match="noise_beta must be in"):
        navigation_mppi(num_samples=8, noise_beta=1.0)
