"""Issue 26 (item 5): the cheap MPPI solve gives the same numbers, bit for bit.

The compiled kernels (``problems/navigation/kernels.py``), the precomputed map fields,
the fused ``rollout_cost``/``rollout_assess`` and the solver's compiled update replace
chains of torch ops; here the plain torch implementation from before the change is kept
as the reference (``_ref_*``, written out in full), and every result is compared with
``torch.equal`` / ``np.array_equal``: rollouts, local maps, costs and cost terms (crop and
full map, float32 and float64), gradients, and whole solves on fixed seeds (plain MPPI,
the safe fallback, several iterations, the perturbation cost).
"""
from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
import torch

from torchrl_warmstart.problems.navigation import kernels
from torchrl_warmstart.problems.navigation.cost import (NavCostWeights, local_map,
                                                        navigation_cost, navigation_cost_terms,
                                                        prepare_map)
from torchrl_warmstart.problems.navigation.maps import generate_map, get_map
from torchrl_warmstart.problems.navigation.maps.geometry import (_edge_fields, _segment_clamps,
                                                                 edge_table, polygon_edges)
from torchrl_warmstart.problems.navigation.model import (COST_TERMS, NavigationMPPIModel,
                                                         fast_bicycle_rollout, navigation_mppi)
from torchrl_warmstart.problems.navigation.query import NavigationQuery
from torchrl_warmstart.problems.vehicle.dynamics import BicycleParams

P = BicycleParams(dt=0.1)  # the navigation env's step
DTYPES = (torch.float32, torch.float64)


# ----------------------------------------------------------------------------- reference
def _ref_rollout(state, controls, params=P):
    dt = params.dt
    steer, dv = controls[..., 0], controls[..., 1] * dt
    batch = controls.shape[:-2]
    x0, y0, yaw0, v0 = (state[..., i, None] for i in range(4))
    v = torch.cumsum(dv, -1).add_(v0)
    if bool((v.amin() < params.v_min) | (v.amax() > params.v_max)):
        vk, steps = v0.expand(*batch, 1), []
        for k in range(controls.shape[-2]):
            vk = torch.clamp(vk + dv[..., k:k + 1], params.v_min, params.v_max)
            steps.append(vk)
        v = torch.cat(steps, -1)
    v_prev = torch.cat([v0.expand(*batch, 1), v[..., :-1]], -1)
    yaw = torch.cumsum(v_prev * torch.tan(steer), -1).mul_(dt / params.wheelbase).add_(yaw0)
    yaw_prev = torch.cat([yaw0.expand(*batch, 1), yaw[..., :-1]], -1)
    step = v_prev * dt
    x = torch.cumsum(step * torch.cos(yaw_prev), -1).add_(x0)
    y = torch.cumsum(step * torch.sin(yaw_prev), -1).add_(y0)
    return torch.stack([x, y, yaw, v], -1)


def _ref_sdf_core(points, e):
    ax, ay, dx, dy, dxn, dyn, ady, dxs = e.unbind(-1)
    extra = e.dim() - 2
    px = points[..., 0].reshape(points.shape[:-1] + (1,) * (extra + 1))
    py = points[..., 1].reshape(points.shape[:-1] + (1,) * (extra + 1))
    wx, wy = px - ax, py - ay
    t = torch.addcmul(wx * dxn, wy, dyn).clamp_(0.0, 1.0)
    ex = torch.addcmul(wx, t, dx, value=-1.0)
    ey = torch.addcmul(wy, t, dy, value=-1.0)
    dist = torch.addcmul(ex * ex, ey, ey).amin(-1).sqrt()
    straddles = (wy < 0) ^ (wy < dy)
    right = torch.addcmul(wx * ady, wy, dxs, value=-1.0) < 0
    inside = (straddles & right).sum(-1, dtype=torch.int32) & 1
    return torch.where(inside.bool(), -dist, dist)


def _ref_road_distance(points, centerline, extend_ends):
    cl = centerline.to(points.dtype)
    a = cl[:-1]
    d = cl[1:] - a
    ax, ay, dx, dy = a[:, 0], a[:, 1], d[:, 0], d[:, 1]
    inv_len2 = 1.0 / (dx * dx + dy * dy).clamp_min(1e-12)
    wx, wy = points[..., 0, None] - ax, points[..., 1, None] - ay
    lo, hi = _segment_clamps(a.shape[0], extend_ends, cl)
    t = torch.addcmul(wx * (dx * inv_len2), wy, dy * inv_len2)
    t = t.clamp_(lo, hi) if isinstance(lo, float) else torch.clamp(t, lo, hi)
    ex = torch.addcmul(wx, t, dx, value=-1.0)
    ey = torch.addcmul(wy, t, dy, value=-1.0)
    return torch.addcmul(ex * ex, ey, ey).amin(-1).sqrt()


