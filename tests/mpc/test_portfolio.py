from __future__ import annotations

import math

import numpy as np
import pytest

from torchrl_warmstart.mpc.cobyla import CobylaSolver
from torchrl_warmstart.mpc.portfolio import PORTFOLIO_CANDIDATES, PortfolioSolver, with_portfolio
from torchrl_warmstart.mpc.solver import Solver
from torchrl_warmstart.mpc.stop import QualityBelow
from torchrl_warmstart.problems.navigation.maps import get_map
from torchrl_warmstart.problems.navigation.model import navigation_mppi
from torchrl_warmstart.problems.navigation.query import NavigationQuery
from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective
from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery

pytestmark = pytest.mark.usefixtures("one_torch_thread")


class _Case:
    """A solver factory, a query where zeros is a poor start, and an expert's plan."""

    def __init__(self, make, query, expert):
        self.make, self.query = make, query
        self.good = expert.solve(query, np.zeros((25, 2))).solution
        self.bad = np.tile(-make().u_scale * 0.9, (25, 1))  # hard right, braking


@pytest.fixture(scope="module", params=["cobyla", "mppi"])
def case(request, gen_track) -> _Case:
    if request.param == "cobyla":
        pose = gen_track.pose_at(5.0)
        off = 0.4 * np.array([-math.sin(pose[2]), math.cos(pose[2])])  # 0.4 m left of the line
        q = PathTrackingQuery(gen_track, np.r_[pose[:2] + off, pose[2] - 0.1, 8.0], np.zeros(2))
        return _Case(lambda: CobylaSolver(PathTrackingObjective(), max_evals=60), q,
                     CobylaSolver(PathTrackingObjective(), max_evals=400))
    m = get_map("straight_0")
    q = NavigationQuery.from_map(m, m.spawn_states(v0=2.0)[0])  # slow: zeros stays slow
    return _Case(lambda: navigation_mppi(num_samples=64, seed=0), q,
                 navigation_mppi(num_samples=400, iterations=10, seed=0))


def test_it_is_a_solver_and_checks_its_candidates(case):
    inner = case.make()
    p = PortfolioSolver(inner)
    assert isinstance(p, Solver) and p.candidates == PORTFOLIO_CANDIDATES
    assert p.horizon == inner.horizon and p.max_evals == inner.max_evals + 3
    assert np.array_equal(p.u_scale, inner.u_scale) and p.u_low is not None  # forwarded
    for bad in ([], ["guess", "guess"], ["learned"]):
        with pytest.raises(ValueError, match="portfolio candidates"):
            PortfolioSolver(inner, bad)
    assert with_portfolio(inner, None) is inner and with_portfolio(inner, []) is inner


def test_the_config_hook_takes_a_hydra_list(case):
    from omegaconf import OmegaConf

    inner = case.make()
    cfg = OmegaConf.create({"portfolio": ["previous", "guess"]})
    p = with_portfolio(inner, cfg.portfolio)
    assert isinstance(p, PortfolioSolver) and p.candidates == ("previous", "guess")
    with pytest.raises(ValueError, match="solver.portfolio"):
        with_portfolio(inner, "guess")
    with pytest.raises(ValueError, match="solver.portfolio.*distinct names"):
        with_portfolio(inner, ["guess", "learned"])


def test_it_picks_the_cheapest_candidate(case):
    p = PortfolioSolver(case.make())
    res = p.solve(case.query, case.bad)
    # first solve of an episode: no previous solution yet
    costs = res.info["portfolio_costs"]
    assert set(costs) == {"guess", "zeros"} and res.info["portfolio_evals"] == 2
    for name, plan in (("guess", case.bad), ("zeros", np.zeros((25, 2)))):
        assert costs[name] == pytest.approx(p.evaluate_plan(case.query, plan)[0], rel=1e-6)
    assert costs["guess"] > costs["zeros"] and res.info["portfolio_choice"] == "zeros"
    # second solve: the previous solution shifted beats both the bad guess and zeros
    res2 = p.solve(case.query, case.bad)
    costs2 = res2.info["portfolio_costs"]
    assert set(costs2) == {"guess", "previous", "zeros"}
    assert res2.info["portfolio_choice"] == min(costs2, key=costs2.get) == "previous"
    assert p.counts == {"guess": 0, "previous": 1, "zeros": 1}


def test_a_best_guess_solves_like_the_plain_solver(case):
    plain = case.make().solve(case.query, case.good)
    p = PortfolioSolver(case.make())
    res = p.solve(case.query, case.good)
    assert res.info["portfolio_choice"] == "guess"
    assert np.array_equal(res.solution, plain.solution) and res.cost == plain.cost
    assert res.quality == plain.quality and res.status == plain.status
    assert res.n_evals == plain.n_evals + 2  # guess and zeros evaluated once each
    assert res.solve_time > 0 and res.n_evals <= p.max_evals
    assert set(plain.info) <= set(res.info)


