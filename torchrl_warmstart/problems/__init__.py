"""MPC problems (domains) behind one interface, and their registry.

- :class:`Problem`: what a domain provides, in two halves: :class:`ProblemDefinition`
  (scenes, plant, solver, expert, episodes: what runs MPC calls) and
  :class:`ProblemReporting` (records, summary rows, report spec: what reports calls);
- :func:`make_problem` / :func:`register_problem`: the registry (``env.name`` -> class);
- :class:`PathTrackingProblem` (COBYLA on race tracks), :class:`NavigationProblem`
  (MPPI on obstacle maps), :class:`PendulumProblem` (the "bring your own problem" example).
"""
from __future__ import annotations

from torchrl_warmstart.infra.lazy import lazy_package

#: public name -> its module (imported on first use: ``problems.base`` imports torch and
#: TorchRL, which ``python -m torchrl_warmstart.tracks --help`` never needs)
_PUBLIC = {
    "Problem": "torchrl_warmstart.problems.base",
    "ProblemDefinition": "torchrl_warmstart.problems.definition",
    "ProblemReporting": "torchrl_warmstart.problems.reporting",
    "Episode": "torchrl_warmstart.problems.reporting",
    "ReportSpec": "torchrl_warmstart.problems.reporting",
    "make_problem": "torchrl_warmstart.problems.registry",
    "register_problem": "torchrl_warmstart.problems.registry",
    "get_problem_class": "torchrl_warmstart.problems.registry",
    "available_problems": "torchrl_warmstart.problems.registry",
    "problem_of_config": "torchrl_warmstart.problems.registry",
}

__all__ = ["Problem", "ProblemDefinition", "ProblemReporting", "Episode", "ReportSpec",
           "make_problem", "register_problem", "get_problem_class", "available_problems",
           "problem_of_config"]

lazy_package(__name__, _PUBLIC)
