"""Reports of finished runs: a table per problem (from its report spec), comparisons with
paired Wilcoxon tests, and figures. Command line: ``python -m torchrl_warmstart.report RUN_DIR...``.
"""
from __future__ import annotations

from torchrl_warmstart.report.cli import build_report, find_run_dirs, main
from torchrl_warmstart.report.rows import collect_rows, domain_of, run_splits
from torchrl_warmstart.report.tables import (compare, comparisons, episode_table, markdown,
                                             spec_table)

__all__ = ["build_report", "find_run_dirs", "main", "collect_rows", "domain_of", "run_splits",
           "episode_table", "spec_table", "compare", "comparisons", "markdown"]
