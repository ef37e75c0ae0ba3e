"""Path tracking (Domain A): COBYLA MPC on race tracks.

Everything of the domain, one concept a module: ``tracks/`` (the scenes), ``query``
(what one solve needs), ``cost`` (the compiled kernel, its objective and torch twin),
``env`` (the plant), ``calibration`` (stop thresholds), ``problem`` (the
:class:`PathTrackingProblem`), ``plots`` and ``figures``.
"""
from __future__ import annotations

from torchrl_warmstart.problems.path_tracking.problem import PathTrackingProblem

__all__ = ["PathTrackingProblem"]
