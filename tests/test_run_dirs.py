"""Issue 21 cases 3, 5, 13 and issue 20.4: where things go, and an existing directory is
never overwritten, relabelled or half-written without a word."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from torchrl_warmstart.config import load_group
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.learning.checkpoint import save_checkpoint
from torchrl_warmstart.learning.policy import make_policy
from torchrl_warmstart.train import run_training

REPO = Path(__file__).resolve().parents[1]
CONF = str(REPO / "conf")
ENV = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")


def _train_cfg(tmp_path, *overrides):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        return compose("train", overrides=["+exp=smoke", "progress_bar=false",
                                           f"data.dir={tmp_path / 'data'}", *overrides])


def _cli(module, *args, cwd):
    return subprocess.run([sys.executable, "-m", f"torchrl_warmstart.{module}", *args],
                          capture_output=True, text=True, env=ENV, cwd=cwd, timeout=600)


# ----------------------------------------------------------------------------- evaluate (3)
def _eval_cfg(ckpt, **kw):
    c = {"env": OmegaConf.to_container(load_group("env", "f1tenth")),
         "solver": OmegaConf.to_container(load_group("solver", "cobyla")),
         "tracks": ["generated_0"], "methods": ["learned"], "caps": [5], "seeds": [0],
         "checkpoint": str(ckpt), "max_steps": 3, "n_jobs": 1, "progress_bar": False}
    c.update(kw)
    return c


def _policy_file(path, seed):
    torch.manual_seed(seed)
    return save_checkpoint(path, make_policy(25, 25, torch.tensor([0.4189, 5.0]), hidden=(8,)))


def test_a_second_checkpoint_into_the_same_output_dir_is_refused(tmp_path):
    from torchrl_warmstart.evaluate import evaluate

    a, b = _policy_file(tmp_path / "a.pt", 0), _policy_file(tmp_path / "b.pt", 1)
    out = tmp_path / "eval"
    evaluate(_eval_cfg(a), out)
    files = sorted(out.rglob("learned_*"))
    assert files
    before = {f: f.read_bytes() for f in files}
    summary = (out / "summary.json").read_bytes()
    with pytest.raises(ConfigError, match=r"holds episodes of another evaluation.*checkpoint"
                                          r".*output_dir=.*overwrite=true"):
        evaluate(_eval_cfg(b), out)
    assert {f: f.read_bytes() for f in files} == before
    assert (out / "summary.json").read_bytes() == summary
    evaluate(_eval_cfg(a), out)  # the same evaluation again: resumed, accepted
    evaluate(_eval_cfg(b, overwrite=True), out)  # asked for: the old evaluation is gone
    rows = json.loads((out / "summary.json").read_text())["config"]
    assert rows["checkpoint"] == str(b)


def test_an_evaluation_that_would_drop_rows_of_the_summary_is_refused(tmp_path):
    from torchrl_warmstart.evaluate import evaluate

    a = _policy_file(tmp_path / "a.pt", 0)
    out = tmp_path / "eval"
    evaluate(_eval_cfg(a, methods=["learned", "zeros"]), out)
    with pytest.raises(ConfigError, match="holds the summary of another evaluation"):
        evaluate(_eval_cfg(a, methods=["zeros"]), out)


# ----------------------------------------------------------------------------- locations (13)
def test_a_run_directory_under_a_file_is_refused_before_any_work(tmp_path):
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    with pytest.raises(ConfigError, match=r"afile' is a file, not a directory"):
        run_training(_train_cfg(tmp_path), blocker / "run")
    assert not (tmp_path / "data").exists()


def test_a_full_disk_is_refused_before_any_work(tmp_path, monkeypatch):
    import shutil
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10 << 20, 10 << 20, 1 << 20))
    with pytest.raises(ConfigError, match=r"has 1\.0 MiB free, the run writes about"):
        run_training(_train_cfg(tmp_path), tmp_path / "run")
    assert not (tmp_path / "data").exists() and not (tmp_path / "run").exists()


def test_a_read_only_data_dir_is_refused_before_any_work(tmp_path, monkeypatch):
    ro = tmp_path / "ro"
    ro.mkdir()
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, m: False if Path(p) == ro else real(p, m))
    with pytest.raises(ConfigError, match=r"data\.dir=.* is not writable"):
        run_training(_train_cfg(tmp_path, f"data.dir={ro / 'data'}"), tmp_path / "run")


def test_evaluate_into_a_bad_output_dir_is_refused_before_any_episode(tmp_path):
    from torchrl_warmstart.evaluate import evaluate

    blocker = tmp_path / "afile"
    blocker.write_text("x")
    with pytest.raises(ConfigError, match=r"output_dir=.*afile' is a file"):
        evaluate(_eval_cfg(None, methods=["zeros"], checkpoint=None), blocker / "eval")


# ----------------------------------------------------------------------------- overwrite (20.4)
def test_overwrite_leaves_nothing_of_the_old_run_before_the_new_one_starts(tmp_path):
    run = tmp_path / "run"
    shared = tmp_path / "shared_data"
    shared.mkdir()
    (shared / "shard_0.pt").write_text("shared expert data")
    for f in ("run_state.json", "policy.pt", "train.log", ".hydra/config.yaml",
              "logs/smoke/events.out.tfevents.1.host", "logs/wandb/run-1/files/x",
              "eval/laps/generated_0/learned_cap60_seed0.csv", "finetune_buffer/x"):
        (run / f).parent.mkdir(parents=True, exist_ok=True)
        (run / f).write_text("old")
    (run / "run_state.json").write_text('{"bc_done": true}')
    (run / "expert_data").symlink_to(shared, target_is_directory=True)
    seen = {}

    class Accepted(Exception):
        pass

    def on_accept(d):
        seen["left"] = sorted(str(p.relative_to(d)) for p in Path(d).rglob("*"))
        raise Accepted

    with pytest.raises(Accepted):
        run_training(_train_cfg(tmp_path, "overwrite=true"), run, on_accept=on_accept)
    # the new run's first state and its marker only (a run of a version before the marker:
    # run_state.json and nothing but a run's files, so it may be emptied)
    assert seen["left"] == [".lock", ".torchrl_warmstart.json", "run_state.json"]
    assert json.loads((run / "run_state.json").read_text()).get("bc_done") is None
    assert (shared / "shard_0.pt").read_text() == "shared expert data"  # links not followed


def test_start_over_keeps_only_the_lock_and_the_marker(tmp_path):
    from torchrl_warmstart.infra.ownership import write_marker
    from torchrl_warmstart.infra.run_dirs import start_over

    (tmp_path / ".lock").write_text("")
    write_marker(tmp_path, "evaluate")
    (tmp_path / "a" / "b").mkdir(parents=True)
    (tmp_path / "a" / "b" / "c").write_text("x")
    start_over(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [".lock", ".torchrl_warmstart.json"]


# ----------------------------------------------------------------------------- the CLI (5, 20.4)
def test_a_refused_rerun_prints_one_line_and_rewrites_nothing(tmp_path):
    run = tmp_path / "run"
    (run / ".hydra").mkdir(parents=True)
    record = {"config.yaml": "seed: 0\n", "overrides.yaml": "- seed=0\n", "hydra.yaml": "h\n"}
    for name, text in record.items():
        (run / ".hydra" / name).write_text(text)
    (run / "train.log").write_text("the old run's log\n")
    (run / "run_state.json").write_text('{"run_key": "x", "bc_done": true}')
    res = _cli("train", "+exp=smoke", f"hydra.run.dir={run}", "seed=7",
               f"data.dir={tmp_path / 'data'}", cwd=tmp_path)
    assert res.returncode == 2
    err = res.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "Traceback" not in res.stderr
    for flag in ("resume=true", "fork=true", "overwrite=true"):
        assert flag in err[0]
    for name, text in record.items():
        assert (run / ".hydra" / name).read_text() == text
    assert (run / "train.log").read_text() == "the old run's log\n"


def test_a_multirun_checks_every_job_directory_before_starting_any(tmp_path):
    sweep = tmp_path / "sweep"
    (sweep / "full" / "seed1").mkdir(parents=True)
    (sweep / "full" / "seed1" / "run_state.json").write_text('{"bc_done": true}')
    res = _cli("train", "-m", "+exp=smoke", "seed=0,1", f"hydra.sweep.dir={sweep}",
               f"data.dir={tmp_path / 'data'}", "progress_bar=false", cwd=tmp_path)
    assert res.returncode == 2, res.stderr[-2000:]
    assert "1 of the 2 jobs" in res.stderr and str(sweep / "full" / "seed1") in res.stderr
    assert "Traceback" not in res.stderr
    assert not (sweep / "full" / "seed0").exists() and not (tmp_path / "data").exists()


def test_evaluate_puts_hydra_files_in_its_output_dir_and_says_where(tmp_path):
    out = tmp_path / "mine"
    res = _cli("evaluate", f"output_dir={out}", "tracks=[generated_0]", "methods=[zeros]",
               "caps=[5]", "seeds=[0]", "max_steps=2", "progress_bar=false", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert (out / ".hydra" / "config.yaml").is_file() and (out / "evaluate.log").is_file()
    assert (out / "summary.json").is_file()
    assert not (tmp_path / "outputs").exists()  # nothing in the current directory
    assert res.stdout.strip().splitlines()[-1] == f"output directory: {out.resolve()}"


def test_reproduce_says_where_it_writes(tmp_path):
    res = _cli("reproduce", f"out_dir={tmp_path / 'rep'}", "dry_run=true", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip().splitlines()[-1] == f"output directory: {(tmp_path / 'rep').resolve()}"


def test_calibrate_says_where_it_writes(tmp_path, capsys):
    from torchrl_warmstart.calibrate import main

    out = tmp_path / "cal" / "calibration.json"
    assert main(["--tracks", "generated_0", "--states", "2", "--expert-cap", "20",
                 "--out", str(out)]) == 0
    assert json.loads(out.read_text())["states_per_scene"] == 2
    assert capsys.readouterr().out.strip().splitlines()[-1] == \
        f"output directory: {out.parent.resolve()}"
