"""``python -m torchrl_warmstart.tracks {download,list,generate}``: the race-track command line.

The tracks themselves live in :mod:`torchrl_warmstart.problems.path_tracking.tracks`.
"""
from __future__ import annotations

import sys

from torchrl_warmstart.problems.path_tracking.tracks.__main__ import build_parser, main

__all__ = ["build_parser", "main"]

if __name__ == "__main__":
    sys.exit(main())
