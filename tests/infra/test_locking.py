"""The run-directory lock: a second process is refused with the holder's pid."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from torchrl_warmstart.infra.locking import RunLock, RunLockedError, acquire_run_lock

REPO = Path(__file__).resolve().parents[2]

_HOLD = """
import sys, time
from torchrl_warmstart.infra.locking import acquire_run_lock
acquire_run_lock(sys.argv[1])
print("locked", flush=True)
time.sleep(60)
"""


def test_a_second_process_is_refused_naming_the_holder_and_a_kill_releases(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, str(tmp_path)], env=env,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(RunLockedError, match=f"pid {holder.pid}") as err:
            RunLock(tmp_path)
        assert str(tmp_path) in str(err.value)
    finally:
        holder.kill()  # kill -9: the kernel drops the flock
        holder.wait()
    with RunLock(tmp_path) as lock:
        assert lock.held


def test_the_lock_is_reentrant_within_a_process_and_released_on_exit(tmp_path):
    lock = acquire_run_lock(tmp_path)
    assert acquire_run_lock(tmp_path) is lock
    with pytest.raises(RunLockedError):  # another open file description is refused
        RunLock(tmp_path)
    lock.release()
    assert not lock.held
    acquire_run_lock(tmp_path).release()
