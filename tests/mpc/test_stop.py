from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from torchrl_warmstart.mpc import (CobylaSolver, CostBelow, NoStop, QualityAndCost, QualityBelow,
                                   SolveStatus, make_stop_rule)
from torchrl_warmstart.mpc.stop import stop_rule_config
from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective
from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery
from torchrl_warmstart.problems.path_tracking.tracks import Track

CONF = Path(__file__).resolve().parents[2] / "conf" / "solver"
STOP_DIR = CONF / "stop"


def _default_rule_name() -> str:
    """The stop rule ``conf/solver/cobyla.yaml`` selects in its defaults list."""
    defaults = yaml.safe_load((CONF / "cobyla.yaml").read_text())["defaults"]
    return next(d["stop"] for d in defaults if isinstance(d, dict) and "stop" in d)


def stadium(straight: float = 60.0, radius: float = 12.0, step: float = 0.5) -> Track:
    """Two straights joined by half circles, counter-clockwise, starting on a straight."""
    xs = np.arange(0.0, straight, step)
    arc = np.arange(0.0, np.pi, step / radius)
    pts = [np.c_[xs, np.zeros_like(xs)],
           np.c_[straight + radius * np.sin(arc), radius - radius * np.cos(arc)],
           np.c_[straight - xs, np.full_like(xs, 2 * radius)],
           np.c_[-radius * np.sin(arc), radius + radius * np.cos(arc)]]
    xy = np.concatenate(pts)
    return Track("stadium", xy, np.full(len(xy), 1.5), np.full(len(xy), 1.5))


@pytest.fixture(scope="module")
def straight_track() -> Track:
    return stadium()


def _at_rest(track: Track) -> PathTrackingQuery:
    return PathTrackingQuery(track, np.r_[track.pose_at(5.0), 0.0], np.zeros(2))


def _rule(name: str):
    if name == "default":
        name = _default_rule_name()
    return make_stop_rule(yaml.safe_load((STOP_DIR / f"{name}.yaml").read_text()))


def test_rules_compare_with_their_thresholds():
    assert not NoStop()(0.0, 0.0, 1)
    assert QualityBelow(0.1)(1e9, 0.099, 1) and not QualityBelow(0.1)(0.0, 0.1, 1)
    assert CostBelow(2.0)(2.0, 1e9, 1) and not CostBelow(2.0)(2.01, 0.0, 1)
    r = QualityAndCost(quality_max=0.3, cost_max=1.0)
    assert r(1.0, 0.29, 1) and not r(1.01, 0.0, 1) and not r(0.0, 0.3, 1)


@pytest.mark.parametrize("name", sorted(p.stem for p in STOP_DIR.glob("*.yaml")))
def test_config_files_build_rules_that_round_trip(name):
    rule = _rule(name)
    assert make_stop_rule(stop_rule_config(rule)) == rule


def test_bad_configs_name_the_problem():
    with pytest.raises(ValueError, match="choose one of"):
        make_stop_rule({"rule": "xte_below", "threshold": 0.1})
    with pytest.raises(ValueError, match=r"missing: \['f_target'\]"):
        make_stop_rule({"rule": "cost_below"})
    with pytest.raises(ValueError, match=r"unknown: \['thresh'\]"):
        make_stop_rule({"rule": "quality_below", "threshold": 0.1, "thresh": 1})


def test_standing_plan_passes_the_paper_rule_but_not_the_default(straight_track):
    solver = CobylaSolver(PathTrackingObjective(), max_evals=100, stop=QualityBelow(0.1))
    q = _at_rest(straight_track)
    cost, quality = solver.evaluate_plan(q, np.zeros((25, 2)))
    assert quality < 1e-9  # standing still on the centerline: no cross-track error at all
    assert _rule("paper")(cost, quality, 1)
    assert not _rule("default")(cost, quality, 1)
    # and the default rule does not stop the solver there: it searches on and drives off
    res = CobylaSolver(PathTrackingObjective(),
                       max_evals=100, stop=_rule("default")).solve(q, np.zeros((25, 2)))
    assert res.n_evals > 1 and res.solution[:, 1].mean() > 0
    paper = CobylaSolver(PathTrackingObjective(),
                         max_evals=100, stop=_rule("paper")).solve(q, np.zeros((25, 2)))
    assert paper.n_evals == 1 and paper.early_stop


