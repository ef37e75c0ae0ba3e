"""Path tracking (Domain A): COBYLA MPC on race tracks.

Everything of the domain, one concept a module: ``tracks/`` (the scenes), ``query``
(what one solve needs), ``cost`` (the compiled kernel, its objective and torch twin),
``env`` (the plant), ``calibration`` (stop thresholds), ``problem`` (the
:class:`PathTrackingProblem`), ``plots`` and ``figures``.
"""
from __future__ import annotations

from torchrl_warmstart.infra.lazy import lazy_package

__all__ = ["PathTrackingProblem"]

#: imported on first use (the tracks need neither torch nor the problem)
lazy_package(__name__,
             {"PathTrackingProblem": "torchrl_warmstart.problems.path_tracking.problem"})
