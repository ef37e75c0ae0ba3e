"""Issue 26: the lean MPPI solve (parity with the reference solve), the safe fallback, the ladder."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from torchrl_warmstart.mpc.mppi import MPPISolver
from torchrl_warmstart.mppi_frontier import (format_ladder, ladder_table, navigation_ladder,
                                             smallest_matching_k)
from torchrl_warmstart.problems.navigation.maps import get_map
from torchrl_warmstart.problems.navigation.model import (COST_TERMS, NavigationMPPIModel,
                                                         fast_bicycle_rollout,
                                                         navigation_mppi)
from torchrl_warmstart.problems.navigation.cost import navigation_cost_terms
from torchrl_warmstart.problems.navigation.query import NavigationQuery
from torchrl_warmstart.problems.vehicle.dynamics import BicycleParams


# ----------------------------------------------------------------------------- references
def _loop_clamp(v0, dv, lo, hi):
    vk = v0.expand(*dv.shape[:-1], 1)
    out = []
    for k in range(dv.shape[-1]):
        vk = torch.clamp(vk + dv[..., k:k + 1], lo, hi)
        out.append(vk)
    return torch.cat(out, -1)


def _reference_rollout(state, controls, params=BicycleParams()):
    """The rollout before issue 26 (the speed clamp stepped in a Python loop when it binds)."""
    dt = params.dt
    steer, dv = controls[..., 0], controls[..., 1] * dt
    batch = controls.shape[:-2]
    x0, y0, yaw0, v0 = (state[..., i, None] for i in range(4))
    v = torch.cumsum(dv, -1).add_(v0)
    if bool((v.amin() < params.v_min) | (v.amax() > params.v_max)):
        v = _loop_clamp(v0, dv, params.v_min, params.v_max)
    v_prev = torch.cat([v0.expand(*batch, 1), v[..., :-1]], -1)
    yaw = torch.cumsum(v_prev * torch.tan(steer), -1).mul_(dt / params.wheelbase).add_(yaw0)
    yaw_prev = torch.cat([yaw0.expand(*batch, 1), yaw[..., :-1]], -1)
    step = v_prev * dt
    x = torch.cumsum(step * torch.cos(yaw_prev), -1).add_(x0)
    y = torch.cumsum(step * torch.sin(yaw_prev), -1).add_(y0)
    return torch.stack([x, y, yaw, v], -1)


class _ReferenceModel(NavigationMPPIModel):
    """The navigation model before issue 26: loop rollout, one reduction per cost term."""

    def rollout(self, context, controls):
        return _reference_rollout(context.state, controls, self.params)

    def assess(self, context, states, controls):
        t = navigation_cost_terms(states, controls, context.local, self.weights, self.v_ref)
        sums = {k: t[k].sum(-1) for k in COST_TERMS}
        terms = {k: getattr(self.weights, k) * v for k, v in sums.items()}
        return torch.stack(list(terms.values())).sum(0), sums["obstacle"] + sums["border"], terms


def _reference_solve(solver: MPPISolver, query, guess):
    """The solve before issue 26 (fresh tensors each call, minimum/maximum clipping)."""
    model = solver.model
    ctx = solver.prepare(query)
    nominal = torch.as_tensor(solver.sanitizer(guess), dtype=solver.dtype)
    u = torch.as_tensor(solver.u_scale, dtype=solver.dtype)
    for _ in range(solver.iterations):
        z = torch.randn(solver.num_samples, solver.horizon, 2, generator=solver.generator,
                        dtype=solver.dtype) * solver._sigma
        samples = torch.maximum(torch.minimum(nominal + z, u), -u)
        eps = samples - nominal
        costs = model.cost(ctx, model.rollout(ctx, samples), samples)
        costs = torch.nan_to_num(costs, nan=float("inf"), posinf=float("inf"))
        w = torch.exp((costs.min() - costs) / solver.temperature)
        w = w / w.sum()
        nominal = nominal + (w @ eps.reshape(eps.shape[0], -1)).view_as(nominal)
    nominal = torch.maximum(torch.minimum(nominal, u), -u)
    cost, quality, _ = model.assess(ctx, model.rollout(ctx, nominal), nominal)
    return nominal.numpy().astype(np.float64), float(cost), float(quality)


def test_rollout_matches_the_loop_reference_from_rest():
    u = torch.randn(200, 25, 2, generator=torch.Generator().manual_seed(0)) * torch.tensor([0.3, 1.5])
    for v in (0.0, 4.0, 9.8):
        s0 = torch.tensor([1.0, 2.0, 0.3, v])
        assert torch.allclose(fast_bicycle_rollout(s0, u), _reference_rollout(s0, u), atol=1e-4)
    s8 = torch.tensor([1.0, 2.0, 0.3, 8.0])
    small = u * 0.1  # no speed leaves [v_min, v_max]: the very same ops, bit-identical
    assert torch.equal(fast_bicycle_rollout(s8, small), _reference_rollout(s8, small))


# ----------------------------------------------------------------------------- solve parity
def _nav_query(v0: float, name: str = "curved_2", spawn: int = 0) -> NavigationQuery:
    m = get_map(name)
    return NavigationQuery.from_map(m, m.spawn_states(v0=v0)[spawn])


def test_assess_is_bit_identical_to_the_per_term_reference():
    q = _nav_query(6.0)
    new, ref = NavigationMPPIModel(), _ReferenceModel()
    for dtype in (torch.float32, torch.float64):
        ctx = new.prepare(q, 25, torch.device("cpu"), dtype)
        u = (torch.randn(40, 25, 2, dtype=dtype) * torch.tensor([0.4, 2.0], dtype=dtype)).clamp(-0.6, 0.6)
        x = new.rollout(ctx, u)
        a, b = new.assess(ctx, x, u), ref.assess(ctx, x, u)
        assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
        assert all(torch.equal(a[2][k], b[2][k]) for k in COST_TERMS)


@pytest.mark.parametrize("v0,exact", [(8.0, True), (0.0, True)])
def test_solve_matches_the_reference_solve_on_fixed_seeds(v0, exact):
    """An unchanged start gives the same plan as before, bit for bit, where the speed clamp
    binds (from rest) and where it does not."""
    q = _nav_query(v0)
    rng = np.random.default_rng(1)
    new = navigation_mppi(num_samples=200, seed=3)
    ref = MPPISolver(_ReferenceModel(), u_max=(0.6, 5.0), noise_sigma=(0.3, 1.5),
                     num_samples=200, seed=3)
    for _ in range(4):
        guess = np.clip(rng.normal(0.0, [0.1, 0.3], (25, 2)), -0.6, 0.6)
        res = new.solve(q, guess)
        sol, cost, quality = _reference_solve(ref, q, guess)
        if exact:
            assert np.array_equal(res.solution, np.clip(sol, -new.u_scale, new.u_scale))
            assert res.cost == pytest.approx(cost, rel=0, abs=0)
        else:
            assert np.abs(res.solution - sol).max() < 1e-4
            assert res.cost == pytest.approx(cost, rel=1e-4)
        assert res.quality == pytest.approx(quality, rel=1e-4, abs=1e-4)
        assert res.n_evals == 200


def test_the_fallback_row_does_not_change_the_samples_costs():
    """Scoring the previous plan in the same batch leaves the update from the guess as it was."""
    q = _nav_query(8.0)
    plain, safe = navigation_mppi(num_samples=64, seed=0), navigation_mppi(
        num_samples=64, seed=0, fallback="previous")
    guess = np.zeros((25, 2))
    a0, b0 = plain.solve(q, guess), safe.solve(q, guess)  # no previous yet: identical
    assert np.array_equal(a0.solution, b0.solution) and b0.n_evals == 64
    a1, b1 = plain.solve(q, guess), safe.solve(q, guess)
    assert b1.n_evals == 65 and "fallback_cost" in b1.info
    if b1.info["start"] == "guess":
        assert np.array_equal(a1.solution, b1.solution)


# ----------------------------------------------------------------------------- safe fallback
def _wall_solver(**kw):
    # x' = u from 0; cost: 100 per step beyond the wall at x = 1, plus a pull towards x = 0.8
    return MPPISolver(rollout=lambda x0, u: x0 + 0.1 * torch.cumsum(u, -2),
                      running_cost=lambda x, u: 100.0 * (x[..., 0] > 1.0) + (x[..., 0] - 0.8) ** 2,
                      quality=lambda x, u: (x[..., 0] > 1.0).sum(-1).to(x.dtype),
                      horizon=10, u_max=[5.0], noise_sigma=[0.01], num_samples=16, seed=0, **kw)


def test_fallback_returns_previous_when_the_guess_plan_hits():
    solver = _wall_solver(fallback="previous")
    safe = np.zeros((10, 1))
    first = solver.solve(np.zeros(1), safe)
    assert first.info["start"] == "guess" and first.n_evals == 16  # nothing to fall back on
    hits = np.full((10, 1), 3.0)  # crosses the wall after 4 steps
    res = solver.solve(np.zeros(1), hits)
    assert res.info["start"] == "previous" and res.n_evals == 17
    shifted = np.concatenate([first.solution[1:], first.solution[-1:]])
    assert np.allclose(res.solution, shifted) and res.quality == 0.0
    assert solver.start_counts == {"guess": 1, "previous": 1}
    plain = _wall_solver()  # without the fallback the hitting plan is what comes back
    plain.solve(np.zeros(1), safe)
    assert plain.solve(np.zeros(1), hits).quality > 0


def test_fallback_keeps_a_cheaper_guess_and_the_guard_keeps_a_clean_one():
    solver = _wall_solver(fallback="previous")
    solver.solve(np.zeros(1), np.zeros((10, 1)))
    good = np.full((10, 1), 0.8)  # reaches 0.8 without touching the wall: cheaper
    assert solver.solve(np.zeros(1), good).info["start"] == "guess"
    guarded = _wall_solver(fallback="previous", fallback_guard=0.0)
    guarded.solve(np.zeros(1), np.full((10, 1), 0.8))
    worse = np.full((10, 1), -0.5)  # clean (quality 0) but costlier than the previous plan
    assert guarded.solve(np.zeros(1), worse).info["start"] == "guess"
    unguarded = _wall_solver(fallback="previous")
    unguarded.solve(np.zeros(1), np.full((10, 1), 0.8))
    assert unguarded.solve(np.zeros(1), worse).info["start"] == "previous"


def test_reset_forgets_the_previous_plan():
    solver = _wall_solver(fallback="previous")
    solver.solve(np.zeros(1), np.zeros((10, 1)))
    solver.reset()
    res = solver.solve(np.zeros(1), np.full((10, 1), 3.0))
    assert res.info["start"] == "guess" and res.n_evals == 16 and res.quality > 0


def test_navigation_fallback_rejects_a_plan_into_the_border():
    q = _nav_query(5.0, "straight_0")
    solver = navigation_mppi(num_samples=32, seed=0, noise_sigma=(0.01, 0.05), fallback="previous")
    straight = solver.solve(q, np.zeros((25, 2)))
    assert straight.quality == 0.0
    hard_left = np.tile([0.6, 5.0], (25, 1))
    res = solver.solve(q, hard_left)
    assert res.info["start"] == "previous" and res.quality == 0.0
    with pytest.raises(ValueError, match="fallback"):
        navigation_mppi(fallback="zeros")


# ----------------------------------------------------------------------------- the ladder
def _row(method, k, goals, free, steps, ms, n=12):
    return {"method": method, "K": k, "episodes": n, "goals": goals, "hit_free": free,
            "hit_steps": n - free, "hit_steps_per_episode": (n - free) / n, "steps_mean": steps,
            "steer_std": 0.2, "ms_per_step": ms, "fallback_share": 0.0}


def test_smallest_matching_k_headline_logic():
    table = [_row("previous", 200, 12, 12, 90.0, 10.0)]
    table += [_row("learned", 10, 12, 12, 95.0, 2.0),   # more steps: no
              _row("learned", 25, 11, 12, 85.0, 3.0),   # a goal fewer: no
              _row("learned", 50, 12, 11, 85.0, 4.0),   # a hit-free episode fewer: no
              _row("learned", 100, 12, 12, 90.0, 5.0),  # equal: yes
              _row("learned", 200, 12, 12, 80.0, 9.0)]
    h = smallest_matching_k(table, "previous", "learned", 200)
    assert (h["K"], h["sample_ratio"], h["time_ratio"]) == (100, 2.0, 2.0)
    assert smallest_matching_k(table[:4], "previous", "learned", 200)["K"] is None
    assert smallest_matching_k(table, "previous", "learned", 50)["baseline_row"] is None
    assert "at K=100 matches previous" in format_ladder(table, h)
    assert "at no K" in format_ladder(table[:4], smallest_matching_k(table[:4]))


def test_ladder_table_has_one_row_per_method_and_k_and_is_deterministic():
    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.config.warmstarts import make_warmstart
    from torchrl_warmstart.problems import make_problem

    torch.set_num_threads(1)
    problem = make_problem(load_group("env", "nav"), load_group("solver", "mppi"))
    policies = {m: make_warmstart(m, 25) for m in ("zeros", "previous")}
    runs = [navigation_ladder(problem, ["straight_0"], policies, ks=(4, 8), seeds=(0,),
                              max_steps=6, device="cpu", fallback="previous") for _ in range(2)]
    (episodes, table), (episodes2, table2) = runs
    assert [(r["method"], r["K"]) for r in table] == [("zeros", 4), ("zeros", 8),
                                                      ("previous", 4), ("previous", 8)]
    assert all(r["episodes"] == 2 for r in table) and len(episodes) == 8  # 2 spawns
    keys = ("goals", "hit_free", "hit_steps", "steps_mean", "steer_std", "evals_mean",
            "fallback_share")
    assert [[r[k] for k in keys] for r in table] == [[r[k] for k in keys] for r in table2]
    assert all(r["evals_mean"] > r["K"] for r in table)  # the fallback row is counted
    ladder = ladder_table(episodes, order=["previous", "zeros"])
    assert ladder[0]["method"] == "previous"


def test_split_samples_leave_a_hitting_guess_without_weight():
    solver = _wall_solver(fallback="split")
    first = solver.solve(np.zeros(1), np.zeros((10, 1)))
    assert "guess_weight" not in first.info  # no previous plan yet: the plain solve
    res = solver.solve(np.zeros(1), np.full((10, 1), 3.0))  # its whole cloud hits the wall
    assert res.info["start"] == "previous" and res.info["guess_weight"] < 1e-6
    assert res.quality == 0.0 and res.n_evals == 16 == solver.max_evals
    assert res.info["guess_cost"] > res.info["fallback_cost"]
    good = solver.solve(np.zeros(1), np.full((10, 1), 0.8))
    assert good.info["start"] == "guess" and good.info["guess_weight"] > 0.5


def test_split_with_the_previous_start_is_the_plain_solve():
    q = _nav_query(8.0)
    plain = navigation_mppi(num_samples=64, seed=0)
    split = navigation_mppi(num_samples=64, seed=0, fallback="split")
    guess = np.zeros((25, 2))
    for _ in range(3):
        a, b = plain.solve(q, guess), split.solve(q, guess)
        assert np.array_equal(a.solution, b.solution) and a.cost == b.cost
        guess = np.concatenate([a.solution[1:], a.solution[-1:]])  # what 'previous' passes
    with pytest.raises(ValueError, match="split"):
        navigation_mppi(fallback="split", perturbation_cost=True)