@pytest.mark.parametrize("kind", ["quality", "cost", "both"])
@pytest.mark.parametrize("blocking", [None, 4])
def test_a_guess_that_meets_the_target_costs_one_evaluation(gen_track, kind, blocking):
    q = PathTrackingQuery(gen_track, np.r_[gen_track.pose_at(12.0), 8.0], np.zeros(2))
    guess = np.tile([0.02, 0.5], (25, 1))
    # the guess in the solver's own variables (knots, when blocking) is what is evaluated first
    probe = CobylaSolver(PathTrackingObjective(), max_evals=1, blocking=blocking).solve(q, guess)
    cost, quality = probe.cost, probe.quality
    rule = {"quality": QualityBelow(quality * 1.001), "cost": CostBelow(cost),
            "both": QualityAndCost(quality * 1.001, cost)}[kind]
    res = CobylaSolver(PathTrackingObjective(),
                       max_evals=100, stop=rule, blocking=blocking).solve(q, guess)
    assert res.n_evals == 1 and res.status == SolveStatus.EARLY_STOP
    strict = {"quality": QualityBelow(quality * 0.999), "cost": CostBelow(cost * 0.999),
              "both": QualityAndCost(quality * 0.999, cost)}[kind]
    assert CobylaSolver(PathTrackingObjective(),
                        max_evals=100, stop=strict, blocking=blocking).solve(q, guess).n_evals > 1


def test_stop_is_a_rule_or_its_config_and_none_means_no_stop():
    assert CobylaSolver(PathTrackingObjective(), stop=QualityBelow(0.2)).stop == QualityBelow(0.2)
    assert CobylaSolver(PathTrackingObjective()).stop == NoStop()  # no domain default
    assert not CobylaSolver(PathTrackingObjective()).early_stop
    assert CobylaSolver(PathTrackingObjective(),
                        stop={"rule": "cost_below", "f_target": 1.0}).stop == CostBelow(1.0)


def test_the_objective_is_required_and_the_legacy_arguments_are_gone():
    with pytest.raises(TypeError):
        CobylaSolver(max_evals=10)  # no path-tracking default any more
    with pytest.raises(TypeError, match="needs an Objective"):
        CobylaSolver(None)
    for legacy in ({"early_stop": False}, {"early_stop_xte": 0.1}, {"steer_max": 1.0},
                   {"v_ref": 8.0}):
        with pytest.raises(TypeError):
            CobylaSolver(PathTrackingObjective(), **legacy)


def test_calibration_reads_thresholds_off_expert_plans(gen_track):
    from torchrl_warmstart.problems.calibration import (calibrate_stop, closed_loop_queries,
                                                        expert_plan_stats)
    from torchrl_warmstart.problems.path_tracking.env import PathTrackingEnv

    driver = CobylaSolver(PathTrackingObjective(),
                          max_evals=30, blocking=3, stop=QualityBelow(0.1))
    plant = PathTrackingEnv(gen_track, seed=0, v0=0.0, max_steps=40)
    queries, guesses = closed_loop_queries(plant, driver, n_states=8)
    assert len(queries) == 8 and all(g.shape == (25, 2) for g in guesses)
    assert queries[0].state[3] == 0.0 and queries[-1].state[3] > 0.0  # from rest, then driving
    stats = expert_plan_stats(queries, CobylaSolver(PathTrackingObjective(),
                                                    max_evals=60, blocking=3))
    cal = calibrate_stop(stats, quality_quantile=0.5, cost_quantile=0.75)
    assert cal["quality_max"] == pytest.approx(np.median(stats[:, 1]))
    assert cal["pass_cost"] == pytest.approx(np.mean(stats[:, 0] <= cal["cost_max"]))
    assert 0.5 <= cal["pass_cost"] <= 1.0 and cal["n"] == 8
    with pytest.raises(ValueError, match="no finite"):
        calibrate_stop(np.full((3, 2), np.nan))


# ---------------------------------------------------------------- issue 19: stall, converge, near_target
from torchrl_warmstart.mpc.stop import (Converge, MissingStopTargetError, NearTarget, Stall,  # noqa: E402
                                        start_solver_overrides)