def _hinge2(x, scale):
    h = x.clamp_min(0.0) * (1.0 / scale)
    return h * h


def _ref_terms(states, u, m, w=NavCostWeights(), v_ref=8.0):
    xy, v, r = states[..., :2], states[..., 3], w.vehicle_radius
    t = {"throttle": u[..., 1] * u[..., 1], "steer": u[..., 0] * u[..., 0]}
    dv = v - v_ref
    t["speed"] = dv * dv
    if m["obstacles"].shape[0] > 0:
        table = m.get("edge_table")
        if table is None:
            a, d = polygon_edges(m["obstacles"].to(xy.dtype))
            dist = _ref_sdf_core(xy, _edge_fields(a, d)).amin(-1)
        else:
            dist = _ref_sdf_core(xy, table.to(xy.dtype))
        t["obstacle"] = _hinge2(r + w.obstacle_margin - dist, w.obstacle_margin) + \
            w.collision * (dist < r).to(xy.dtype)
    else:
        t["obstacle"] = torch.zeros_like(v)
    a = _ref_road_distance(xy, m["centerline"], m.get("extend_ends", (True, True)))
    hw = m["half_width"]
    t["border"] = _hinge2(a - (hw - r - w.border_margin), w.border_margin) + \
        w.collision * (a > hw - r).to(xy.dtype)
    g = states.shape[-2] - min(w.goal_steps, states.shape[-2])
    goal = torch.zeros_like(t["speed"])
    goal[..., g:] = ((xy[..., g:, :] - m["goal_center"]).norm(dim=-1)
                     - m["goal_radius"]).clamp_min(0.0)
    t["goal"] = goal
    return t


def _ref_cost(states, u, m, w=NavCostWeights(), v_ref=8.0):
    t = _ref_terms(states, u, m, w, v_ref)
    running = (w.throttle * t["throttle"] + w.steer * t["steer"] + w.speed * t["speed"]
               + w.obstacle * t["obstacle"] + w.border * t["border"]).sum(-1)
    g = min(w.goal_steps, states.shape[-2])
    if g > 0 and w.goal != 0:
        xy = states[..., -g:, :2]
        running = running + w.goal * ((xy - m["goal_center"]).norm(dim=-1)
                                      - m["goal_radius"]).clamp_min(0.0).sum(-1)
    return running


def _ref_assess(states, u, m, w=NavCostWeights(), v_ref=8.0):
    t = _ref_terms(states, u, m, w, v_ref)
    sums = torch.stack([t[k] for k in COST_TERMS]).sum(-1)
    wt = torch.tensor([float(getattr(w, k)) for k in COST_TERMS], dtype=sums.dtype)
    weighted = sums * wt.view((6,) + (1,) * (sums.dim() - 1))
    return weighted.sum(0), sums[3] + sums[4], weighted


def _ref_local_map(m, state, reach, w=NavCostWeights()):
    obs = m["obstacles"]
    center = obs.mean(-2)
    rad = (obs - center[:, None]).norm(dim=-1).amax(-1) if obs.shape[0] else center[:, 0]
    sep = (center[:, None] - center[None]).norm(dim=-1) - (rad[:, None] + rad[None])
    sep.fill_diagonal_(math.inf)
    dd = torch.roll(obs, -1, dims=-2) - obs
    owner = torch.arange(obs.shape[0])[:, None].expand(obs.shape[:2])[(dd * dd).sum(-1) > 1e-12]
    p = state[..., :2].to(m["centerline"].dtype).reshape(2)
    out = dict(m)
    if obs.shape[0] > 0:
        keep = (center - p).norm(dim=-1) - rad <= reach + w.vehicle_radius + w.obstacle_margin + 1e-3
        out["obstacles"], out["obstacle_nverts"] = obs[keep], m["obstacle_nverts"][keep]
        if bool((sep > 0).all()):
            out["edge_table"] = edge_table(obs)[keep[owner]]
    cl = m["centerline"]
    a = cl[:-1]
    d = cl[1:] - a
    t = (((p - a) * d).sum(-1) / (d * d).sum(-1).clamp_min(1e-12)).clamp(0.0, 1.0)
    dist = (a + t[:, None] * d - p).norm(dim=-1)
    near = torch.nonzero(dist <= dist.min() + 2 * reach + 1e-3).flatten()
    if near.numel() == 0:
        near = torch.tensor([0, cl.shape[0] - 2])
    i0, i1 = int(near.min()), int(near.max())
    out["centerline"] = cl[i0: i1 + 2]
    out["extend_ends"] = (i0 == 0, i1 == cl.shape[0] - 2)
    return out


