"""Issue 21 case 6: ``evaluate n_jobs=2`` workers die with their parent (kill -9 leaves no
loky worker nor resource tracker behind), as the expert data workers already do."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.learning.test_expert_processes import _alive, _children

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_kill_9_of_evaluate_takes_its_workers_with_it(tmp_path):
    # the paper's 25 x 2 COBYLA at cap 400 on three tracks: the workers stay busy for minutes
    cmd = [sys.executable, "-m", "torchrl_warmstart.evaluate", "n_jobs=2", "progress_bar=false",
           "tracks=[generated_0,generated_1,generated_2]", "methods=[zeros]", "caps=[400]",
           "seeds=[0]", "solver.blocking=null", "~solver/stop",
           f"output_dir={tmp_path / 'eval'}"]
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    parent = subprocess.Popen(cmd, env=env, cwd=tmp_path, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    everything: set[int] = set()
    try:
        workers: set[int] = set()
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and parent.poll() is None:
            workers = {p for p in _children(parent.pid)
                       if b"loky" in Path(f"/proc/{p}/cmdline").read_bytes()}
            if len(workers) >= 2:
                break
            time.sleep(0.2)
        assert len(workers) >= 2, "evaluate never started its two workers"
        time.sleep(1.0)  # into their laps
        everything = _children(parent.pid)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(p) for p in everything):
            time.sleep(0.1)
        left = sorted(p for p in everything if _alive(p))
        assert not left, f"processes survived their parent: {left}"
    finally:
        if parent.poll() is None:
            parent.kill()
        for p in everything | _children(parent.pid):  # never leave the machine orphans
            if _alive(p):
                os.kill(p, signal.SIGKILL)
