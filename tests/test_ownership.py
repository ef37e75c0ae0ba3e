"""Issue 29, items 1, 3 and 10: a directory the command did not make is never emptied or
written into, several writers never share one directory, and a replay buffer's scratch
directory is one run's and survives a kill."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from tensordict import TensorDict

from torchrl_warmstart.config import load_group
from torchrl_warmstart.infra.errors import ConfigError

from tests.test_run_dirs import CONF, ENV, REPO, _cli, _train_cfg  # noqa: F401  (shared helpers)


def _one_error_line(res) -> str:
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    lines = [ln for ln in res.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in res.stderr, \
        res.stderr[-2000:]
    return lines[0]


def _eval_cfg(**kw):
    c = {"env": OmegaConf.to_container(load_group("env", "f1tenth")),
         "solver": OmegaConf.to_container(load_group("solver", "cobyla")),
         "tracks": ["generated_0"], "methods": ["zeros"], "caps": [5], "seeds": [0],
         "checkpoint": None, "max_steps": 2, "n_jobs": 1, "progress_bar": False}
    c.update(kw)
    return c


def _user_files(d: Path) -> dict[str, str]:
    files = {"README.md": "mine\n", "src/code.py": "print('mine')\n", "notes.txt": "notes\n"}
    for name, text in files.items():
        (d / name).parent.mkdir(parents=True, exist_ok=True)
        (d / name).write_text(text)
    return files


def _no_work(monkeypatch):
    from torchrl_warmstart import train

    def refuse(*a, **k):
        raise AssertionError("expert data was collected before the refusal")

    monkeypatch.setattr(train, "collect_expert_data", refuse)


# ----------------------------------------------------------------------------- item 1
def test_evaluate_overwrite_in_a_git_repo_deletes_nothing(tmp_path):
    repo = tmp_path / "repo"
    (repo / ".git").mkdir(parents=True)
    (repo / ".git" / "HEAD").write_text("ref: refs/heads/main\n")
    files = _user_files(repo)
    res = _cli("evaluate", "warmstart=zeros", "tracks=[generated_0]", "caps=[5]", "seeds=[0]",
               "max_steps=2", "progress_bar=false", "output_dir=.", "overwrite=true", cwd=repo)
    line = _one_error_line(res)
    assert "git work tree" in line and "choose" in line
    assert (repo / ".git" / "HEAD").is_file()
    assert {n: (repo / n).read_text() for n in files} == files
    assert not (repo / "laps").exists() and not (repo / ".torchrl_warmstart.json").exists()


def test_train_overwrite_of_a_folder_of_user_files_is_refused_before_any_work(tmp_path,
                                                                              monkeypatch):
    from torchrl_warmstart.train import run_training

    mine = tmp_path / "mine"
    files = _user_files(mine)
    _no_work(monkeypatch)
    with pytest.raises(ConfigError, match=r"holds files no torchrl_warmstart command made "
                                          r"\(README\.md, notes\.txt, src\).*nothing was deleted"):
        run_training(_train_cfg(tmp_path, "overwrite=true"), mine)
    assert {n: (mine / n).read_text() for n in files} == files
    assert sorted(p.name for p in mine.iterdir()) == ["README.md", "notes.txt", "src"]


def test_start_over_refuses_a_directory_without_the_marker(tmp_path):
    from torchrl_warmstart.infra.run_dirs import start_over

    (tmp_path / "thesis.tex").write_text("years of work")
    with pytest.raises(ConfigError, match="thesis.tex"):
        start_over(tmp_path)
    assert (tmp_path / "thesis.tex").read_text() == "years of work"


def test_commands_mark_the_directories_they_make_and_overwrite_keeps_working(tmp_path):
    from torchrl_warmstart.evaluate import evaluate
    from torchrl_warmstart.infra.ownership import read_marker

    out = tmp_path / "eval"
    evaluate(_eval_cfg(), out)
    assert read_marker(out)["made_by"] == "evaluate"
    evaluate(_eval_cfg(caps=[6], overwrite=True), out)  # its own directory: emptied, re-used
    assert not list((out / "laps").rglob("*cap5*"))
    assert list((out / "laps").rglob("*cap6*"))


# ----------------------------------------------------------------------------- item 3
def test_a_multirun_whose_jobs_share_one_run_directory_is_refused_before_job_0(tmp_path):
    sweep = tmp_path / "sweep"
    res = _cli("train", "-m", "+exp=smoke", "loss.gamma=0.9,0.8", f"hydra.sweep.dir={sweep}",
               f"data.dir={tmp_path / 'data'}", "progress_bar=false", cwd=tmp_path)
    line = _one_error_line(res)
    assert "jobs 0, 1 of the 2 would all write into" in line and "no job was started" in line
    assert "hydra.sweep.subdir" in line
    assert not (tmp_path / "data").exists() and not any(sweep.rglob("run_state.json"))


def test_an_evaluate_multirun_into_one_output_dir_is_refused(tmp_path):
    res = _cli("evaluate", "-m", "warmstart=zeros", "tracks=[generated_0]", "caps=[5],[6]",
               "seeds=[0]", "max_steps=2", "progress_bar=false", f"output_dir={tmp_path / 'o'}",
               cwd=tmp_path)
    assert "would all write into" in _one_error_line(res)
    assert not (tmp_path / "o").exists()


def _hold_lock(d: Path) -> subprocess.Popen:
    """Another process holding ``d/.lock`` (as a running command does)."""
    d.mkdir(parents=True, exist_ok=True)
    code = ("import fcntl, os, sys, time\n"
            "fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)\n"
            "fcntl.flock(fd, fcntl.LOCK_EX)\n"
            "print('held', flush=True)\n"
            "time.sleep(120)\n")
    p = subprocess.Popen([sys.executable, "-c", code, str(d / ".lock")], stdout=subprocess.PIPE,
                         text=True)
    assert p.stdout.readline().strip() == "held"
    return p


def test_a_second_evaluate_into_a_busy_output_dir_is_refused(tmp_path):
    from torchrl_warmstart.evaluate import evaluate

    out = tmp_path / "eval"
    holder = _hold_lock(out)
    try:
        with pytest.raises(ConfigError, match=r"output_dir=.*in use by another process"):
            evaluate(_eval_cfg(), out)
    finally:
        os.kill(holder.pid, signal.SIGKILL)
        holder.wait()
    assert not (out / "summary.json").exists()


@pytest.mark.parametrize("overwrite", [False, True])
def test_evaluate_into_a_training_run_is_refused(tmp_path, overwrite):
    from torchrl_warmstart.evaluate import evaluate
    from torchrl_warmstart.infra.ownership import write_marker

    run = tmp_path / "run"
    run.mkdir()
    write_marker(run, "train")
    (run / "run_state.json").write_text('{"eval_done": true}')
    (run / "summary.json").write_text('{"the": "run"}')
    with pytest.raises(ConfigError, match=r"holds a training run \(made by train\)"):
        evaluate(_eval_cfg(overwrite=overwrite), run)
    assert (run / "summary.json").read_text() == '{"the": "run"}'
    assert not (run / "summary.md").exists() and not (run / "laps").exists()


def test_evaluate_into_a_legacy_training_run_is_refused(tmp_path):
    """A run of a version before the marker is recognised by its run_state.json."""
    from torchrl_warmstart.evaluate import evaluate

    run = tmp_path / "run"
    run.mkdir()
    (run / "run_state.json").write_text('{"eval_done": true}')
    (run / "summary.json").write_text('{"the": "run"}')
    with pytest.raises(ConfigError, match="holds a training run"):
        evaluate(_eval_cfg(), run)
    assert (run / "summary.json").read_text() == '{"the": "run"}'


def test_frontier_refuses_a_directory_of_other_files_and_an_earlier_frontier(tmp_path,
                                                                            monkeypatch):
    from torchrl_warmstart import frontier
    from torchrl_warmstart.infra.ownership import write_marker

    def no_laps(*a, **k):
        raise AssertionError("a lap ran before the output directory was checked")

    monkeypatch.setattr(frontier, "closed_loop_ladder", no_laps)
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("frontier", ["progress_bar=false"])
    other = tmp_path / "other"
    _user_files(other)
    with pytest.raises(ConfigError, match="holds files no torchrl_warmstart command made"):
        frontier.run_frontier(cfg, other)
    earlier = tmp_path / "earlier"
    earlier.mkdir()
    write_marker(earlier, "frontier")
    (earlier / "frontier.json").write_text('{"earlier": 1}')
    with pytest.raises(ConfigError, match=r"holds an earlier frontier.*overwrite=true"):
        frontier.run_frontier(cfg, earlier)
    assert (earlier / "frontier.json").read_text() == '{"earlier": 1}'


def test_report_of_a_typo_path_writes_nothing(tmp_path, capsys, monkeypatch):
    from torchrl_warmstart.report.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "report").mkdir()
    (tmp_path / "report" / "report.md").write_text("# the real report\n")
    assert main([str(tmp_path / "runs_typo")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "runs_typo" in err
    assert (tmp_path / "report" / "report.md").read_text() == "# the real report\n"
    (tmp_path / "empty").mkdir()
    assert main([str(tmp_path / "empty")]) == 2  # exists, but holds no run
    assert "no finished run" in capsys.readouterr().err
    assert (tmp_path / "report" / "report.md").read_text() == "# the real report\n"


def test_report_into_a_folder_of_other_files_needs_force(tmp_path):
    from torchrl_warmstart.report.cli import build_report

    out = tmp_path / "docs"
    files = _user_files(out)
    with pytest.raises(ConfigError, match=r"--out=.*docs holds files.*--force"):
        build_report([tmp_path / "nothing"], out)
    assert sorted(p.name for p in out.iterdir()) == ["README.md", "notes.txt", "src"]
    build_report([tmp_path / "nothing"], out, force=True, figures=False)  # asked for
    assert (out / "report.md").is_file() and (out / "README.md").read_text() == files["README.md"]
    assert not (out / ".torchrl_warmstart.json").exists()  # never becomes deletable


def test_calibrate_out_onto_a_checkpoint_is_refused_without_force(tmp_path, capsys,
                                                                  monkeypatch):
    from torchrl_warmstart import calibrate

    monkeypatch.setattr("torchrl_warmstart.problems.calibration.closed_loop_queries",
                        lambda *a, **k: (_ for _ in ()).throw(AssertionError("solved")))
    ckpt = tmp_path / "policy.pt"
    ckpt.write_bytes(b"\x80\x02a checkpoint")
    with pytest.raises(SystemExit) as info:
        calibrate.main(["--tracks", "generated_0", "--states", "2", "--out", str(ckpt)])
    err = capsys.readouterr().err
    assert info.value.code == 2 and err.startswith("error: ") and err.count("\n") == 1
    assert "--force" in err and ckpt.read_bytes() == b"\x80\x02a checkpoint"


def test_fit_value_head_out_onto_another_file_is_refused_without_force(tmp_path, capsys,
                                                                       monkeypatch):
    from torchrl_warmstart import fit_value_head

    monkeypatch.setattr("torchrl_warmstart.problems.path_tracking.value.collect_value_data",
                        lambda *a, **k: (_ for _ in ()).throw(AssertionError("collected")))
    other = tmp_path / "calibration.json"
    other.write_text('{"mine": 1}')
    with pytest.raises(SystemExit) as info:
        fit_value_head.main(["--out", str(other), "--states", "2"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and err.startswith("error: ") and "--force" in err
    assert other.read_text() == '{"mine": 1}'


# ----------------------------------------------------------------------------- item 10
def _transitions(n: int) -> TensorDict:
    from torchrl_warmstart.learning.dagger import ensure_expert_keys

    return ensure_expert_keys(TensorDict({"observation": torch.arange(n * 3.0).reshape(n, 3)},
                                         [n]), 25)


def test_a_scratch_buffer_resumes_after_a_kill(tmp_path):
    """What a kill -9 leaves: the memory-mapped files of the dead run's buffer. The resumed
    run refills a new buffer from finetune_state.pt (buffer_state) into the same dir."""
    from torchrl_warmstart.config.finetune_builders import make_replay_buffer
    from torchrl_warmstart.learning.finetune_state import buffer_state, load_buffer_state

    cfg = {"capacity": 50, "batch_size": 4, "scratch_dir": str(tmp_path / "scratch")}
    rb = make_replay_buffer(cfg)
    rb.extend(_transitions(10))
    saved = buffer_state(rb)  # what the last checkpoint holds
    assert any((tmp_path / "scratch").rglob("*.memmap"))  # left behind by the "killed" run
    resumed = make_replay_buffer(cfg)
    load_buffer_state(resumed, saved)
    assert len(resumed) == 10
    assert torch.equal(resumed[:10]["observation"], _transitions(10)["observation"])


def test_a_second_run_on_one_scratch_dir_is_refused_at_start_up(tmp_path, monkeypatch):
    from torchrl_warmstart.train import run_training

    scratch = tmp_path / "scratch"
    holder = _hold_lock(scratch)  # the first run, still training
    _no_work(monkeypatch)
    try:
        with pytest.raises(ConfigError, match=r"buffer\.scratch_dir=.*in use by another run.*"
                                              r"its own buffer\.scratch_dir"):
            run_training(_train_cfg(tmp_path, f"buffer.scratch_dir={scratch}"),
                         tmp_path / "run")
    finally:
        os.kill(holder.pid, signal.SIGKILL)
        holder.wait()
    assert not (tmp_path / "data").exists()
