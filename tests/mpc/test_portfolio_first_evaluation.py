"""A [guess, previous] portfolio is never worse than the shifted previous plan: with move
blocking its candidates are judged by the solver's own first evaluation."""
from __future__ import annotations

import numpy as np

from torchrl_warmstart.mpc import CobylaSolver
from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery
from torchrl_warmstart.mpc.portfolio import PortfolioSolver
from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective
from torchrl_warmstart.problems.path_tracking.tracks import generate_track


def test_first_evaluation_plan_is_what_cobyla_evaluates_first():
    track = generate_track(0)
    q = PathTrackingQuery(track, np.r_[track.pose_at(3.0), 6.0], np.zeros(2))
    s = CobylaSolver(PathTrackingObjective(), max_evals=1, blocking=5)
    guess = np.random.default_rng(0).uniform(-1, 1, (25, 2)) * s.u_scale
    first = s.first_evaluation_plan(guess)
    assert not np.allclose(first, guess)  # the knots' projection changes a random plan
    assert s.solve(q, guess).cost == s.evaluate_plan(q, first)[0]


def test_guess_previous_portfolio_never_worse_than_previous_first_evaluation():
    track = generate_track(1)
    inner = CobylaSolver(PathTrackingObjective(), max_evals=8, blocking=5)
    port = PortfolioSolver(inner, ["guess", "previous"])
    rng = np.random.default_rng(1)
    state = np.r_[track.pose_at(0.0), 5.0]
    last = np.zeros(2)
    worse_guess_chosen = 0
    for step in range(12):
        q = PathTrackingQuery(track, state.copy(), last.copy())
        guess = rng.uniform(-1, 1, (25, 2)) * inner.u_scale * (0.3 if step % 2 else 1.0)
        named = port.candidate_plans(guess)
        res = port.solve(q, guess)
        firsts = {n: inner.evaluate_plan(q, inner.first_evaluation_plan(p))[0] for n, p in named}
        if "previous" in firsts:
            assert res.cost <= firsts["previous"]
            assert res.info["portfolio_costs"]["previous"] == firsts["previous"]
            worse_guess_chosen += firsts["guess"] > firsts["previous"] and \
                res.info["portfolio_choice"] == "guess"
        u = res.solution[0]
        state = state + np.r_[state[3] * np.cos(state[2]), state[3] * np.sin(state[2]), 0, 0] * 0.02
        last = u
    assert worse_guess_chosen == 0
