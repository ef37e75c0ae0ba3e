"""Quality of a navigation initial guess without solving: its plan's obstacle + border cost.

The navigation counterpart of the accumulated ``|xte|`` the DAgger gate computes for
path tracking: the guess is rolled through the MPPI solver's noise-free model from the
query's state and the unweighted obstacle and border terms of
:func:`~torchrl_warmstart.problems.navigation.cost.navigation_cost_terms` are summed over the
horizon, the same measure as :attr:`SolveResult.quality
<torchrl_warmstart.mpc.solver.SolveResult.quality>` of an MPPI solve. It is 0 for a plan
that keeps the vehicle disc beyond every margin, below 1 per step in the margin zones,
and at least ``weights.collision`` (100) per step in contact.
"""
from __future__ import annotations

import numpy as np

from torchrl_warmstart.mpc.solver import Solver
from torchrl_warmstart.problems.navigation.query import NavigationQuery

__all__ = ["mppi_plan_quality"]


def mppi_plan_quality(solver: Solver, query: NavigationQuery, guess: np.ndarray) -> float:
    """Unweighted accumulated obstacle + border cost of the plan of ``guess`` (``(H, 2)``).

    A thin wrapper over ``solver.evaluate_plan(query, guess)[1]``: non-finite guess
    entries count as 0 and out-of-bound ones are clipped, as the solver does (without
    its logged warning: a poor guess is what this function is for).

    Raises:
        SolverDivergedError: if the query's state is not finite.

    Examples:
        >>> from torchrl_warmstart.problems.navigation.maps import get_map
        >>> from torchrl_warmstart.problems.navigation.model import navigation_mppi
        >>> m = get_map("straight_0")
        >>> q = NavigationQuery.from_map(m, m.spawn_states(v0=0.0)[0])
        >>> mppi_plan_quality(navigation_mppi(), q, np.zeros((25, 2)))  # standing still, clear
        0.0
    """
    return solver.evaluate_plan(query, guess)[1]
