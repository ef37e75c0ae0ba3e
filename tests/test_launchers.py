"""Hydra launchers: the smoke multirun through submitit, and the project's launcher configs."""
from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

REPO = Path(__file__).resolve().parents[1]
CONF = str(REPO / "conf")
needs_submitit = pytest.mark.skipif(
    importlib.util.find_spec("hydra_plugins.hydra_submitit_launcher") is None,
    reason="pip install -e .[slurm]")


@needs_submitit
def test_smoke_multirun_through_submitit_local_shares_one_expert_dataset(tmp_path):
    sweep, data = tmp_path / "sweep", tmp_path / "data"
    cmd = [sys.executable, "-m", "torchrl_warmstart.train", "-m", "+exp=smoke", "ablation=no_rl",
           "seed=0,1", "hydra/launcher=submitit_local", f"hydra.sweep.dir={sweep}",
           "progress_bar=false", f"data.dir={data}", "data.num_pairs=60", "data.shard_size=30",
           "expert.max_evals=30", "bc.epochs=1", "eval.max_steps=20",
           "env.train_tracks=[generated_0]", "eval.baselines=[]"]
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "Submitit 'local' sweep" in proc.stdout + proc.stderr
    assert len(list((sweep / ".submitit").rglob("*_log.out"))) == 2  # two submitit jobs
    datasets = set()
    for seed in (0, 1):
        run = sweep / "no_rl" / f"seed{seed}"
        summary = json.loads((run / "summary.json").read_text())
        assert summary and (run / "policy.pt").is_file()
        datasets.add((run / "expert_data").resolve())
    # both jobs trained on the one dataset: one collected it under the lock, the other
    # found it complete
    (dataset,) = datasets
    assert json.loads((dataset / "manifest.json").read_text())["complete"]


@pytest.mark.parametrize("name, target, timeout", [
    ("slurm", "SlurmLauncher", 720), ("local_jobs", "LocalLauncher", 720),
    ("submitit_slurm", "SlurmLauncher", 60), ("submitit_local", "LocalLauncher", 60)])
@needs_submitit
def test_launcher_configs_compose(name, target, timeout):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("train", overrides=["+exp=smoke", f"hydra/launcher={name}"],
                      return_hydra_config=True)
    launcher = OmegaConf.to_container(cfg.hydra.launcher, resolve=False)
    assert launcher["_target_"].endswith(target) and launcher["timeout_min"] == timeout
