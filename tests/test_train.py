"""The whole pipeline (expert data, BC, DDPG + DAgger, evaluation) on the smoke experiment."""
from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException

from torchrl_warmstart.config.builders import ConfigError
from torchrl_warmstart.learning.checkpoint import load_policy
from torchrl_warmstart.train import run_training

CONF = str(Path(__file__).resolve().parents[1] / "conf")


def _cfg(tmp_path, *overrides):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        return compose("train", overrides=["+exp=smoke", "progress_bar=false",
                                           f"data.dir={tmp_path / 'data'}", *overrides])


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("smoke")
    run_dir = tmp / "run"
    result = run_training(_cfg(tmp), run_dir)
    return tmp, run_dir, result


def test_smoke_pipeline_writes_a_complete_run_directory(smoke_run):
    tmp, run_dir, result = smoke_run
    for f in ("config.yaml", "meta.json", "run_state.json", "bc_policy.pt", "policy.pt",
              "finetune_state.pt", "summary.json", "eval/summary.json"):
        assert (run_dir / f).is_file(), f
    meta = json.loads((run_dir / "meta.json").read_text())
    assert meta["seed"] == 0 and meta["versions"]["torchrl"].startswith("0.14")
    assert result["rl"]["frames"] >= 300 and result["rl"]["updates"] > 0
    assert result["bc"]["train/bc_val_loss"] < result["bc"]["train/bc_val_loss_initial"]
    methods = {a["method"] for a in result["eval"]}
    assert methods == {"learned", "zeros", "previous"}
    # the CSV dashboard: one wide file with a header of train/, eval/ and time/ scalars
    dashboards = list((run_dir / "logs").rglob("*.csv"))
    assert [p.name for p in dashboards] == ["dashboard.csv"]
    header = dashboards[0].read_text().split("\n", 1)[0].split(",")
    assert header[:2] == ["bc_epoch", "frames"] and "step" not in header  # one axis per phase
    assert {"train/bc_loss", "train/loss_value", "time/total_s"} <= set(header)
    assert any(n.startswith("eval/") for n in header)
    from torchrl_warmstart.infra.dashboard import dashboard_axis, dashboard_names, read_dashboard

    logs, last = run_dir / "logs", result["rl"]["frames"]
    assert dashboard_axis(logs, "train/bc_loss") == "bc_epoch"
    assert read_dashboard(logs, "train/bc_loss")[:, 0].max() == 5  # bc.epochs of the smoke exp
    assert dashboard_axis(logs, "train/loss_value") == "frames"
    # the final evaluation and the time totals sit at the last frame, not at 0
    for name in [n for n in dashboard_names(logs) if n.startswith(("eval/", "time/total"))]:
        assert dashboard_axis(logs, name) == "frames"
        assert read_dashboard(logs, name)[:, 0].tolist() == [last], name
    hp = json.loads(next((run_dir / "logs").rglob("hparams.json")).read_text())
    assert hp["ablation/name"] == "full" and hp["seed"] == 0
    # the verdict: summary.md (learned vs both baselines) and the overview figure
    md = (run_dir / "summary.md").read_text()
    assert "Verdict" in md and "learned / baseline" in md and "| previous |" in md
    assert (run_dir / "overview.png").stat().st_size > 10_000


def test_fine_tuning_changed_the_bc_policy(smoke_run):
    _, run_dir, _ = smoke_run
    bc, rl = load_policy(run_dir / "bc_policy.pt"), load_policy(run_dir / "policy.pt")
    p_bc = torch.cat([p.flatten() for p in bc.parameters()])
    p_rl = torch.cat([p.flatten() for p in rl.parameters()])
    assert not torch.allclose(p_bc, p_rl)


def test_rerun_needs_resume_and_resume_skips_done_phases(smoke_run):
    tmp, run_dir, _ = smoke_run
    with pytest.raises(ConfigError, match="resume=true"):
        run_training(_cfg(tmp), run_dir)
    state = json.loads((run_dir / "run_state.json").read_text())
    assert state["bc_done"] and state["rl_done"] and state["eval_done"]
    # the same config again: the finished run is returned as it is, nothing re-evaluated
    summary = run_dir / "eval" / "summary.json"
    mtime = summary.stat().st_mtime_ns
    res = run_training(_cfg(tmp, "resume=true"), run_dir)
    assert res == json.loads((run_dir / "summary.json").read_text())
    assert summary.stat().st_mtime_ns == mtime


