"""Issue 29 item 9: Ctrl-C stops a command with one line saying how to continue (exit 130),
never a traceback; in a multirun, every refused job's error is printed (item 5)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from torchrl_warmstart.infra.cli import INTERRUPT_EXIT, interrupt_of
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.infra.run_dirs import cli_errors

REPO = Path(__file__).resolve().parents[1]


def _start(*args):
    """A CLI in its own process with Ctrl-C at its default (a shell's background job
    would inherit SIGINT ignored)."""
    return subprocess.Popen([sys.executable, "-m", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=REPO,
                            env=dict(os.environ, PYTHONPATH=str(REPO)),
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _wait_for(path: Path, proc, timeout=300):
    t0 = time.monotonic()
    while not path.exists():
        if proc.poll() is not None:
            pytest.fail(f"finished before {path} appeared: {proc.communicate()[1][-2000:]}")
        if time.monotonic() - t0 > timeout:
            proc.kill()
            pytest.fail(f"{path} did not appear in {timeout} s")
        time.sleep(0.2)


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}").exists() and "Z" not in \
        Path(f"/proc/{pid}/stat").read_text().split()[2]


def _interrupted_line(proc, *needles):
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == INTERRUPT_EXIT, err[-3000:]
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err[-3000:]
    lines = [ln for ln in err.splitlines() if ln.startswith("interrupted")]
    assert len(lines) == 1, err[-3000:]
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


# ----------------------------------------------------------------------------- unit
def test_an_interrupt_turned_into_another_error_is_still_an_interrupt(capsys):
    @cli_errors(resume="rerun with resume=true", where=lambda cfg: "/runs/x")
    def task(cfg):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:  # a library's clean-up failing on the way out
            raise RuntimeError("Converting a tensordict to boolean value is not permitted")

    with pytest.raises(SystemExit) as info:
        task(None)
    assert info.value.code == INTERRUPT_EXIT
    err = capsys.readouterr().err
    assert err == ("interrupted (Ctrl-C): /runs/x keeps what was finished; rerun with "
                   "resume=true\n")
    assert interrupt_of(RuntimeError("x")) is None


def test_a_bug_still_has_its_traceback_and_a_refusal_its_line(capsys):
    @cli_errors
    def bug(cfg):
        raise IndexError("pop from empty list")

    with pytest.raises(IndexError):
        bug(None)

    @cli_errors
    def refused(cfg):
        raise ConfigError("x=1 must be 2")

    with pytest.raises(SystemExit) as info:
        refused(None)
    assert info.value.code == 2 and capsys.readouterr().err == "error: x=1 must be 2\n"


# ----------------------------------------------------------------------------- subprocess + SIGINT
def test_ctrl_c_during_fine_tuning_is_one_line_naming_resume(tmp_path):
    run = tmp_path / "run"
    proc = _start("torchrl_warmstart.train", "+exp=smoke", "ablation.name=interrupt",
                  "ablation.bc=false", "collector.total_frames=100000",
                  "collector.frames_per_batch=20", "collector.checkpoint_every=5",
                  "collector.critic_warmup_frames=20", "progress_bar=false",
                  f"hydra.run.dir={run}", f"data.dir={tmp_path / 'data'}")
    _wait_for(run / "finetune_state.pt", proc)  # fine-tuning is under way
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _interrupted_line(proc, str(run), "resume=true")
    assert (run / "finetune_state.pt").is_file()  # what resume=true continues from


def test_ctrl_c_during_a_parallel_evaluation_stops_the_workers_too(tmp_path):
    out = tmp_path / "out"
    proc = _start("torchrl_warmstart.evaluate", "n_jobs=2", "tracks=[generated_0,generated_1]",
                  "caps=[60]", "seeds=[0,1]", "progress_bar=false", f"output_dir={out}")
    _wait_for(out / ".hydra", proc)  # accepted: the episodes start now
    time.sleep(3.0)
    workers = _children(proc.pid)
    proc.send_signal(signal.SIGINT)
    _interrupted_line(proc, str(out), "rerun the same command")
    time.sleep(1.0)
    assert workers and not [w for w in workers if _alive(w)]


# ----------------------------------------------------------------------------- multirun (item 5)
def test_a_multirun_prints_the_error_of_every_failing_job(tmp_path):
    res = subprocess.run([sys.executable, "-m", "torchrl_warmstart.evaluate", "-m",
                          "caps=[1.5],[20],[2.5]", "tracks=[generated_0]", "seeds=[0]",
                          "max_steps=2", "progress_bar=false", f"hydra.sweep.dir={tmp_path}"],
                         capture_output=True, text=True, cwd=REPO, timeout=300,
                         env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr[-3000:]
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 3, res.stderr[-3000:]
    assert "job #0 (caps=[1.5]" in errors[0] and "job #2 (caps=[2.5]" in errors[1]
    assert "2 job(s) of the multirun failed" in errors[2]
    assert (tmp_path / "1" / "summary.json").is_file()  # the good job between them ran
