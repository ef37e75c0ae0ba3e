"""The kinematic bicycle both vehicle problems share: its dynamics and the plant base.

:mod:`~torchrl_warmstart.problems.vehicle.dynamics` (numba and torch steps/rollouts) and
:mod:`~torchrl_warmstart.problems.vehicle.plant` (:class:`BicyclePlant`, the base of the
path-tracking and navigation plants).
"""
from __future__ import annotations

from torchrl_warmstart.problems.vehicle.dynamics import BicycleParams

__all__ = ["BicycleParams"]
