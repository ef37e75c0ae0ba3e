#!/usr/bin/env bash
# One-time set-up on a fresh machine: a virtual environment with pinned CPU packages,
# the package itself (editable), and the ten F1TENTH race tracks in the user cache.
# Safe to re-run: every step is skipped when already done.
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip >/dev/null 2>&1 || true
# torch first, exactly pinned: an unpinned torch would pull a multi-GB CUDA build.
.venv/bin/python -m pip install -q -c constraints.txt torch
.venv/bin/python -m pip install -q -c constraints.txt -e ".[loggers,test,nlopt,bench,ray,slurm,export]"
# Tracks: fetch from the pinned upstream commit (checksums verified); offline machines
# with the reference copy beside the checkout install from it instead (same checksums).
if ! .venv/bin/python -m torchrl_warmstart.tracks download >/dev/null 2>&1; then
  if [ -d ../shared/tracks/f1tenth ]; then
    .venv/bin/python -m torchrl_warmstart.tracks download \
      --url "file://$(cd ../shared/tracks/f1tenth && pwd)/{track}_centerline.csv"
  else
    echo "warning: could not download the race tracks (offline?); see docs/guide.md "Tracks"" >&2
  fi
fi
echo "setup done (.venv ready, tracks installed). Next, for example:"
echo "  .venv/bin/python -m torchrl_warmstart.train +exp=smoke      # the whole pipeline on generated tracks"
echo "  .venv/bin/python -m torchrl_warmstart.train --help          # what it does, examples, options"
