"""``python -m torchrl_warmstart``: prints every command and what it does."""
from __future__ import annotations

import sys

from torchrl_warmstart.cli import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
