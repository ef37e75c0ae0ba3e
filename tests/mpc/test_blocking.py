from __future__ import annotations

import numpy as np
import pytest

from torchrl_warmstart.mpc import CobylaSolver, MoveBlocking, NoStop
from torchrl_warmstart.mpc.blocking import interpolation_basis
from torchrl_warmstart.mpc.cobyla import _run_scipy_fortran, _Stop
from torchrl_warmstart.mpc.stop import QualityBelow
from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective
from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery


@pytest.mark.parametrize("knots", [1, 2, 3, 5, 8, 25])
def test_basis_interpolates_linearly_between_knots(knots):
    b = interpolation_basis(25, knots)
    assert np.allclose(b.sum(1), 1.0) and (b >= 0).all()
    assert np.allclose(b[0, 0], 1.0) and np.allclose(b[-1, -1], 1.0)
    if knots > 2:  # second differences vanish except next to an inner knot (two steps each)
        plan = b @ np.arange(knots, dtype=float) ** 2
        assert (np.abs(np.diff(plan, 2)) > 1e-9).sum() <= 2 * (knots - 2)


@pytest.mark.parametrize("knots", [1, 3, 5, 8])
def test_a_plan_in_the_knot_space_round_trips_exactly(knots):
    mb = MoveBlocking(25, knots, 2)
    y = np.random.default_rng(knots).uniform(-1, 1, mb.n_vars)
    plan = mb.expand(y)
    assert plan.shape == (25, 2)
    np.testing.assert_allclose(mb.project(plan), y, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mb.expand(mb.project(plan)), plan, rtol=0, atol=1e-12)


def test_blocked_kernel_is_the_cost_of_the_expanded_plan(gen_track):
    solver = CobylaSolver(PathTrackingObjective(), stop=QualityBelow(0.1))
    q = PathTrackingQuery(gen_track, np.r_[gen_track.pose_at(3.0), 7.0], np.zeros(2))
    kernel, args = solver.objective.bind(q)
    mb = MoveBlocking(25, 4, 2)
    bk, bargs = mb.bind(kernel, args)
    y = np.random.default_rng(0).uniform(-1, 1, mb.n_vars)
    assert bk(y, *bargs) == kernel(np.ascontiguousarray(mb.expand(y).ravel()), *args)


def test_blocked_solution_lies_in_the_knot_space_and_its_cost_is_reported(gen_track):
    solver = CobylaSolver(PathTrackingObjective(), max_evals=60, stop=NoStop(), blocking=5)
    q = PathTrackingQuery(gen_track, np.r_[gen_track.pose_at(3.0), 7.0], np.zeros(2))
    res = solver.solve(q, np.zeros((25, 2)))
    z = res.solution / solver.u_scale
    inner = np.abs(z).max(1) < 1 - 1e-9  # away from the clip, the plan is piecewise linear
    np.testing.assert_allclose(solver.blocking.expand(solver.blocking.project(z))[inner], z[inner],
                               atol=1e-9)
    assert solver.evaluate_plan(q, res.solution)[0] == pytest.approx(res.cost, rel=1e-9)
    assert res.n_evals == 60


def test_blocking_none_is_the_paper_formulation_unchanged(gen_track):
    """Same evaluations and plan as scipy's COBYLA run directly on the 50-variable kernel."""
    q = PathTrackingQuery(gen_track, np.r_[gen_track.pose_at(3.0) + [0, 0.3, 0], 7.0],
                          np.zeros(2))
    res = CobylaSolver(PathTrackingObjective(),
                       max_evals=80, stop=NoStop()).solve(q, np.zeros((25, 2)))
    kernel, args = CobylaSolver(PathTrackingObjective(), stop=QualityBelow(0.1)).objective.bind(q)
    seen = []

    def fun(z):
        seen.append((kernel(z, *args)[0], z.copy()))
        if len(seen) >= 80:
            raise _Stop()
        return seen[-1][0]

    with pytest.raises(_Stop):
        _run_scipy_fortran(fun, np.zeros(50), 0.1, 1e-4, 80)
    best_cost, best_z = min(seen, key=lambda t: t[0])
    assert res.cost == best_cost and res.n_evals == len(seen)
    np.testing.assert_array_equal(res.solution, np.clip(best_z, -1, 1).reshape(25, 2)
                                  * CobylaSolver(PathTrackingObjective(),
                                                 stop=QualityBelow(0.1)).u_scale)


def test_full_knots_equal_no_blocking(gen_track):
    q = PathTrackingQuery(gen_track, np.r_[gen_track.pose_at(3.0), 7.0], np.zeros(2))
    a = CobylaSolver(PathTrackingObjective(),
                     max_evals=70, stop=NoStop()).solve(q, np.zeros((25, 2)))
    b = CobylaSolver(PathTrackingObjective(),
                     max_evals=70, stop=NoStop(), blocking=25).solve(q, np.zeros((25, 2)))
    assert a.cost == b.cost
    np.testing.assert_array_equal(a.solution, b.solution)


def test_bad_knot_count_is_a_clear_error():
    with pytest.raises(ValueError, match="1 <= knots <= horizon"):
        CobylaSolver(PathTrackingObjective(), blocking=30, stop=QualityBelow(0.1))


class _PlainObjective:
    """A user's objective whose kernel is plain Python (not decorated with numba.njit)."""

    horizon, control_dim, u_scale = 6, 1, np.ones(1)

    def __init__(self, kernel):
        self.kernel = kernel

    def bind(self, query):
        return self.kernel, (float(query),)


def _plain_kernel(z, target):
    c = 0.0
    for i in range(z.shape[0]):
        c += (min(max(z[i], -1.0), 1.0) - target) ** 2
    return c, c


class _Weights:
    w = 2.0


_WEIGHTS = _Weights()  # a Python object: numba cannot type a global of this kind


def _untypable_kernel(z, target):
    c = 0.0
    for i in range(z.shape[0]):
        c += _WEIGHTS.w * (z[i] - target) ** 2
    return c, c


def test_a_plain_python_kernel_is_compiled_for_move_blocking():
    res = CobylaSolver(_PlainObjective(_plain_kernel), max_evals=100, blocking=2).solve(
        0.5, np.zeros((6, 1)))
    assert abs(res.solution[0, 0] - 0.5) < 1e-2


def test_an_uncompilable_kernel_gets_a_clear_error():
    with pytest.raises(TypeError, match=r"numba could not compile .*@numba\.njit"):
        CobylaSolver(_PlainObjective(_untypable_kernel), max_evals=10, blocking=2).solve(
            0.5, np.zeros((6, 1)))
