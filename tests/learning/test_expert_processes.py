"""Expert data and processes: workers die with their parent, complete data is read-only
safe, and one collection at a time writes into a directory."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from torchrl_warmstart.learning import expert as expert_mod
from torchrl_warmstart.learning.expert import (COLLECTION, MANIFEST, collect_expert_data,
                                               load_expert_data)
from torchrl_warmstart.infra.locking import DirectoryLock, DirectoryLockedError

REPO = Path(__file__).resolve().parents[2]
EXPERT = dict(track_names=["generated_0"], num_pairs=40, shard_size=20,
              seed=2, progress_bar=False)


def _cfgs():
    """The problem whose expert collects (a small cap: a few seconds per shard)."""
    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.problems import make_problem

    return (make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"),
                         {"max_evals": 20, "stop": None}),)


def _children(pid: int) -> set[int]:
    """Every live descendant of ``pid`` (from /proc)."""
    parent_of = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            parent_of[int(d.name)] = int(fields[1])
    out, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, pp in parent_of.items() if pp in frontier} - out
        out |= frontier
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")  # a zombie has exited (nobody reaped it yet)


@pytest.fixture(scope="module")
def complete_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("procs") / "data"
    collect_expert_data(*_cfgs(), out_dir=out, **EXPERT)
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_kill_9_of_the_parent_takes_its_two_workers_with_it(tmp_path):
    script = textwrap.dedent(f"""
        from torchrl_warmstart.config import load_group
        from torchrl_warmstart.learning.expert import collect_expert_data
        from torchrl_warmstart.problems import make_problem
        solver = load_group("solver", "cobyla")
        solver.blocking = None  # the paper's 25 x 2 expert: slow shards, workers stay busy
        p = make_problem(load_group("env", "f1tenth"), solver,
                         {{"max_evals": 400, "stop": None}})
        collect_expert_data(p, ["generated_0"], num_pairs=4000, shard_size=500,
                            out_dir={str(tmp_path / 'data')!r}, seed=0,
                            n_workers=2, progress_bar=False)
    """)
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    parent = subprocess.Popen([sys.executable, "-c", script], env=env, cwd=tmp_path)
    everything: set[int] = set()
    try:
        workers: set[int] = set()
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and parent.poll() is None:
            workers = {p for p in _children(parent.pid)
                       if b"loky" in Path(f"/proc/{p}/cmdline").read_bytes()}
            if len(workers) >= 2:
                break
            time.sleep(0.2)
        assert len(workers) >= 2, "the collection never started its two workers"
        time.sleep(1.0)  # let them get into their shards
        everything = _children(parent.pid)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(10)
        deadline = time.monotonic() + 5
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
    # what the killed run left resumes into the same data as ever (no manifest yet)
    assert not (tmp_path / "data" / MANIFEST).exists()
    assert (tmp_path / "data" / COLLECTION).is_file()


def test_complete_data_on_a_read_only_directory_loads_and_is_not_rewritten(complete_data,
                                                                          tmp_path, monkeypatch):
    before = {p.name: p.stat().st_mtime_ns for p in complete_data.iterdir()}
    writes = []
    real_write = expert_mod.atomic_write
    monkeypatch.setattr(expert_mod, "atomic_write",
                        lambda path, fn: writes.append(path) or real_write(path, fn))
    os.chmod(complete_data, 0o555)
    try:
        ro = os.geteuid() != 0  # root writes through chmod -w: then writes must be absent anyway
        if ro:
            with pytest.raises(PermissionError):
                (complete_data / "probe").write_text("x")
        out = collect_expert_data(*_cfgs(), out_dir=complete_data, **EXPERT)
        assert len(load_expert_data(out)) == 40
    finally:
        os.chmod(complete_data, 0o755)
    assert writes == []
    assert {p.name: p.stat().st_mtime_ns for p in complete_data.iterdir()} == before


def test_incomplete_data_on_a_read_only_directory_says_so(complete_data, tmp_path, monkeypatch):
    import shutil

    part = tmp_path / "part"
    shutil.copytree(complete_data, part)
    (part / "shard_00001.pt").unlink()

    def read_only(*args, **kwargs):
        raise PermissionError(13, "Read-only file system")

    monkeypatch.setattr(DirectoryLock, "acquire", read_only)  # as on a read-only mount
    with pytest.raises(PermissionError, match="not writable.*another out_dir"):
        collect_expert_data(*_cfgs(), out_dir=part, **EXPERT)


def test_a_second_collection_refuses_or_waits_for_the_lock(complete_data, tmp_path):
    import shutil

    busy = tmp_path / "busy"
    shutil.copytree(complete_data, busy)
    (busy / MANIFEST).unlink()  # needs (re)writing: must take the lock
    holder = DirectoryLock(busy, expert_mod.LOCK_FILE, what="test").acquire()
    try:
        with pytest.raises(DirectoryLockedError, match=rf"pid {os.getpid()}.*expert data"):
            collect_expert_data(*_cfgs(), out_dir=busy, lock_timeout_s=0, **EXPERT)
        assert not (busy / MANIFEST).exists()
        threading.Timer(1.0, holder.release).start()
        t0 = time.monotonic()
        collect_expert_data(*_cfgs(), out_dir=busy, **EXPERT)  # waits, then finishes
        assert time.monotonic() - t0 >= 0.9
    finally:
        holder.release()
    assert len(load_expert_data(busy)) == 40 and not (busy / COLLECTION).exists()


def test_unfinished_collection_is_reported_by_the_loader(tmp_path):
    out = tmp_path / "unfinished"
    out.mkdir()
    (out / COLLECTION).write_text('{"config": {}}')
    with pytest.raises(FileNotFoundError, match="has not finished.*same arguments"):
        load_expert_data(out)