from torchrl_warmstart.mpc.targeted import StopTargetSolver  # noqa: E402


def test_stall_stops_after_window_evaluations_without_relative_improvement():
    rule = Stall(rel_tol=0.01, window=4)
    costs = [10.0, 9.0, 8.0, 8.0, 8.0, 7.95, 7.95, 7.95, 7.95]
    fired = [rule(c, 0.0, n) for n, c in enumerate(costs, 1)]
    # best 8.0 at n=3; n=7 compares with n=3 (8.0 -> 7.95: 0.6% < 1%)
    assert fired.index(True) == 6
    # never before window + 1 evaluations, whatever the costs
    rule = Stall(rel_tol=1.0, window=4)
    assert [rule(1.0, 0.0, n) for n in range(1, 7)] == [False] * 4 + [True] * 2
    # a steadily improving search never stalls
    rule = Stall(rel_tol=0.01, window=4)
    assert not any(rule(100.0 * 0.9 ** n, 0.0, n) for n in range(1, 200))


def test_stall_restarts_its_history_with_every_solve():
    rule = Stall(rel_tol=0.01, window=3)
    assert [rule(1.0, 0.0, n) for n in range(1, 6)][-1]
    # a new solve (n_evals == 1) on a much worse state: the old best must not leak in
    assert not any(rule(c, 0.0, n) for n, c in enumerate([50.0, 40.0, 30.0, 20.0, 10.0], 1))


def test_stall_rejects_bad_settings_and_round_trips():
    with pytest.raises(ValueError, match="window"):
        make_stop_rule({"rule": "stall", "rel_tol": 0.01, "window": 0})
    with pytest.raises(ValueError, match="window"):
        make_stop_rule({"rule": "stall", "rel_tol": 0.01, "window": 2.5})
    with pytest.raises(ValueError, match="rel_tol"):
        Stall(rel_tol=-1.0, window=3)
    rule = make_stop_rule({"rule": "stall", "rel_tol": 0.01, "window": 10})
    assert rule == Stall(0.01, 10) and isinstance(rule.window, int)
    assert stop_rule_config(rule) == {"rule": "stall", "rel_tol": 0.01, "window": 10}


def test_stall_ends_a_cobyla_solve_before_the_cap(gen_track):
    q = PathTrackingQuery(gen_track, np.r_[gen_track.pose_at(12.0), 8.0], np.zeros(2))
    res = CobylaSolver(PathTrackingObjective(), max_evals=400, blocking=5, stop=Stall(0.01, 10)).solve(q, np.zeros((25, 2)))
    full = CobylaSolver(PathTrackingObjective(), max_evals=400, blocking=5).solve(q, np.zeros((25, 2)))
    assert res.early_stop and 11 <= res.n_evals < 400
    # stalled: within a few percent of the long solve's cost ... or the long solve's gain is slow
    assert res.cost <= full.cost * 1.5 + 1e-6


def test_converge_sets_the_trust_radii_and_runs_to_convergence(gen_track):
    q = PathTrackingQuery(gen_track, np.r_[gen_track.pose_at(12.0), 8.0], np.zeros(2))
    s = CobylaSolver(PathTrackingObjective(), max_evals=1000, blocking=5, rhobeg=0.1, rhoend=1e-4,
                     stop={"rule": "converge", "rhobeg": 0.05, "rhoend": 0.01})
    assert (s.rhobeg, s.rhoend) == (0.05, 0.01) and s.stop == Converge(0.05, 0.01)
    res = s.solve(q, np.zeros((25, 2)))
    assert res.status == SolveStatus.CONVERGED and res.n_evals < 1000
    fine = CobylaSolver(PathTrackingObjective(), max_evals=1000, blocking=5, stop=Converge(0.05, 1e-4)).solve(q, np.zeros((25, 2)))
    assert fine.n_evals > res.n_evals  # a smaller rhoend searches longer
    with pytest.raises(ValueError, match="rhoend"):
        Converge(rhobeg=0.01, rhoend=0.1)


