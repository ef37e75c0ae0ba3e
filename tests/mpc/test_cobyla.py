from __future__ import annotations

import logging

import numba
import numpy as np
import pytest

from torchrl_warmstart.mpc import (CobylaSolver, CostBelow, NoStop, SolverDivergedError,
                                   SolveStatus, available_backends)
from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery
from torchrl_warmstart.mpc.stop import QualityBelow
from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective


def _query(track, s=20.0, dy=0.0, dyaw=0.0, v=8.0):
    pose = track.pose_at(s)
    state = np.array([pose[0], pose[1] + dy, pose[2] + dyaw, v])
    return PathTrackingQuery(track, state, np.zeros(2))


def test_early_stop_fires_on_first_evaluation_for_a_good_guess(zandvoort):
    solver = CobylaSolver(PathTrackingObjective(), max_evals=100, stop=QualityBelow(0.1))
    # on Zandvoort's main straight at full speed, coasting straight tracks the centerline
    q = PathTrackingQuery(zandvoort, np.r_[zandvoort.pose_at(10.0), 10.0], np.zeros(2))
    res = solver.solve(q, np.zeros((25, 2)))
    assert res.early_stop and res.status == SolveStatus.EARLY_STOP
    assert res.n_evals == 1
    assert res.quality < 0.1


def test_cap_is_respected_without_early_stop(gen_track):
    for cap in (60, 100, 200):
        solver = CobylaSolver(PathTrackingObjective(), max_evals=cap)
        res = solver.solve(_query(gen_track, dy=0.3), np.zeros((25, 2)))
        assert res.n_evals == cap
        assert res.status == SolveStatus.MAX_EVALS and not res.early_stop


def test_solution_improves_on_the_guess_and_respects_bounds(gen_track):
    solver = CobylaSolver(PathTrackingObjective(), max_evals=200)
    q = _query(gen_track, dy=0.4, dyaw=0.2)
    cost = solver.objective.cost_for(gen_track)
    cq = cost.query(q.state, q.last_control, q.segment)
    c0, _ = cost.evaluate(cq, np.zeros((25, 2)))
    res = solver.solve(q, np.zeros((25, 2)))
    assert res.cost < 0.8 * c0  # an offset of 0.4 m cannot vanish within 5 m: part of it stays
    assert np.all(np.abs(res.solution) <= solver.u_high + 1e-12)
    # reported cost is the cost of the returned plan
    assert cost.evaluate(cq, res.solution)[0] == pytest.approx(res.cost, rel=1e-9)


def test_more_evaluations_never_hurt(gen_track):
    q = _query(gen_track, dy=0.3)
    c100 = CobylaSolver(PathTrackingObjective(), max_evals=100).solve(q, np.zeros((25, 2))).cost
    c200 = CobylaSolver(PathTrackingObjective(), max_evals=200).solve(q, np.zeros((25, 2))).cost
    assert c200 <= c100


@pytest.mark.parametrize("bad", ["nan", "inf", "oob"])
def test_bad_guesses_are_sanitized_with_a_warning(gen_track, bad, caplog):
    guess = np.zeros((25, 2))
    if bad == "nan":
        guess[3, 0] = np.nan
    elif bad == "inf":
        guess[5, 1] = -np.inf
    else:
        guess[:, 1] = 50.0
    solver = CobylaSolver(PathTrackingObjective(), max_evals=80, stop=QualityBelow(0.1))
    with caplog.at_level(logging.WARNING, logger="torchrl_warmstart"):
        res = solver.solve(_query(gen_track), guess)
    assert np.all(np.isfinite(res.solution))
    assert np.all(np.abs(res.solution) <= solver.u_high + 1e-12)
    assert any(("NaN" in r.message) or ("outside" in r.message) for r in caplog.records)


def test_wrong_guess_shape_raises(gen_track):
    with pytest.raises(ValueError, match=r"expected \(25, 2\)"):
        CobylaSolver(PathTrackingObjective(),
                     stop=QualityBelow(0.1)).solve(_query(gen_track), np.zeros((10, 2)))


def test_nan_state_raises_diverged(gen_track):
    q = _query(gen_track)
    q.state[0] = np.nan
    with pytest.raises(SolverDivergedError, match="non-finite"):
        CobylaSolver(PathTrackingObjective(),
                     max_evals=60, stop=QualityBelow(0.1)).solve(q, np.zeros((25, 2)))


def test_unknown_backend_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown COBYLA backend 'foo'"):
        CobylaSolver(PathTrackingObjective(), backend="foo", stop=QualityBelow(0.1))


