"""Learned warm starts for Model Predictive Control, as a TorchRL extension.

The package, by layer (each imports only the layers below it):

- entry points: ``train``, ``evaluate``, ``frontier``, ``reproduce``, ``export``,
  ``calibrate`` (Hydra), with their builders in :mod:`torchrl_warmstart.config`;
- :mod:`~torchrl_warmstart.report`: tables, Wilcoxon tests, figures;
- :mod:`~torchrl_warmstart.learning`: policy, expert data, BC, DDPG + DAgger fine-tuning;
- :mod:`~torchrl_warmstart.problems`: the :class:`Problem` interface (its two halves,
  :class:`ProblemDefinition` and :class:`ProblemReporting`), its registry, the episode
  runner, and one package per problem (``path_tracking``, ``navigation``, ``pendulum``);
- :mod:`~torchrl_warmstart.envs`: the MPC transform and the DAgger gate (generic);
- :mod:`~torchrl_warmstart.mpc`: solvers (COBYLA, MPPI), stop rules, warm starts (generic);
- :mod:`~torchrl_warmstart.infra`: executors, locking, loggers, atomic io, run info, errors.

Importing the package is cheap: the public names below are imported on first use.

Examples:
    >>> import torchrl_warmstart as tw
    >>> tw.__version__
    '0.1.0'
    >>> tw.make_problem.__module__
    'torchrl_warmstart.problems.registry'
"""
from __future__ import annotations

import importlib

from torchrl_warmstart.infra.simd import pin_numpy_simd

pin_numpy_simd()  # before numpy is imported: the same counts on AVX2 and AVX-512 CPUs

__version__ = "0.1.0"

#: public name -> the module that defines it (imported on first attribute access)
_PUBLIC = {
    # problems
    "Problem": "torchrl_warmstart.problems.base",
    "ProblemDefinition": "torchrl_warmstart.problems.definition",
    "ProblemReporting": "torchrl_warmstart.problems.reporting",
    "Episode": "torchrl_warmstart.problems.reporting",
    "ReportSpec": "torchrl_warmstart.problems.reporting",
    "make_problem": "torchrl_warmstart.problems.registry",
    "register_problem": "torchrl_warmstart.problems.registry",
    "get_problem_class": "torchrl_warmstart.problems.registry",
    "available_problems": "torchrl_warmstart.problems.registry",
    "run_episode": "torchrl_warmstart.problems.runner",
    # solvers
    "Solver": "torchrl_warmstart.mpc.solver",
    "SolveResult": "torchrl_warmstart.mpc.solver",
    "SolveStatus": "torchrl_warmstart.mpc.solver",
    "Objective": "torchrl_warmstart.mpc.objective",
    "CobylaSolver": "torchrl_warmstart.mpc.cobyla",
    "MPPISolver": "torchrl_warmstart.mpc.mppi",
    "MPPIModel": "torchrl_warmstart.mpc.mppi",
    "FunctionalMPPIModel": "torchrl_warmstart.mpc.mppi",
    "MoveBlocking": "torchrl_warmstart.mpc.blocking",
    "PortfolioSolver": "torchrl_warmstart.mpc.portfolio",
    "with_portfolio": "torchrl_warmstart.mpc.portfolio",
    "make_stop_rule": "torchrl_warmstart.mpc.stop",
    "ZerosWarmStart": "torchrl_warmstart.mpc.warmstart",
    "PreviousSolutionWarmStart": "torchrl_warmstart.mpc.warmstart",
    # TorchRL pieces
    "MPCTransform": "torchrl_warmstart.envs.mpc_transform",
    "DAggerGate": "torchrl_warmstart.envs.dagger_gate",
    # learning
    "WarmStartMLP": "torchrl_warmstart.learning.policy",
    "make_policy": "torchrl_warmstart.learning.policy",
    "collect_expert_data": "torchrl_warmstart.learning.expert",
    "train_bc": "torchrl_warmstart.learning.bc",
    "DAggerDDPGLoss": "torchrl_warmstart.learning.dagger",
    "finetune": "torchrl_warmstart.learning.finetune",
    "load_policy": "torchrl_warmstart.learning.checkpoint",
    "save_checkpoint": "torchrl_warmstart.learning.checkpoint",
    # infrastructure
    "ConfigError": "torchrl_warmstart.infra.errors",
    "get_logger": "torchrl_warmstart.infra.logging",
}

__all__ = ["__version__", *sorted(_PUBLIC)]


def __getattr__(name: str):
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'torchrl_warmstart' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))
