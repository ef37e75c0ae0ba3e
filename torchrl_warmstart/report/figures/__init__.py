"""The paper's figures (PNG) from finished run directories.

Every function writes one PNG atomically and returns its path; matplotlib is imported
lazily (Agg backend). :func:`make_figures` discovers what it can from a list of run
directories and writes every applicable figure:

- ``tracks_overview.png``: every track of the path-tracking runs (train / zero-shot);
- ``<track>_segment_cap<K>.png``: driven paths of every method on the tightest corner
  of the segment track (default the Nuerburgring), training seed 0;
- ``evals_hist_cap<K>.png``: cost evaluations per solve for each warm start, pooled
  over every track and seed of the path-tracking runs;
- ``nav_<map>.png``: each evaluated navigation map with every method's path from
  spawn 0, seed 0 (``nav_<map>_cap<K>.png`` when several caps were evaluated);
- ``nav_maps_overview.png``: every navigation map of the runs' configs;
- ``training_curves_<exp>.png``: the training scalars of every run, per experiment.

When the runs span several experiments, the per-experiment figures other than the
training curves get a ``_<exp>`` suffix. The learned warm start of a training run
(records ``learned_*``) is named after the run's ablation (``full``, ``no_bc``, ...);
baselines keep their names. A missing run, record or track is logged as a warning and
skipped.

The package, one concept a module:

- :mod:`~torchrl_warmstart.infra.plotting`: resolution, colours and order of the
  warm starts, record CSV reading, atomic PNG writing;
- each problem's figures, named by its ``report_spec()``: e.g.
  :mod:`~torchrl_warmstart.problems.path_tracking.figures` (track overview, segment paths and
  the tightest corner, evaluation histograms) drawn from run directories by
  :mod:`~torchrl_warmstart.problems.path_tracking.run_figures`, and
  :mod:`~torchrl_warmstart.problems.navigation.figures` (maps and paths) by
  :mod:`~torchrl_warmstart.problems.navigation.run_figures` (this package imports no domain);
- :mod:`~torchrl_warmstart.report.figures.training`: training curves;
- :mod:`~torchrl_warmstart.report.figures.discover`: run discovery and
  :func:`make_figures` (which calls the functions the problems' report specs name).

Examples:
    >>> from torchrl_warmstart.report.figures import make_figures
    >>> written = make_figures(["runs/f1_cobyla/full/seed0"], "/tmp/figs")  # doctest: +SKIP
"""
from __future__ import annotations

from torchrl_warmstart.infra.plotting import DPI, METHOD_ORDER, method_color, read_records
from torchrl_warmstart.report.figures.discover import make_figures
from torchrl_warmstart.report.figures.training import DEFAULT_TRAIN_METRICS, training_curves

__all__ = [
    "DPI",
    "METHOD_ORDER",
    "DEFAULT_TRAIN_METRICS",
    "read_records",
    "method_color",
    "training_curves",
    "make_figures",
]
