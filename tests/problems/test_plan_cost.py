"""The solver's plan cost as a training signal: parity of every problem's differentiable
plan cost with the solver's own evaluation, its gradient, and the recorded queries."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import TransformedEnv

from torchrl_warmstart.config import load_group
from torchrl_warmstart.envs.plan_query import PlanQueryRecorder
from torchrl_warmstart.mpc.mppi import MPPISolver
from torchrl_warmstart.mpc.plan_cost import FiniteDifferencePlanCost, MPPIPlanCost
from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery
from torchrl_warmstart.problems import make_problem


def _path_problem(**solver):
    s = load_group("solver", "cobyla")
    s.update(solver)
    return make_problem(load_group("env", "f1tenth"), s, load_group("expert", "cobyla"))


def _random_queries(problem, names, n, seed=0):
    """Perturbed on-track states, random last controls and random (partly out-of-bound) guesses."""
    rng = np.random.default_rng(seed)
    tracks = problem.load_scenes(names)
    rows, plans, queries = [], [], []
    for _ in range(n):
        i = int(rng.integers(len(tracks)))
        tr = tracks[i]
        pose = tr.pose_at(float(rng.uniform(0, tr.length)))
        st = np.r_[pose[:2] + rng.normal(0, 0.3, 2), pose[2] + rng.normal(0, 0.15),
                   rng.uniform(0, 10)]
        last = rng.uniform(-1, 1, 2) * [1.2, 5.0]
        q = PathTrackingQuery(tr, st, last, tr.frame(st).segment)
        rows.append(problem.encode_query(q, tracks))
        queries.append(q)
        plans.append(rng.uniform(-1.2, 1.2, (25, 2)) * [1.2, 5.0])
    td = TensorDict({k: torch.stack([r[k] for r in rows]) for k in rows[0]}, [n])
    return td, torch.tensor(np.array(plans)), queries


def _first_evaluation(solver, query, plan):
    """What the solver evaluates first from ``plan``: sanitize, normalize, block, expand."""
    g = np.clip(plan, -solver.u_scale, solver.u_scale) / solver.u_scale
    z = g.ravel()
    if solver.blocking is not None:
        z = solver.blocking.expand(solver.blocking.project(z)).ravel()
    kernel, args = solver.objective.bind(query)
    return kernel(np.ascontiguousarray(z), *args)


@pytest.mark.parametrize("blocking", [5, None])
def test_path_tracking_twin_matches_kernel(blocking):
    problem = _path_problem(blocking=blocking)
    names = ["Zandvoort", "Sochi", "Hockenheim"]
    td, plans, queries = _random_queries(problem, names, 48)
    twin = problem.plan_cost(names, dtype=torch.float64)
    cost, quality = twin(td, plans)
    solver = problem.make_solver()
    ref = np.array([_first_evaluation(solver, q, p) for q, p in zip(queries, plans.numpy())])
    assert problem.plan_cost_kind == "twin"
    np.testing.assert_allclose(cost.numpy(), ref[:, 0], rtol=1e-6)
    np.testing.assert_allclose(quality.detach().numpy(), ref[:, 1], rtol=1e-6)
    # and it is the value a solve from that guess starts from (cap 1: one evaluation)
    one = problem.make_solver(budget=1)
    for q, p, c in zip(queries[:5], plans.numpy()[:5], cost.numpy()[:5]):
        assert one.solve(q, p).cost == pytest.approx(c, rel=1e-6)


def test_path_tracking_twin_gradient_matches_finite_differences():
    problem = _path_problem()
    names = ["Zandvoort", "Hockenheim"]
    td, plans, _ = _random_queries(problem, names, 6, seed=3)
    plans = plans.clamp(-torch.tensor([1.1, 4.5]), torch.tensor([1.1, 4.5]))  # inside the box
    twin = problem.plan_cost(names, dtype=torch.float64)
    p1 = plans.clone().requires_grad_(True)
    twin(td, p1)[0].sum().backward()
    fd = FiniteDifferencePlanCost(problem.make_solver(),
                                  lambda r: problem.decode_query(r, problem.load_scenes(names)),
                                  step=1e-5)
    p2 = plans.clone().requires_grad_(True)
    c_fd, _ = fd(td, p2)
    c_fd.sum().backward()
    np.testing.assert_allclose(c_fd.detach().numpy(), twin(td, plans)[0].detach().numpy(),
                               rtol=1e-9)
    g1, g2 = p1.grad.numpy().ravel(), p2.grad.numpy().ravel()
    assert np.linalg.norm(g1) > 0
    # the window's argmin can switch between the two probes: compare directions
    assert g1 @ g2 / (np.linalg.norm(g1) * np.linalg.norm(g2)) > 0.99


@pytest.mark.parametrize("blocking", [5, None])
def test_compiled_twin_matches_the_torch_twin_in_value_and_gradient(blocking):
    """The compiled rollout and its hand-written adjoint give the torch form's cost and
    autograd gradient (float64), bound ties and out-of-bound guesses included."""
    problem = _path_problem(blocking=blocking)
    names = ["Zandvoort", "Sochi", "Hockenheim"]
    td, plans, _ = _random_queries(problem, names, 40, seed=5)
    plans[:4, :3] = torch.tensor([1.2, 5.0], dtype=plans.dtype)  # exactly at the bounds
    twin = problem.plan_cost(names, dtype=torch.float64)
    grads, values = [], []
    for compiled in (False, True):
        twin.compiled = compiled
        p = plans.clone().requires_grad_(True)
        cost, quality = twin(td, p)
        (cost * torch.linspace(0.5, 1.5, len(cost), dtype=cost.dtype)).sum().backward()
        grads.append(p.grad.numpy())
        values.append((cost.detach().numpy(), quality.detach().numpy()))
    np.testing.assert_allclose(values[1][0], values[0][0], rtol=1e-10)
    np.testing.assert_allclose(values[1][1], values[0][1], rtol=1e-10)
    scale = np.abs(grads[0]).max()
    assert scale > 0
    np.testing.assert_allclose(grads[1], grads[0], rtol=1e-8, atol=1e-10 * scale)


def test_query_recorder_rollout_scores_like_the_solver():
    problem = _path_problem()
    names = ["Zandvoort", "Sochi"]
    scenes = problem.load_scenes(names)
    plant = problem.make_plant(scenes, seed=1, random_start=True)
    from torchrl_warmstart.envs.mpc_transform import MPCTransform

    solver = problem.make_solver(budget=1)
    env = TransformedEnv(plant, MPCTransform(solver, reward_mode="evals"))
    env.append_transform(PlanQueryRecorder(problem, scenes))
    ro = env.rollout(6)  # the zeros guess (random policy off: fixed guesses below)
    assert ro["query", "state"].dtype == torch.float64
    assert set(ro["query", "scene"].unique().tolist()) <= {0, 1}
    twin = problem.plan_cost(names, dtype=torch.float64)
    cost, _ = twin(ro["query"], ro["action"].double())
    # the cap-1 solver's cost is its one evaluation of the guess: the twin's value
    np.testing.assert_allclose(cost.numpy(), ro["next", "mpc", "cost"].reshape(-1).double().numpy(),
                               rtol=1e-5)  # mpc/cost is stored as float32


def test_expert_data_queries_rebuilt():
    problem = _path_problem()
    names = ["Zandvoort", "Sochi"]
    td, _, queries = _random_queries(problem, names, 5, seed=2)
    obs = torch.zeros(5, 25)
    obs[:, 3:5] = td["last_control"].float()
    data = TensorDict({"state": td["state"].float(), "observation": obs,
                       ("episode", "track"): td["scene"]}, [5])
    out = problem.plan_queries(data, names)
    assert torch.equal(out["query", "scene"], td["scene"])
    assert torch.equal(out["query", "segment"], td["segment"])


def _float64_mppi(solver):
    return MPPISolver(solver.model, u_max=solver.u_scale, horizon=solver.horizon,
                      num_samples=4, noise_sigma=tuple(solver._sigma.tolist()),
                      dtype=torch.float64)


@pytest.mark.parametrize("env_group,solver_group,expert_group",
                         [("nav", "mppi", "mppi"), ("pendulum", "pendulum_mppi", "pendulum_mppi")])
def test_mppi_plan_cost_matches_solver(env_group, solver_group, expert_group):
    problem = make_problem(load_group("env", env_group), load_group("solver", solver_group),
                           load_group("expert", expert_group))
    assert problem.plan_cost_kind == "model"
    names = problem.scene_names("train")[:2]
    scenes = problem.load_scenes(names)
    env = problem.make_env(scenes, seed=0)
    env.append_transform(PlanQueryRecorder(problem, scenes))
    ro = env.rollout(4, break_when_any_done=False)
    solver = _float64_mppi(problem.make_solver())
    cost_fn = MPPIPlanCost(solver, lambda r: problem.decode_query(r, scenes))
    rng = np.random.default_rng(0)
    plans = torch.tensor(rng.uniform(-1.2, 1.2, (4, solver.horizon, solver.u_scale.size))
                         * solver.u_scale).requires_grad_(True)
    cost, quality = cost_fn(ro["query"], plans)
    rows = [{k: v[i].numpy() for k, v in ro["query"].items()} for i in range(4)]
    ref = np.array([solver.evaluate_plan(problem.decode_query(r, scenes), p)
                    for r, p in zip(rows, plans.detach().numpy())])
    np.testing.assert_allclose(cost.detach().numpy(), ref[:, 0], rtol=1e-6)
    np.testing.assert_allclose(quality.detach().numpy(), ref[:, 1], rtol=1e-6, atol=1e-12)
    cost.sum().backward()
    assert torch.isfinite(plans.grad).all() and plans.grad.abs().sum() > 0
    # the problem's own module is the same computation (navigation's model batches it)
    assert isinstance(problem.plan_cost(names), MPPIPlanCost)
    assert problem.plan_cost(names).is_batched  # navigation and the state-space problems batch it


def _nav_queries(problem, scenes, n, seed=0):
    """Encoded navigation queries on several maps, interleaved: half the states beside an
    obstacle (within ~2.5 m of its centre, some inside it), a quarter along the road, a
    quarter at the first spawn; random headings about the road's,
    speeds in [0, 10] m/s."""
    from torchrl_warmstart.problems.navigation.query import NavigationQuery

    rng = np.random.default_rng(seed)
    rows, queries = [], []
    for j in range(n):
        m = scenes[int(rng.integers(len(scenes)))]
        cl = m.centerline
        if j % 4 == 3:  # the first spawn (few obstacles within the horizon's reach)
            s0 = m.spawn_states(rng.uniform(0, 10))[0]
            q = NavigationQuery.from_map(m, s0, rng.uniform(-1, 1, 2) * [0.6, 5.0])
            queries.append(q)
            rows.append(problem.encode_query(q, scenes))
            continue
        if j % 2 == 0 and m.obstacles:
            xy = m.obstacles[int(rng.integers(len(m.obstacles)))].mean(0) + rng.normal(0, 2.5, 2)
        else:
            k = int(rng.integers(len(cl) - 1))
            xy = cl[k] + rng.random() * (cl[k + 1] - cl[k]) + rng.normal(0, 1.5, 2)
        k = int(np.argmin(((cl[:-1] - xy) ** 2).sum(-1)))
        d = cl[k + 1] - cl[k]
        state = np.r_[xy, np.arctan2(d[1], d[0]) + rng.normal(0, 0.3), rng.uniform(0, 10)]
        q = NavigationQuery.from_map(m, state, rng.uniform(-1, 1, 2) * [0.6, 5.0])
        queries.append(q)
        rows.append(problem.encode_query(q, scenes))
    return TensorDict({k: torch.stack([r[k] for r in rows]) for k in rows[0]}, [n]), queries


def test_navigation_batched_plan_cost_matches_per_row():
    problem = make_problem(load_group("env", "nav"), load_group("solver", "mppi"),
                           load_group("expert", "mppi"))
    names = problem.scene_names("train")
    scenes = problem.load_scenes(names)
    td, queries = _nav_queries(problem, scenes, 64)
    solver = _float64_mppi(problem.make_solver())
    local = [solver.model.describe(solver.prepare(q))["num_obstacles_local"] for q in queries]
    # obstacles near and far in one batch: many crops drop some of their map's obstacles
    # (beyond the horizon's reach: the full map must add exactly 0 for them) ...
    total = [q.map_tensors["obstacles"].shape[0] for q in queries]
    assert np.mean([n_loc < n for n_loc, n in zip(local, total)]) >= 0.25
    assert len(set(td["scene"].reshape(-1).tolist())) == len(names)
    rng = np.random.default_rng(1)
    plans = torch.tensor(rng.uniform(-1.2, 1.2, (64, solver.horizon, 2)) * solver.u_scale)
    decode = lambda r: problem.decode_query(r, scenes)  # noqa: E731
    out = {}
    for batched in (False, True):
        fn = MPPIPlanCost(solver, decode, batched=batched)
        assert fn.is_batched is batched
        x = plans.clone().requires_grad_(True)
        cost, quality = fn(td, x)
        cost.sum().backward()
        out[batched] = (cost.detach().numpy(), quality.detach().numpy(), x.grad.numpy())
    (c0, q0, g0), (c1, q1, g1) = out[False], out[True]
    # ... and plans in contact with one as well as clear of every margin
    assert (q0 > 100).any() and (q0 == 0).any()
    np.testing.assert_allclose(c1, c0, rtol=1e-6)
    np.testing.assert_allclose(q1, q0, rtol=1e-6, atol=1e-9)
    # clipped entries get no gradient on either path; the others agree to 1e-6
    clipped = (np.abs(plans.numpy()) >= solver.u_scale)
    assert clipped.any() and np.all(g1[clipped] == 0)
    assert np.abs(g0).max() > 0
    np.testing.assert_allclose(g1, g0, rtol=1e-6, atol=1e-6 * np.abs(g0).max())
    # and both are the solver's own evaluation of the clipped guess
    ref = np.array([solver.evaluate_plan(q, p)[0] for q, p in zip(queries[:8], plans.numpy())])
    np.testing.assert_allclose(c1[:8], ref, rtol=1e-6)
    assert problem.plan_cost(names).is_batched  # the problem's plan cost is this path


def test_navigation_assess_batch_rejects_bad_input():
    from torchrl_warmstart.mpc.solver import SolverDivergedError
    from torchrl_warmstart.problems.navigation.model import NavigationMPPIModel
    from torchrl_warmstart.problems.navigation.query import NavigationQuery

    problem = make_problem(load_group("env", "nav"), load_group("solver", "mppi"),
                           load_group("expert", "mppi"))
    scenes = problem.load_scenes(problem.scene_names("train")[:1])
    model = NavigationMPPIModel()
    q = NavigationQuery.from_map(scenes[0], scenes[0].spawn_states(5.0)[0])
    with pytest.raises(ValueError, match=r"\[B=2, H, 2\]"):
        model.assess_batch([q, q], torch.zeros(3, 25, 2))
    bad = NavigationQuery.from_map(scenes[0], [np.nan, 0.0, 0.0, 1.0])
    with pytest.raises(SolverDivergedError, match="query 1"):
        model.assess_batch([q, bad], torch.zeros(2, 25, 2))