def test_resume_with_a_changed_config_is_refused_and_fork_starts_a_new_run(smoke_run):
    tmp, run_dir, _ = smoke_run
    config_before = (run_dir / "config.yaml").read_text()
    changed = ("resume=true", "collector.total_frames=200", "loss.lambda_=0.5")
    with pytest.raises(ConfigError, match=r"\['collector.total_frames', 'loss.lambda_'\]"):
        run_training(_cfg(tmp, *changed), run_dir)
    assert (run_dir / "config.yaml").read_text() == config_before  # nothing relabelled
    res = run_training(_cfg(tmp, *changed, "fork=true", "eval.zero_shot_scenes=[]",
                            "eval.baselines=[]"), run_dir)
    fork = Path(res["run_dir"])
    assert fork != run_dir and fork.name.startswith(run_dir.name + "-fork-")
    assert res["rl"]["frames"] >= 200 and res["meta"]["forked_from"] == str(run_dir)
    assert (run_dir / "config.yaml").read_text() == config_before


def test_damaged_run_state_is_named(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "run_state.json").write_text('{"bc_done": tr')
    with pytest.raises(ConfigError, match="run_state.json is unreadable.*overwrite=true"):
        run_training(_cfg(tmp_path, "resume=true"), run)


def test_wrong_config_key_fails_at_startup_naming_it(tmp_path):
    with pytest.raises(ConfigCompositionException, match="solver.max_evls"):
        _cfg(tmp_path, "solver.max_evls=10")
    with pytest.raises(ConfigError, match="loss.lambda_"):
        run_training(_cfg(tmp_path, "loss.lambda_=2.0"), tmp_path / "r")
    with pytest.raises(ConfigError, match="backend 'fortran'"):
        run_training(_cfg(tmp_path, "solver.backend=fortran"), tmp_path / "r2")
    with pytest.raises(FileNotFoundError, match="'Monza'"):
        run_training(_cfg(tmp_path, "env.test_tracks=[Monza]"), tmp_path / "r3")


@pytest.mark.parametrize("override, match", [
    ("+bogus_key=1", "unknown config key 'bogus_key'"),
    ("collector.frames_per_batch=0", "collector.frames_per_batch"),
    ("buffer.batch_size=0", "buffer.batch_size"),
    ("+collector.framez=5", "unknown config key 'collector.framez'"),
    ("eval.zero_shot_scenes=[Monza]", "Monza"),
    ("eval.baselines=[zeross]", "zeross"),
    ("eval.caps=60", "must be a list"),
    ("eval.caps=[0]", "eval.caps|caps="),
    ("eval.seeds=[]", "seeds is empty"),
    ("eval.max_steps=0", "max_steps"),
    ("env.dt=0", "dt"),
    ("solver.horizon=0", "horizon"),
    ("env.train_tracks=generated_0", "must be a list"),
    ("expert.gate_threshold=-1", "gate_threshold"),
])
def test_bad_settings_fail_before_any_work(tmp_path, override, match):
    run = tmp_path / "run"
    with pytest.raises((ConfigError, FileNotFoundError), match=match):
        run_training(_cfg(tmp_path, override), run)
    assert not (run / "run_state.json").exists() and not (tmp_path / "data").exists()


def test_cli_smoke_experiment_runs(tmp_path):
    """What CI runs: the module entry point with Hydra's own command line."""
    env = dict(os.environ)
    cmd = [sys.executable, "-m", "torchrl_warmstart.train", "+exp=smoke", "progress_bar=false",
           f"hydra.run.dir={tmp_path / 'cli'}", "ablation=no_dagger"]
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600,
                         cwd=Path(CONF).parent)
    assert res.returncode == 0, res.stderr[-3000:]
    # issue 20.4: it says where everything went, and Hydra's record is inside the run directory
    assert res.stdout.strip().splitlines()[-1] == f"run directory: {(tmp_path / 'cli').resolve()}"
    assert (tmp_path / "cli" / ".hydra" / "overrides.yaml").is_file()
    assert (tmp_path / "cli" / "train.log").is_file()
    # issue 27: other libraries' INFO lines (TorchRL's coloured storage note, matplotlib's
    # font and backend notes) go to the run's log file, never to stdout
    assert "LazyTensorStorage" in (tmp_path / "cli" / "train.log").read_text()
    for noise in ("[torchrl]", "LazyTensorStorage", "matplotlib", "\x1b["):
        assert noise not in res.stdout, noise
    summary = json.loads((tmp_path / "cli" / "summary.json").read_text())
    assert summary["ablation"] == "no_dagger"
    assert summary["rl"]["dagger_queries"] == 0  # lambda = 1: the gate never asks the expert


