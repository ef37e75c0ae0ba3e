"""MPC problems (domains) behind one interface, and their registry.

- :class:`Problem`: what a domain provides (scenes, plant, solver, expert, quality,
  records, report);
- :func:`make_problem` / :func:`register_problem`: the registry (``env.name`` -> class);
- :class:`PathTrackingProblem` (COBYLA on race tracks), :class:`NavigationProblem`
  (MPPI on obstacle maps), :class:`PendulumProblem` (the "bring your own problem" example).
"""
from __future__ import annotations

from torchrl_warmstart.problems.base import Episode, Problem, ReportSpec
from torchrl_warmstart.problems.registry import (available_problems, get_problem_class,
                                                 make_problem, problem_of_config,
                                                 register_problem)

__all__ = ["Problem", "Episode", "ReportSpec", "make_problem", "register_problem",
           "get_problem_class", "available_problems", "problem_of_config"]
