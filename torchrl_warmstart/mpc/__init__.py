"""MPC solvers (COBYLA; MPPI later), their costs and the classical warm starts."""
from __future__ import annotations

from torchrl_warmstart.mpc.cobyla import (COBYLA_BACKENDS, CobylaSolver, SolverDivergedError,
                                          available_backends)
from torchrl_warmstart.mpc.blocking import MoveBlocking
from torchrl_warmstart.mpc.costs import (CostWeights, PathTrackingCost, PathTrackingObjective,
                                         path_tracking_cost)
from torchrl_warmstart.mpc.objective import Objective
from torchrl_warmstart.mpc.problem import PathTrackingQuery
from torchrl_warmstart.mpc.solver import GuessSanitizer, SolveResult, SolveStatus, Solver
from torchrl_warmstart.mpc.stop import (CostBelow, NoStop, QualityAndCost, QualityBelow, StopRule,
                                        make_stop_rule)
from torchrl_warmstart.mpc.warmstart import (PreviousSolutionWarmStart, ZerosWarmStart,
                                             shift_solution)

__all__ = [
    "COBYLA_BACKENDS",
    "CobylaSolver",
    "CostBelow",
    "CostWeights",
    "GuessSanitizer",
    "MoveBlocking",
    "NoStop",
    "Objective",
    "PathTrackingCost",
    "PathTrackingObjective",
    "PathTrackingQuery",
    "PreviousSolutionWarmStart",
    "QualityAndCost",
    "QualityBelow",
    "SolveResult",
    "SolveStatus",
    "Solver",
    "SolverDivergedError",
    "StopRule",
    "ZerosWarmStart",
    "available_backends",
    "make_stop_rule",
    "path_tracking_cost",
    "shift_solution",
]