def test_converge_radius_follows_the_start_through_the_overrides():
    cfg = {"rule": "converge", "rhobeg": 0.1, "rhoend": 0.01,
           "rhobeg_by_start": {"zeros": 0.5, "previous": 0.03}}
    assert start_solver_overrides(cfg, "zeros")["stop"]["rhobeg"] == 0.5
    assert start_solver_overrides(cfg, "previous")["stop"]["rhobeg"] == 0.03
    assert start_solver_overrides(cfg, "learned") == {}
    assert start_solver_overrides({"rule": "cost_below", "f_target": 1.0}, "zeros") == {}
    s = CobylaSolver(PathTrackingObjective(), stop=start_solver_overrides(cfg, "zeros")["stop"])
    assert s.rhobeg == 0.5 and s.rhoend == 0.01


def test_near_target_reads_the_target_off_each_query(gen_track):
    q = PathTrackingQuery(gen_track, np.r_[gen_track.pose_at(12.0), 8.0], np.zeros(2))
    guess = np.tile([0.02, 0.5], (25, 1))
    cost = CobylaSolver(PathTrackingObjective(), max_evals=1, blocking=5).solve(q, guess).cost
    rule = {"rule": "near_target", "rel_tol": 0.1, "abs_tol": 0.0}
    inner = CobylaSolver(PathTrackingObjective(), max_evals=100, blocking=5, stop=rule)
    # a target the guess meets within 10%: one evaluation
    res = StopTargetSolver(inner, lambda query: cost / 1.099).solve(q, guess)
    assert res.n_evals == 1 and res.early_stop and res.info["stop_target"] == pytest.approx(cost / 1.099)
    assert q.stop_target == pytest.approx(cost / 1.099)
    # a target it misses: it searches on
    res = StopTargetSolver(inner, lambda query: cost / 1.2).solve(q, guess)
    assert res.n_evals > 1
    # the same solver without a target on the query: a clear error
    with pytest.raises(MissingStopTargetError, match="stop_target"):
        inner.solve(PathTrackingQuery(gen_track, q.state, np.zeros(2)), guess)


def test_near_target_slack():
    from types import SimpleNamespace

    rule = NearTarget(rel_tol=0.5, abs_tol=0.1)
    rule.reset(SimpleNamespace(stop_target=0.0))
    assert rule(0.1, 9.0, 1) and not rule(0.11, 0.0, 1)
    rule.reset(SimpleNamespace(stop_target=2.0))
    assert rule(3.1, 0.0, 1) and not rule(3.2, 0.0, 1)
    with pytest.raises(ValueError, match="rel_tol"):
        NearTarget(rel_tol=-0.1, abs_tol=0.0)


def test_cost_or_converge_stops_at_the_target_or_at_convergence(gen_track):
    from torchrl_warmstart.mpc.stop import CostOrConverge
    q = PathTrackingQuery(gen_track, np.r_[gen_track.pose_at(12.0), 8.0], np.zeros(2))
    u0 = np.zeros((25, 2))
    full = CobylaSolver(PathTrackingObjective(), max_evals=400, blocking=5).solve(q, u0)
    # a target the zeros guess already meets: one evaluation
    first = CobylaSolver(PathTrackingObjective(), max_evals=1, blocking=5).solve(q, u0)
    meets = CobylaSolver(PathTrackingObjective(), max_evals=400, blocking=5,
                         stop=CostOrConverge(first.cost * 1.01, 0.1, 0.005)).solve(q, u0)
    assert meets.n_evals == 1 and meets.early_stop
    # an unreachable target (cost 0: a plan without any error at all; a negative target is
    # refused, issue 29): the solve ends by convergence, before the cap, with the radii
    # read off the rule (one config for every start)
    s = CobylaSolver(PathTrackingObjective(), max_evals=400, blocking=5, rhobeg=0.5, rhoend=1e-4,
                     stop={"rule": "cost_or_converge", "f_target": 0.0, "rhobeg": 0.1,
                           "rhoend": 0.005})
    assert (s.rhobeg, s.rhoend) == (0.1, 0.005)
    res = s.solve(q, u0)
    assert res.status == SolveStatus.CONVERGED and not res.early_stop and res.n_evals < 400
    assert res.cost <= first.cost and res.cost <= full.cost * 2 + 1e-6
    with pytest.raises(ValueError, match="rhoend"):
        CostOrConverge(f_target=1.0, rhobeg=0.01, rhoend=0.1)
