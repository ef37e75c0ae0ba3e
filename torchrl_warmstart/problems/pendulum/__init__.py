"""Pendulum swing-up: the small MPPI problem, written on the state-space base."""
from __future__ import annotations

from torchrl_warmstart.problems.pendulum.problem import PendulumProblem

__all__ = ["PendulumProblem"]