def _map_in(q, dtype):
    """The query's map in ``dtype``, as the solver's model moves it."""
    return {k: v.to(dtype) if torch.is_tensor(v) and v.is_floating_point() else v
            for k, v in q.map_tensors.items()}


class _RefSolve:
    """The MPPI solve before the change: fresh torch ops each call, the reference model."""

    def __init__(self, solver, seed):
        self.s, self.previous = solver, None
        self.g = torch.Generator().manual_seed(seed)

    def context(self, q):
        dtype = self.s.dtype
        state = torch.as_tensor(q.state, dtype=dtype)
        reach = max(float(q.state[3]), P.v_max) * P.dt * self.s.horizon
        return state, _ref_local_map(_map_in(q, dtype), state, reach)

    def solve(self, q, guess):
        s, dtype = self.s, self.s.dtype
        state, local = self.context(q)
        nominal = torch.as_tensor(np.clip(guess, -s.u_scale, s.u_scale), dtype=dtype)
        u = torch.as_tensor(s.u_scale, dtype=dtype)
        extra = None
        if s.fallback == "previous" and self.previous is not None:
            extra = torch.cat([self.previous[1:], self.previous[-1:]])[None]
        k = s.num_samples
        for i in range(s.iterations):
            z = torch.randn(k, s.horizon, 2, generator=self.g, dtype=dtype) * s._sigma
            samples = torch.clamp(nominal + z, -u, u)
            eps = samples - nominal
            batch = samples if extra is None or i else torch.cat([samples, extra])
            costs = _ref_cost(_ref_rollout(state, batch), batch, local)
            if s.perturbation_cost:
                costs[:k].add_(s.temperature * (nominal * eps * s._sigma_inv2).sum((-2, -1)))
            costs = torch.nan_to_num(costs, nan=float("inf"), posinf=float("inf"))
            fb = costs[k:] if i == 0 else None
            w = torch.exp((costs[:k].min() - costs[:k]) / s.temperature)
            w = w / w.sum()
            nominal = nominal + (w @ eps.reshape(k, -1)).view_as(nominal)
        nominal = torch.clamp(nominal, -u, u)
        cost, quality, _ = _ref_assess(_ref_rollout(state, nominal), nominal, local)
        if extra is not None and float(fb[0]) < float(cost):
            nominal = extra[0]
            cost, quality, _ = _ref_assess(_ref_rollout(state, nominal), nominal, local)
        if s.fallback is not None:
            self.previous = nominal
        return (np.clip(nominal.numpy().astype(np.float64), -s.u_scale, s.u_scale), float(cost),
                float(quality))


# ----------------------------------------------------------------------------- cases
MAPS = {"curved_2": get_map("curved_2"), "straight_0": get_map("straight_0"),
        "curved_104": get_map("test/curved_104"), "generated_curved_7": generate_map(7, "curved"),
        "no_obstacles": generate_map(3, n_obstacles=0)}


def _states(nav_map, n=6, seed=0):
    rng = np.random.default_rng(seed)
    spawn = nav_map.spawn_states(0.0)[0]
    out = [np.r_[spawn[:3], v] for v in (0.0, 8.0, 9.9, 12.0)]
    cl = np.asarray(nav_map.centerline)
    for _ in range(n - len(out)):
        p = cl[rng.integers(0, len(cl) - 1)] + rng.normal(0.0, 2.0, 2)
        out.append(np.r_[p, rng.uniform(-np.pi, np.pi), rng.uniform(0.0, 10.0)])
    return out


def _controls(k, dtype, seed):
    g = torch.Generator().manual_seed(seed)
    u = torch.randn(k, 25, 2, generator=g, dtype=dtype) * torch.tensor([0.4, 3.0], dtype=dtype)
    lim = torch.tensor([0.6, 5.0], dtype=dtype)
    return torch.maximum(torch.minimum(u, lim), -lim)


def test_this_torch_computes_addcmul_as_one_fused_multiply_add():
    """Where it does not, the distance kernels stand aside (and the rest still matches)."""
    assert isinstance(kernels.fma_is_addcmul(), bool)


