"""Reports of finished runs: a table per problem (from its report spec), comparisons with
paired Wilcoxon tests, and figures. Command line: ``python -m torchrl_warmstart.report RUN_DIR...``.

What the report reads of a problem is its reporting half
(:class:`~torchrl_warmstart.problems.ProblemReporting`; besides, only the default scene
splits, through the registry): the rows it wrote and its
:class:`~torchrl_warmstart.problems.ReportSpec`, whose ``figures`` / ``overview`` name the
figure functions. This package imports no problem package and not the defining half
(``tests/test_layers.py``).
"""
from __future__ import annotations

from torchrl_warmstart.infra.lazy import lazy_package

#: public name -> its module, imported on first use (``python -m
#: torchrl_warmstart.report --help`` needs none of them)
_PUBLIC = {
    "build_parser": "torchrl_warmstart.report.cli",
    "build_report": "torchrl_warmstart.report.cli",
    "find_run_dirs": "torchrl_warmstart.report.cli",
    "main": "torchrl_warmstart.report.cli",
    "collect_rows": "torchrl_warmstart.report.rows",
    "domain_of": "torchrl_warmstart.report.rows",
    "run_splits": "torchrl_warmstart.report.rows",
    "compare": "torchrl_warmstart.report.tables",
    "comparisons": "torchrl_warmstart.report.tables",
    "episode_table": "torchrl_warmstart.report.tables",
    "markdown": "torchrl_warmstart.report.tables",
    "spec_table": "torchrl_warmstart.report.tables",
}

__all__ = ["build_parser", "build_report", "find_run_dirs", "main", "collect_rows", "domain_of", "run_splits",
           "episode_table", "spec_table", "compare", "comparisons", "markdown"]

lazy_package(__name__, _PUBLIC)