@pytest.mark.parametrize("backend", [b for b in ("scipy", "nlopt") if b in available_backends()])
def test_backends_solve_the_same_problem(gen_track, backend):
    q = _query(gen_track, dy=0.3)
    ref = CobylaSolver(PathTrackingObjective(), max_evals=120).solve(q, np.zeros((25, 2)))
    res = CobylaSolver(PathTrackingObjective(),
                       max_evals=120, backend=backend).solve(q, np.zeros((25, 2)))
    assert res.n_evals == 120
    # same objective; different implementations may take different paths, but all improve
    c0 = CobylaSolver(PathTrackingObjective(), max_evals=1).solve(q, np.zeros((25, 2))).cost
    assert res.cost < c0 and ref.cost < c0


def test_no_stderr_noise_from_early_stop(zandvoort, capfd):
    solver = CobylaSolver(PathTrackingObjective(), max_evals=100, stop=QualityBelow(0.1))
    q = PathTrackingQuery(zandvoort, np.r_[zandvoort.pose_at(10.0), 10.0], np.zeros(2))
    for _ in range(3):
        solver.solve(q, np.zeros((25, 2)))
    assert "capi_return" not in capfd.readouterr().err


@numba.njit
def _quadratic(z, target):
    c = 0.0
    q = 0.0
    for i in range(z.shape[0]):
        d = min(max(z[i], -1.0), 1.0) - target[i]
        c += d * d
        q = max(q, abs(d))
    return c, q


class _Quadratic:
    """A track-free objective: ``|clip(z) - target|^2``; quality is the largest deviation."""

    horizon = 6
    control_dim = 2
    u_scale = np.array([2.0, 0.5])

    def bind(self, query):
        return _quadratic, (np.asarray(query, dtype=np.float64),)


@pytest.mark.parametrize("blocking", [None, 6])
@pytest.mark.parametrize("backend", [b for b in ("scipy_fortran", "nlopt", "nlopt_bobyqa")
                                     if b in available_backends()])
def test_generic_objective_without_a_track(backend, blocking):
    target = np.random.default_rng(1).uniform(-0.8, 0.8, 12)
    solver = CobylaSolver(_Quadratic(), max_evals=400, stop=NoStop(), backend=backend,
                          blocking=blocking, rhoend=1e-6)
    res = solver.solve(target, np.zeros((6, 2)))
    assert res.solution.shape == (6, 2)
    np.testing.assert_allclose(res.solution / solver.u_scale, target.reshape(6, 2), atol=1e-3)
    assert res.quality == pytest.approx(np.abs(res.solution / solver.u_scale - target.reshape(6, 2)).max())
    assert solver.evaluate_plan(target, res.solution) == pytest.approx((res.cost, res.quality))


def test_generic_objective_stops_at_a_cost_target():
    target = np.full(12, 0.5)
    solver = CobylaSolver(_Quadratic(), max_evals=400, stop=CostBelow(1e-3))
    res = solver.solve(target, np.zeros((6, 2)))
    assert res.early_stop and res.cost <= 1e-3 and res.n_evals < 400


@pytest.mark.parametrize("backend", [b for b in available_backends() if b.startswith("nlopt")])
def test_nlopt_backends_stop_at_the_cap_on_blocked_plans(gen_track, backend):
    q = _query(gen_track, dy=0.3)
    c0 = CobylaSolver(PathTrackingObjective(), max_evals=1).solve(q, np.zeros((25, 2))).cost
    for cap in (30, 90):
        res = CobylaSolver(PathTrackingObjective(),
                           max_evals=cap, stop=NoStop(), backend=backend, blocking=5).solve(
            q, np.zeros((25, 2)))
        assert res.n_evals == cap and res.status == SolveStatus.MAX_EVALS
        assert res.cost < c0


def test_the_compiled_clip_and_scale_gives_numpys_bits():
    """The solution's clip-and-scale is one compiled pass; its values must be
    ``np.clip(plan, -1, 1) * u_scale`` bit for bit, NaN, infinities and -0.0 included."""
    from torchrl_warmstart.mpc.cobyla import _clip_scale

    rng = np.random.default_rng(3)
    plan = rng.normal(0.0, 1.5, (2000, 2))
    plan[::7] *= 1e-300
    plan[1::11] = np.nan
    plan[2::13] = np.inf
    plan[3::17] = -np.inf
    plan[4::19] = -0.0
    scale = np.array([0.4188790204786391, 5.0])
    want = np.multiply(np.clip(plan, -1.0, 1.0), scale)
    got = plan.copy()
    _clip_scale(got, scale)
    assert got.tobytes() == want.tobytes()