@pytest.mark.parametrize("dtype", DTYPES)
def test_rollout_is_bit_identical(dtype):
    for seed, v in enumerate((0.0, 4.0, 8.0, 9.9, 12.0)):
        s0 = torch.tensor([1.0, 2.0, 0.3, v], dtype=dtype)
        for k in (1, 7, 200):
            u = _controls(k, dtype, seed)
            assert torch.equal(fast_bicycle_rollout(s0, u, P), _ref_rollout(s0, u))
            assert torch.equal(fast_bicycle_rollout(s0, u[0], P), _ref_rollout(s0, u[0]))
    states = torch.tensor([[0.0, 0.0, 0.1, 0.0], [1.0, 1.0, -2.0, 9.5], [2.0, 0.0, 3.0, 5.0]],
                          dtype=dtype)
    u = _controls(3, dtype, 9) * 2
    assert torch.equal(fast_bicycle_rollout(states, u, P), _ref_rollout(states, u))


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("name", sorted(MAPS))
def test_local_map_costs_and_terms_are_bit_identical(name, dtype):
    nav_map = MAPS[name]
    model = NavigationMPPIModel(params=P)
    for i, s in enumerate(_states(nav_map)):
        q = NavigationQuery.from_map(nav_map, s)
        raw = _map_in(q, dtype)
        prepared = prepare_map(raw)
        ctx = model.prepare(q, 25, torch.device("cpu"), dtype)
        reach = max(float(s[3]), P.v_max) * P.dt * 25
        ref = _ref_local_map(raw, ctx.state, reach)
        for key, val in ref.items():
            got = ctx.local[key]
            assert (torch.equal(got, val) if torch.is_tensor(val) else got == val), key
        assert torch.equal(local_map(prepared, ctx.state, reach)["centerline"], ref["centerline"])
        u = _controls(17, dtype, i)
        x = _ref_rollout(ctx.state, u)
        for m in (ctx.local, raw, prepared):
            assert torch.equal(navigation_cost(x, u, m), _ref_cost(x, u, m))
            terms, want = navigation_cost_terms(x, u, m), _ref_terms(x, u, m)
            assert list(terms) == list(want)
            assert all(torch.equal(terms[k], want[k]) for k in want)
        cost, quality, terms = model.assess(ctx, x[0], u[0])
        r_cost, r_quality, r_weighted = _ref_assess(x[0], u[0], ctx.local)
        assert torch.equal(cost, r_cost) and torch.equal(quality, r_quality)
        assert torch.equal(torch.stack(list(terms.values())), r_weighted)
        # the fused evaluations of the solver: the same numbers as the two calls
        assert torch.equal(model.rollout_cost(ctx, u), _ref_cost(x, u, ctx.local))
        r_cost, r_quality, r_weighted = _ref_assess(_ref_rollout(ctx.state, u[0]), u[0], ctx.local)
        f_cost, f_quality, f_terms = model.rollout_assess(ctx, u[0])
        assert torch.equal(f_cost, r_cost) and torch.equal(f_quality, r_quality)
        assert torch.equal(torch.stack(list(f_terms.values())), r_weighted)


def test_gradients_are_those_of_the_torch_chain():
    """``assess_batch`` (autograd) keeps the torch ops: the reference's values and gradient."""
    model = NavigationMPPIModel(params=P)
    for name in ("curved_2", "straight_0"):
        nav_map = MAPS[name]
        qs = [NavigationQuery.from_map(nav_map, s) for s in _states(nav_map)]
        u = (_controls(len(qs), torch.float64, 3) * 0.5).requires_grad_(True)
        cost, _ = model.assess_batch(qs, u)
        cost.sum().backward()
        full = model.full_map(qs[0].map_tensors, torch.device("cpu"), torch.float64)
        ref_u = u.detach().clone().requires_grad_(True)
        s0 = torch.as_tensor(np.stack([q.state for q in qs]))  # one map: one batched group
        ref = _ref_assess(_ref_rollout(s0, ref_u), ref_u, full)[0]
        ref.sum().backward()
        assert torch.equal(cost.detach(), ref.detach()) and torch.equal(u.grad, ref_u.grad)


@pytest.mark.parametrize("cfg", [dict(num_samples=1), dict(num_samples=200),
                                 dict(num_samples=64, iterations=3),
                                 dict(num_samples=64, fallback="previous"),
                                 dict(num_samples=32, perturbation_cost=True, temperature=0.3),
                                 dict(num_samples=50, dtype=torch.float64)],
                         ids=["K1", "K200", "iterations3", "fallback", "perturbation", "float64"])