def test_nav_smoke_pipeline(tmp_path):
    """Domain B end to end: MPPI expert data, BC, DDPG + DAgger, evaluation on maps."""
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("train", overrides=["+exp=nav_smoke", "progress_bar=false",
                                          f"data.dir={tmp_path / 'data'}"])
    torch.set_num_threads(1)
    res = run_training(cfg, tmp_path / "nav")
    assert res["rl"]["frames"] > 0
    assert (tmp_path / "nav" / "eval" / "summary.json").is_file()
    assert {a["method"] for a in res["eval"]} >= {"learned"}


def test_finetune_diagnostics_read_the_run(smoke_run):
    """The RL evidence (torchrl_warmstart.learning.diagnostics) rebuilds the run's actor and
    critic from finetune_state.pt: the rebuilt actor is the saved policy, the measures are
    finite and in range, and a BC-only run is refused with the reason."""
    from tensordict import TensorDict

    from torchrl_warmstart.learning.diagnostics import (_networks, diagnostics_table,
                                                        finetune_diagnostics)
    from torchrl_warmstart.learning.finetune_state import load_finetune_state

    _, run_dir, _ = smoke_run
    d = finetune_diagnostics(run_dir, n_probe=4, max_samples=200)
    assert d["transitions"] >= 300 and d["used"] == 200
    assert 0.0 <= d["gate_rate"] <= 1.0 and d["reward_std"] > 0
    assert d["critic_td_r2"] <= 1.0 and -1.0 <= d["critic_reward_spearman"] <= 1.0
    assert d["guess_leverage"] >= 0.0
    assert "| guess_leverage" in diagnostics_table([d]) or "guess_leverage |" in diagnostics_table([d])
    nets, _ = _networks(load_finetune_state(run_dir / "finetune_state.pt")["loss"])
    obs = torch.randn(5, nets["actor"].obs_dim)
    saved = load_policy(run_dir / "policy.pt")
    torch.testing.assert_close(nets["actor"](obs),
                               saved(TensorDict({"observation": obs}, [5]))["action"])
    with pytest.raises(FileNotFoundError, match="not no_rl"):
        finetune_diagnostics(run_dir / "eval")


@pytest.mark.skipif(importlib.util.find_spec("tensorboard") is None or
                    importlib.util.find_spec("wandb") is None, reason="needs the loggers extra")
@pytest.mark.parametrize("backend", ["tensorboard", "wandb"])
def test_a_run_logs_to_tensorboard_and_wandb_at_the_last_frame(smoke_run, backend, monkeypatch):
    """A short run on the smoke experiment's (cached) expert data: the evaluation, the times,
    the summary and the figure arrive at the last frame; wandb's run is finished."""
    tmp, _, _ = smoke_run
    monkeypatch.setenv("WANDB_SILENT", "true")
    run_dir = tmp / f"run_{backend}"
    res = run_training(_cfg(tmp, f"logger={backend}", "bc.epochs=1", "collector.total_frames=100",
                            "collector.critic_warmup_frames=50", "eval.max_steps=20",
                            "ablation=cost"), run_dir)
    last = res["rl"]["frames"]
    assert last >= 100
    if backend == "tensorboard":
        from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

        (events,) = (run_dir / "logs").rglob("events.out.tfevents.*")
        acc = EventAccumulator(str(events.parent), size_guidance={"images": 0, "tensors": 0})
        acc.Reload()
        evals = [t for t in acc.Tags()["scalars"] if t.startswith("eval/")]
        assert evals and all([e.step for e in acc.Scalars(t)] == [last] for t in evals)
        assert [e.step for e in acc.Scalars("time/total_s")] == [last]
        assert [e.step for e in acc.Scalars("train/bc_loss")] == [0, 1]  # epochs, not frames
        assert [e.step for e in acc.Images("overview")] == [last]
        assert "summary/text_summary" in acc.Tags()["tensors"]
        assert "_hparams_/session_start_info" in acc.PluginTagToContent("hparams")
    else:
        (run,) = (run_dir / "logs").rglob("offline-run-*")
        summary = json.loads((run / "files" / "wandb-summary.json").read_text())
        assert summary["frames"] == last and summary["bc_epoch"] == 1
        assert "time/total_s" in summary and "**Verdict" in summary["verdict"]
        assert any(k.startswith("eval/") for k in summary)
        debug = "".join(p.read_text(errors="replace") for p in run.rglob("debug*.log"))
        assert "HandleAbandonedError" not in debug
