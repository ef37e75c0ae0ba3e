"""Navigation (Domain B): MPPI on obstacle maps.

Everything of the domain, one concept a module: ``maps/`` (the scenes), ``query``,
``cost`` (the navigation cost), ``model`` (the MPPI model), ``quality``, ``env`` (the
plant), ``problem`` (the :class:`NavigationProblem`) and ``figures``.
"""
from __future__ import annotations

from torchrl_warmstart.infra.lazy import lazy_package

__all__ = ["NavigationProblem"]

#: imported on first use (the maps' command line needs neither torch nor the problem)
lazy_package(__name__,
             {"NavigationProblem": "torchrl_warmstart.problems.navigation.problem"})
