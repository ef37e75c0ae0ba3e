"""Pendulum swing-up: the small "bring your own problem" example on the generic MPPI.

``model`` (dynamics + cost, the MPPI model), ``env`` (the plant), ``problem`` (the
:class:`PendulumProblem`).
"""
from __future__ import annotations

from torchrl_warmstart.problems.pendulum.problem import PendulumProblem

__all__ = ["PendulumProblem"]
