"""``python -m torchrl_warmstart.maps {generate,list,show NAME}``: the navigation-map command line.

The maps themselves live in :mod:`torchrl_warmstart.problems.navigation.maps`.
"""
from __future__ import annotations

import sys

from torchrl_warmstart.problems.navigation.maps.__main__ import build_parser, main

__all__ = ["build_parser", "main"]

if __name__ == "__main__":
    sys.exit(main())