def test_reset_drops_the_previous_solution(case):
    p = PortfolioSolver(case.make())
    p.solve(case.query, case.good)
    assert [n for n, _ in p.candidate_plans(case.good)] == ["guess", "previous", "zeros"]
    p.reset()
    assert [n for n, _ in p.candidate_plans(case.good)] == ["guess", "zeros"]
    assert p.solve(case.query, case.bad).info["portfolio_evals"] == 2


def test_identical_candidates_are_evaluated_once(case):
    p = PortfolioSolver(case.make())
    res = p.solve(case.query, np.zeros((25, 2)))
    assert res.info["portfolio_costs"].keys() == {"guess"} and res.info["portfolio_evals"] == 1
    with pytest.raises(ValueError, match="expected \\(25, 2\\)"):
        p.solve(case.query, np.zeros((10, 2)))


def test_a_candidate_that_meets_the_stop_rule_is_the_answer_at_once(gen_track):
    # a stop rule every plan meets: the guess, evaluated first, is returned after one evaluation
    solver = CobylaSolver(PathTrackingObjective(), max_evals=60, stop=QualityBelow(1e9))
    q = PathTrackingQuery(gen_track, np.r_[gen_track.pose_at(0.0), 8.0], np.zeros(2))
    p = PortfolioSolver(solver)
    guess = np.full((25, 2), 0.1)
    res = p.solve(q, guess)
    plain = solver.solve(q, guess)
    assert res.early_stop and res.n_evals == 1 == plain.n_evals
    assert res.info["portfolio_choice"] == "guess" and p.counts["guess"] == 1
    assert np.array_equal(res.solution, plain.solution) and res.cost == plain.cost
    # a rule only the zeros plan meets (quality: accumulated |xte| of a plan on the line):
    # guess, then zeros evaluated; zeros returned after two evaluations, and remembered
    zeros_q = solver.evaluate_plan(q, np.zeros((25, 2)))[1]
    assert solver.evaluate_plan(q, np.full((25, 2), 0.9))[1] > zeros_q
    strict = CobylaSolver(PathTrackingObjective(), max_evals=60, stop=QualityBelow(zeros_q + 1e-9))
    p2 = PortfolioSolver(strict, ["guess", "zeros"])
    res2 = p2.solve(q, np.full((25, 2), 0.9))
    assert res2.n_evals == 2 and res2.info["portfolio_choice"] == "zeros" and res2.early_stop
    assert set(res2.info["portfolio_costs"]) == {"guess", "zeros"}
    # no candidate meets the rule: the inner solver runs from the cheapest, counted as before
    never = CobylaSolver(PathTrackingObjective(), max_evals=60, stop=QualityBelow(-1.0))
    res3 = PortfolioSolver(never, ["guess", "zeros"]).solve(q, guess)
    assert not res3.early_stop and res3.n_evals == 60 + 2


@pytest.fixture(scope="module", params=["cobyla", "mppi"])
def poor_guess_case(request, gen_track):
    """(solver factory, query, a guess whose plan is poor in the problem's quality unit)."""
    if request.param == "cobyla":
        pose = gen_track.pose_at(5.0)
        q = PathTrackingQuery(gen_track, np.r_[pose, 8.0], np.zeros(2))
        return (lambda: CobylaSolver(PathTrackingObjective(), max_evals=40), q,
                np.tile([0.9, 0.0], (25, 1)))  # full lock left: the plan leaves the line
    m = get_map("straight_0")
    q = NavigationQuery.from_map(m, m.spawn_states(v0=8.0)[0])
    return (lambda: navigation_mppi(num_samples=64, seed=0), q,
            np.tile([0.6, 5.0], (25, 1)))  # full lock left at full throttle: into the border


def test_a_guarded_portfolio_keeps_the_guess_unless_its_plan_is_poor(poor_guess_case):
    """With ``guard``, the guess is kept while its plan quality is within the guard (even
    when another candidate is cheaper) and replaced by the cheapest when it is not."""
    make, query, bad = poor_guess_case
    q_bad = make().evaluate_plan(query, bad)[1]
    q_zero = make().evaluate_plan(query, np.zeros((25, 2)))[1]
    assert q_bad > q_zero >= 0.0
    # a guard above the poor guess's quality: it is kept although zeros is cheaper
    loose = PortfolioSolver(make(), ["guess", "zeros"], guard=q_bad + 1.0)
    res = loose.solve(query, bad)
    assert res.info["portfolio_costs"]["zeros"] < res.info["portfolio_costs"]["guess"]
    assert res.info["portfolio_choice"] == "guess"
    # a guard below it: the cheapest (zeros) is taken, as without a guard
    strict = PortfolioSolver(make(), ["guess", "zeros"], guard=(q_bad + q_zero) / 2)
    assert strict.solve(query, bad).info["portfolio_choice"] == "zeros"
    with pytest.raises(ValueError, match="guard"):
        PortfolioSolver(make(), guard=-1.0)
    p = with_portfolio(make(), ["guess", "previous"], guard=2.5)
    assert isinstance(p, PortfolioSolver) and p.guard == 2.5
