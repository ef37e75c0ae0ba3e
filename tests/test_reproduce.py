"""The one-command reproduction: job planning, running, resuming and reporting."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from torchrl_warmstart.config.builders import ConfigError
from torchrl_warmstart.reproduce import plan_jobs, reproduce

CONF = str(Path(__file__).resolve().parents[1] / "conf")


def _cfg(*overrides):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        return OmegaConf.to_container(compose("reproduce", overrides=list(overrides)),
                                      resolve=False)


def test_default_plan_covers_both_domains_every_ablation_and_seed():
    c = _cfg("out_dir=/tmp/r")
    jobs = plan_jobs(c)
    assert len(jobs) == 2 * 5 * 3
    assert {(j.domain, j.ablation, j.seed) for j in jobs} == {
        (d, a, s) for d in ("f1_cobyla", "nav_mppi")
        for a in ("full", "cost", "no_bc", "no_dagger", "no_rl") for s in (0, 1, 2)}
    first = [j for j in jobs if j.first]
    assert [(j.domain, j.ablation, j.seed) for j in first] == [("f1_cobyla", "no_rl", 0),
                                                               ("nav_mppi", "no_rl", 0)]
    f1 = next(j for j in jobs if j.domain == "f1_cobyla")
    cmd = f1.command()
    assert "+exp=f1_cobyla" in cmd and "resume=true" in cmd and "eval.caps=[100,200]" in cmd
    # the default budget drives full laps (no step limit) and the experiment's fine-tuning
    assert not any(o.startswith(("eval.max_steps", "collector.total_frames")) for o in cmd)
    assert f"hydra.run.dir={Path('/tmp/r') / 'f1_cobyla' / f1.ablation / f'seed{f1.seed}'}" in cmd


def test_the_grid_holds_every_domains_default_ablation():
    from torchrl_warmstart.report.rows import default_ablation

    ablations = {j.ablation for j in plan_jobs(_cfg("out_dir=/tmp/r"))}
    for exp in _cfg("out_dir=/tmp/r")["domains"]:
        assert default_ablation(exp) in ablations, exp


def test_full_budget_uses_the_paper_scale_expert():
    jobs = plan_jobs(_cfg("budget=full", "out_dir=/tmp/r"))
    nav = next(j for j in jobs if j.domain == "nav_mppi")
    assert "expert.num_samples=2000" in nav.overrides and "expert.iterations=10" in nav.overrides
    f1 = next(j for j in jobs if j.domain == "f1_cobyla")
    assert not any(o.startswith("eval.max_steps") for o in f1.overrides)  # full laps


def test_unknown_domain_or_ablation_names_the_choices():
    with pytest.raises(ConfigError, match="unknown exp.*f1_cobyla"):
        plan_jobs(_cfg("out_dir=/tmp/r", "domains=[f1_cobylla]"))
    with pytest.raises(ConfigError, match="unknown ablation.*no_dagger"):
        plan_jobs(_cfg("out_dir=/tmp/r", "ablations=[no_daggr]"))


def test_reproduce_runs_reports_resumes_and_records_failures(tmp_path):
    out = tmp_path / "rep"
    c = _cfg(f"out_dir={out}", "domains=[smoke]", "ablations=[no_rl]", "seeds=[0]", "n_jobs=1")
    c["progress_bar"] = False
    rec = reproduce(c)
    assert [j["status"] for j in rec["jobs"]] == ["done"]
    on_disk = json.loads((out / "reproduce.json").read_text())
    assert on_disk["meta"]["versions"]["torchrl"].startswith("0.14") and on_disk["config_hash"]
    md = (out / "report" / "report.md").read_text()
    assert "COBYLA path tracking" in md and "no_rl" in md
    summary = out / "smoke" / "no_rl" / "seed0" / "eval" / "summary.json"
    mtime = summary.stat().st_mtime_ns
    # rerunning the same command skips the finished run
    rec2 = reproduce(c)
    assert rec2["jobs"][0]["status"] == "done" and summary.stat().st_mtime_ns == mtime
    assert "run already finished" in Path(rec2["jobs"][0]["log_file"]).read_text()
    # a job that fails (a wrong config key) is recorded; the report still comes out
    c_bad = dict(c, out_dir=str(tmp_path / "bad"), extra_overrides=["solver.max_evls=10"])
    rec3 = reproduce(c_bad)
    assert rec3["jobs"][0]["status"] == "failed" and rec3["jobs"][0]["returncode"] != 0
    assert "max_evls" in Path(rec3["jobs"][0]["log_file"]).read_text()
    assert any("no evaluation summary" in n for n in rec3["report_notes"])


@pytest.mark.skipif(importlib.util.find_spec("submitit") is None, reason="pip install -e .[slurm]")
def test_reproduce_hands_its_jobs_to_submitit(tmp_path):
    out = tmp_path / "sub"
    # a job that fails at start-up (a wrong key): quick, and its failure must come back
    c = _cfg(f"out_dir={out}", "domains=[smoke]", "ablations=[no_rl]", "seeds=[0]",
             "n_jobs=2", "launcher=submitit_local", "report=false")
    c["progress_bar"], c["extra_overrides"] = False, ["solver.max_evls=10"]
    rec = reproduce(c)
    assert [j["status"] for j in rec["jobs"]] == ["failed"]
    assert rec["jobs"][0]["returncode"] not in (None, 0) and rec["jobs"][0]["wall_s"] > 0
    assert "max_evls" in Path(rec["jobs"][0]["log_file"]).read_text()
    assert len(list((out / "submitit").rglob("*_log.out"))) == 1  # the run was a submitit job
    on_disk = json.loads((out / "reproduce.json").read_text())
    assert [j["status"] for j in on_disk["jobs"]] == ["failed"]


def test_unknown_launcher_names_the_choices(tmp_path):
    c = _cfg(f"out_dir={tmp_path}", "launcher=kubernetes", "dry_run=true")
    with pytest.raises(ConfigError, match="launcher='kubernetes'.*submitit_slurm"):
        reproduce(c)
