"""The :class:`Problem` interface: everything that differs between MPC domains.

A problem is two halves, one module each:

=====================  ===================================  ================================
half                   required                             optional (generic default)
=====================  ===================================  ================================
ProblemDefinition      ``scene_names``, ``load_scene``,     ``validate``, ``num_starts``,
(defines the MPC       ``make_solver``, ``make_expert``,    ``begin_episode``,
problem: config,       ``make_plant``; ``success_key`` /    ``controller_episode``,
scenes, plant,         ``failure_key``, ``control_names``   ``expert_entries``,
solver, expert,                                             ``query_codec``, ``plan_cost``,
episodes)                                                   ``plan_queries``,
                                                            ``default_reward_mode``,
                                                            ``tracking_key``
ProblemReporting       ``records``, ``summarize``;          ``aggregate``, ``eval_metrics``,
(reports it: records,  ``record_fields``                    ``log_line``, ``step_metrics``,
summary rows, report                                        ``episode_meta``,
spec, figures)                                              ``episode_figures``,
                                                            ``report_spec``
=====================  ===================================  ================================

(:class:`~torchrl_warmstart.problems.definition.ProblemDefinition` in
``problems/definition.py``, :class:`~torchrl_warmstart.problems.reporting.ProblemReporting`
in ``problems/reporting.py``.) :class:`Problem` is both, and is what a domain subclasses.
What runs MPC (the MPC transform, the episode runner, expert data, fine-tuning) drives
episodes with the definition's methods and keeps what happened with the reporting half's
:meth:`~.reporting.ProblemReporting.records`; what reports (evaluation rows, the report,
its verdict) reads the reporting half, and the report reaches a problem's figures only
through its :class:`ReportSpec`. So a new domain is a module of your own, found from its
config (``env.name=my_module:MyProblem``, see :mod:`torchrl_warmstart.problems.registry`),
with no edit to the library (``docs/bring_your_own_problem.md``; ``examples/point_mass/``
is a complete one).

A problem is built from plain config dicts (the ``env``, ``solver`` and ``expert``
groups) and pickles cheaply, so its bound methods serve as env factories in worker
processes.

This module re-exports what the two halves define (:class:`Episode`, :class:`ReportSpec`,
:func:`to_dict`, :func:`check_keys`, ...), so ``from torchrl_warmstart.problems.base
import ...`` finds every name it always did.

Examples:
    >>> issubclass(Problem, ProblemDefinition) and issubclass(Problem, ProblemReporting)
    True
    >>> sorted(Problem.__abstractmethods__)  # doctest: +NORMALIZE_WHITESPACE
    ['load_scene', 'make_expert', 'make_plant', 'make_solver', 'records', 'scene_names',
     'summarize']
"""
from __future__ import annotations

from abc import ABC

from torchrl_warmstart.problems.definition import (ProblemDefinition, check_keys,
                                                   holds_portfolio, to_dict)
from torchrl_warmstart.problems.reporting import (SCENE_COLUMN, Episode, ProblemReporting,
                                                  ReportSpec)

__all__ = ["Problem", "ProblemDefinition", "ProblemReporting", "Episode", "ReportSpec",
           "to_dict", "check_keys", "holds_portfolio", "SCENE_COLUMN"]


class Problem(ProblemDefinition, ProblemReporting, ABC):
    """An MPC domain: scenes, plant, solver, expert, quality (:class:`ProblemDefinition`),
    records, summary and report (:class:`ProblemReporting`).

    Subclasses set the class attributes and implement the abstract methods of both halves;
    everything else has a generic default.

    Class attributes: those of :class:`ProblemDefinition` (name, scene word, quality unit,
    outcome keys, solver groups, reward, controls) and of :class:`ProblemReporting`
    (record fields, records folder, report layout); each is documented once, there.

    Args:
        env: the ``env`` group (its ``name`` selects the problem).
        solver: the ``solver`` group.
        expert: the ``expert`` group (the expert of Algorithm 1 and the DAgger labeller).

    Examples:
        >>> from torchrl_warmstart.problems import make_problem
        >>> from torchrl_warmstart.infra.config_files import load_group
        >>> p = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"),
        ...                  load_group("expert", "cobyla"))
        >>> p.name, p.make_solver(budget=50).max_evals
        ('path_tracking', 50)
    """
