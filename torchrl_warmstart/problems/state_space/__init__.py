"""State-space problems from callables (``step``, ``running_cost``, ...) for MPPI and COBYLA.

:class:`StateSpaceProblem` is the base; :mod:`.ops` the math the callables use so that
one definition runs in torch (MPPI, the plan cost), numpy (the plant) and numba
(COBYLA's objective).
"""
from __future__ import annotations

from torchrl_warmstart.problems.state_space import ops
from torchrl_warmstart.problems.state_space.model import Scene, StateSpaceQuery
from torchrl_warmstart.problems.state_space.problem import StateSpaceProblem

__all__ = ["StateSpaceProblem", "Scene", "StateSpaceQuery", "ops"]