@pytest.mark.parametrize("name", ["curved_2", "generated_curved_7"])
def test_solves_on_fixed_seeds_are_bit_identical(name, cfg):
    """The same noise draws in the same order and the same float ops: the same plans."""
    _check_solves(MAPS[name], navigation_mppi(seed=5, params=P, **cfg))


@pytest.mark.parametrize("cfg", [dict(num_samples=64), dict(num_samples=64, fallback="previous")])
def test_the_torch_path_of_other_devices_gives_the_same_plans(monkeypatch, cfg):
    """Without the kernels (as on CUDA, or under autograd) every op is torch's: the same
    plans as well (here on CPU, the kernels switched off)."""
    monkeypatch.setattr(kernels, "cpu_exact", lambda *tensors: False)
    solver = navigation_mppi(seed=5, params=P, **cfg)
    solver._compiled = False
    _check_solves(MAPS["curved_2"], solver)
    assert solver.model._fused(solver.prepare(NavigationQuery.from_map(
        MAPS["curved_2"], _states(MAPS["curved_2"])[0])), torch.zeros(4, 25, 2)) is None


def test_a_pickled_solver_and_query_solve_as_the_originals():
    """A fine-tuning resume point pickles the env's solver with its buffers, workspaces and
    the map's crop arrays: the copy's numpy views are views of its own buffers again, and
    the same plans follow."""
    nav_map = MAPS["curved_2"]
    solver = navigation_mppi(seed=5, params=P, num_samples=64, fallback="previous")
    states = _states(nav_map, n=6, seed=2)
    guess = np.zeros((25, 2))
    for s in states[:2]:  # the buffers, workspaces and crop arrays exist and hold values
        guess = solver.solve(NavigationQuery.from_map(nav_map, s), guess).solution
    for s in states[2:]:
        q = NavigationQuery.from_map(nav_map, s)
        copy, q_copy = pickle.loads(pickle.dumps((solver, q)))
        a, b = solver.solve(q, guess), copy.solve(q_copy, guess)
        assert np.array_equal(a.solution, b.solution) and a.cost == b.cost
        guess = a.solution


def _check_solves(nav_map, solver):
    ref = _RefSolve(solver, seed=5)
    rng = np.random.default_rng(1)
    guess = np.zeros((25, 2))
    for s in _states(nav_map, n=6, seed=2):
        q = NavigationQuery.from_map(nav_map, s)
        res = solver.solve(q, guess)
        sol, cost, quality = ref.solve(q, guess)
        assert np.array_equal(res.solution, sol)
        assert res.cost == cost and res.quality == quality
        assert res.n_evals == solver.num_samples * solver.iterations + (
            "fallback_cost" in res.info)
        guess = np.clip(np.concatenate([res.solution[1:], res.solution[-1:]])
                        + rng.normal(0.0, [0.05, 0.3], (25, 2)), -solver.u_scale, solver.u_scale)


@pytest.mark.parametrize("fallback", [None, "previous"])
def test_a_pickled_solver_continues_as_the_original(fallback):
    """A resumed fine-tuning run unpickles the env and its solver mid-episode. Pickling
    turns a view (torch's or numpy's) into a copy, so the buffers the compiled steps write
    and the ones the torch ops read must be views again afterwards. Otherwise the unpickled
    solver silently solves from stale samples."""
    import pickle

    from torchrl_warmstart.mpc.mppi import MPPISolver

    m = generate_map(0)
    solver = MPPISolver(NavigationMPPIModel(), u_max=(0.6, 5.0), noise_sigma=(0.3, 1.5),
                        num_samples=64, seed=0, fallback=fallback)
    s0 = m.spawn_states(v0=5.0)[0]
    queries = [NavigationQuery.from_map(m, s0 + np.array([0.1 * i, 0.02 * i, 0.0, 0.0]))
               for i in range(7)]
    guess = np.zeros((25, 2))
    for q in queries[:3]:
        guess = solver.solve(q, guess).solution
    copy = pickle.loads(pickle.dumps(solver))
    g1 = g2 = guess
    for q in queries[3:]:
        r1, r2 = solver.solve(q, g1), copy.solve(q, g2)
        np.testing.assert_array_equal(r1.solution, r2.solution)
        assert r1.cost == r2.cost and r1.n_evals == r2.n_evals
        g1, g2 = r1.solution, r2.solution
