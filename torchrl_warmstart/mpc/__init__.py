"""MPC solvers (generic COBYLA and MPPI), stop rules, portfolio starts, the warm-start registry.

The solvers know nothing of TorchRL nor of any domain: COBYLA minimizes an objective
``z -> (cost, quality)``, MPPI samples an :class:`MPPIModel`; the problem-specific
models (path-tracking cost, navigation model) live in their problem's package.
"""
from __future__ import annotations

from torchrl_warmstart.mpc.blocking import MoveBlocking
from torchrl_warmstart.mpc.cobyla import COBYLA_BACKENDS, CobylaSolver, available_backends
from torchrl_warmstart.mpc.controller import ControllerIO, WarmStartedMPC
from torchrl_warmstart.mpc.mppi import FunctionalMPPIModel, MPPIModel, MPPISolver
from torchrl_warmstart.mpc.objective import Objective
from torchrl_warmstart.mpc.portfolio import PORTFOLIO_CANDIDATES, PortfolioSolver, with_portfolio
from torchrl_warmstart.mpc.solver import (GuessSanitizer, SolveResult, SolverDivergedError,
                                          SolveStatus, Solver)
from torchrl_warmstart.mpc.stop import (Converge, CostBelow, CostOrConverge, NearTarget, NoStop,
                                        QualityAndCost, QualityBelow, Stall, StopRule,
                                        make_stop_rule)
from torchrl_warmstart.mpc.targeted import StopTargetSolver
from torchrl_warmstart.mpc.warmstart import (WARM_STARTS, WARMSTARTS, PreviousSolutionWarmStart,
                                             WarmStartKind, ZerosWarmStart, reads_previous,
                                             shift_plan, shift_solution)

__all__ = [
    "COBYLA_BACKENDS",
    "PORTFOLIO_CANDIDATES",
    "available_backends",
    "WARM_STARTS",
    "WARMSTARTS",
    "make_stop_rule",
    "reads_previous",
    "shift_plan",
    "shift_solution",
    "with_portfolio",
    "CobylaSolver",
    "ControllerIO",
    "Converge",
    "CostOrConverge",
    "CostBelow",
    "FunctionalMPPIModel",
    "GuessSanitizer",
    "MPPIModel",
    "MPPISolver",
    "MoveBlocking",
    "NearTarget",
    "NoStop",
    "Objective",
    "PortfolioSolver",
    "PreviousSolutionWarmStart",
    "QualityAndCost",
    "QualityBelow",
    "SolveResult",
    "SolveStatus",
    "Solver",
    "SolverDivergedError",
    "Stall",
    "StopRule",
    "StopTargetSolver",
    "WarmStartKind",
    "WarmStartedMPC",
    "ZerosWarmStart",
]
