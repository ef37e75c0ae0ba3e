from __future__ import annotations

import importlib.util
import os

import pytest

from torchrl_warmstart.infra.dashboard import dashboard_axis, dashboard_names, read_dashboard
from torchrl_warmstart.infra.loggers import (close_logger, log_hparams, log_metrics, log_summary,
                                             make_logger)

HAS_TB = importlib.util.find_spec("tensorboard") is not None
HAS_WANDB = importlib.util.find_spec("wandb") is not None


def _dashboard(path):
    import csv

    with path.open(newline="") as fh:
        return list(csv.reader(fh))


def test_csv_logger_writes_one_wide_dashboard_with_a_header(tmp_path):
    lg = make_logger({"backend": "csv"}, tmp_path, "exp")
    log_metrics(lg, {"train/loss": 1.5, "eval/xte": 0.1, "time/s": 2.0}, step=3)
    log_metrics(lg, {"train/loss": 1.25}, step=10)
    assert [p.name for p in tmp_path.rglob("*.csv")] == ["dashboard.csv"]
    rows = _dashboard(tmp_path / "exp" / "dashboard.csv")
    assert rows == [["step", "train/loss", "eval/xte", "time/s"],
                    ["3", "1.5", "0.1", "2.0"], ["10", "1.25", "", ""]]
    assert read_dashboard(tmp_path, "train/loss").tolist() == [[3.0, 1.5], [10.0, 1.25]]
    assert read_dashboard(tmp_path, "train/absent").shape == (0, 2)


def test_read_dashboard_reads_the_older_one_file_per_scalar_layout(tmp_path):
    d = tmp_path / "run_s0" / "scalars" / "train"
    d.mkdir(parents=True)
    (d / "reward.csv").write_text("0,-2.0\n100,-1.0\n100,-0.5\n")
    assert read_dashboard(tmp_path, "train/reward").tolist() == [[0.0, -2.0], [100.0, -0.5]]
    assert dashboard_names(tmp_path, "train/") == ["train/reward"]


def _figure(path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot([0, 1], [1, 0])
    fig.savefig(path)
    plt.close(fig)
    return path


def _summary_md(tmp_path):
    md = tmp_path / "summary.md"
    md.write_text("# demo: summary\n\n**Verdict (test, 200 samples):** learned ...\n")
    return md


def test_csv_dashboard_keeps_bc_epochs_and_frames_on_separate_axes(tmp_path):
    lg = make_logger({"backend": "csv"}, tmp_path, "exp")
    for epoch in range(3):
        log_metrics(lg, {"train/bc_loss": 1.0 / (epoch + 1)}, epoch, axis="bc_epoch")
    for frames in (100, 200):
        log_metrics(lg, {"train/reward": -frames / 100}, frames, axis="frames")
    log_metrics(lg, {"eval/x": 0.5, "time/total_s": 9.0}, 200, axis="frames")
    rows = _dashboard(tmp_path / "exp" / "dashboard.csv")
    assert rows[0] == ["bc_epoch", "frames", "train/bc_loss", "train/reward", "eval/x",
                       "time/total_s"]
    assert [r[:2] for r in rows[1:]] == [["0", ""], ["1", ""], ["2", ""], ["", "100"], ["", "200"]]
    assert read_dashboard(tmp_path, "train/bc_loss")[:, 0].tolist() == [0, 1, 2]
    assert read_dashboard(tmp_path, "time/total_s").tolist() == [[200.0, 9.0]]
    assert dashboard_axis(tmp_path, "train/bc_loss") == "bc_epoch"
    assert dashboard_axis(tmp_path, "eval/x") == "frames"
    assert dashboard_names(tmp_path, "train/") == ["train/bc_loss", "train/reward"]
    # a resumed process re-logs frames 200 on: epochs and earlier frames stay
    resumed = make_logger({"backend": "csv"}, tmp_path, "exp")
    log_metrics(resumed, {"train/reward": -5.0}, 200, axis="frames")
    assert read_dashboard(tmp_path, "train/reward").tolist() == [[100.0, -1.0], [200.0, -5.0]]
    assert read_dashboard(tmp_path, "train/bc_loss").shape == (3, 2)
    with pytest.raises(ValueError, match="step axis 'epochs'"):
        log_metrics(resumed, {"train/x": 1.0}, 0, axis="epochs")
    log_hparams(resumed, {"loss": {"gamma": 0.9}, "eval": {"caps": [100]}})
    import json

    assert json.loads((tmp_path / "exp" / "hparams.json").read_text()) == {
        "loss/gamma": 0.9, "eval/caps": "[100]"}


@pytest.mark.skipif(not HAS_TB, reason="tensorboard not installed")
def test_tensorboard_gets_hparams_both_axes_the_summary_and_the_figure(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    lg = make_logger({"backend": "tensorboard"}, tmp_path, "exp")
    log_hparams(lg, {"seed": 0, "loss": {"gamma": 0.9}})
    log_metrics(lg, {"train/bc_loss": 1.0}, 5, axis="bc_epoch")
    log_metrics(lg, {"train/reward": -1.0, "eval/x": 0.3}, 300, axis="frames")
    log_summary(lg, _summary_md(tmp_path), _figure(tmp_path / "overview.png"), 300)
    close_logger(lg)
    (events,) = tmp_path.rglob("events.out.tfevents.*")
    acc = EventAccumulator(str(events.parent), size_guidance={"images": 0, "tensors": 0})
    acc.Reload()
    assert [e.step for e in acc.Scalars("train/bc_loss")] == [5]
    assert [e.step for e in acc.Scalars("eval/x")] == [300]
    assert [e.step for e in acc.Images("overview")] == [300]
    assert "summary/text_summary" in acc.Tags()["tensors"]
    from tensorboard.plugins.hparams import plugin_data_pb2

    info = plugin_data_pb2.HParamsPluginData.FromString(
        acc.PluginTagToContent("hparams")["_hparams_/session_start_info"]).session_start_info
    assert info.hparams["loss/gamma"].number_value == 0.9 and "seed" in info.hparams


@pytest.mark.skipif(not HAS_WANDB, reason="wandb not installed")
def test_wandb_is_offline_grouped_has_both_axes_and_finishes_cleanly(tmp_path, monkeypatch):
    import json

    monkeypatch.delenv("WANDB_MODE", raising=False)
    monkeypatch.setenv("WANDB_SILENT", "true")
    cfg = {"seed": 0, "exp_name": "smoke", "ablation": {"name": "cost"}}
    lg = make_logger({"backend": "wandb"}, tmp_path, "smoke_cost_s0", config=cfg)
    assert os.environ["WANDB_MODE"] == "offline"
    assert lg.experiment.group == "smoke" and lg.experiment.job_type == "cost"
    log_hparams(lg, {**cfg, "loss": {"gamma": 0.9}})
    log_metrics(lg, {"train/bc_loss": 1.0}, 5, axis="bc_epoch")
    log_metrics(lg, {"train/reward": -1.0}, 300, axis="frames")
    log_summary(lg, _summary_md(tmp_path), _figure(tmp_path / "overview.png"), 300)
    close_logger(lg)
    (run,) = tmp_path.rglob("offline-run-*")
    summary = json.loads((run / "files" / "wandb-summary.json").read_text())
    assert summary["train/reward"] == -1.0 and summary["frames"] == 300
    assert summary["train/bc_loss"] == 1.0 and summary["bc_epoch"] == 5
    assert summary["verdict"].startswith("# demo: summary") and "overview" in summary
    debug = "".join(p.read_text(errors="replace") for p in run.rglob("debug*.log"))
    assert "HandleAbandonedError" not in debug


def test_none_and_unknown_backends(tmp_path):
    assert make_logger({"backend": "none"}, tmp_path, "exp") is None
    log_metrics(None, {"a": 1.0}, 0)  # no logger: a no-op
    with pytest.raises(ValueError, match="logger.backend='mlflowx'"):
        make_logger({"backend": "mlflowx"}, tmp_path, "exp")


def test_csv_dashboard_has_no_duplicate_rows_after_a_resume_or_a_restart(tmp_path):
    f = tmp_path / "exp" / "dashboard.csv"
    first = make_logger({"backend": "csv"}, tmp_path, "exp")
    for step in (100, 200, 300):  # killed after step 300, last resume point at 200
        log_metrics(first, {"train/loss": step / 100, "train/other": 1.0}, step=step)
    del first
    resumed = make_logger({"backend": "csv"}, tmp_path, "exp")
    for step in (300, 400):
        log_metrics(resumed, {"train/loss": step / 10}, step=step)
    rows = _dashboard(f)
    assert rows[0] == ["step", "train/loss", "train/other"]
    assert rows[1:] == [["100", "1.0", "1.0"], ["200", "2.0", "1.0"], ["300", "30.0", "1.0"],
                        ["400", "40.0", ""]]
    del resumed
    restarted = make_logger({"backend": "csv"}, tmp_path, "exp")  # overwrite=true: from 0
    log_metrics(restarted, {"train/loss": 7.0}, step=100)
    assert [r[:2] for r in _dashboard(f)[1:] if r[1]] == [["100", "7.0"]]


def test_a_fresh_csv_logger_starts_from_an_empty_dashboard(tmp_path):
    old = make_logger({"backend": "csv"}, tmp_path, "exp")
    log_metrics(old, {"train/gone": 1.0}, step=5)
    del old
    new = make_logger({"backend": "csv"}, tmp_path, "exp", fresh=True)
    log_metrics(new, {"train/loss": 1.0}, step=9)
    assert _dashboard(tmp_path / "exp" / "dashboard.csv") == [["step", "train/loss"], ["9", "1.0"]]


def test_the_guide_documents_every_logger_backend_and_both_axes():
    from pathlib import Path

    from torchrl_warmstart.infra.dashboard import STEP_AXES
    from torchrl_warmstart.infra.loggers import LOGGER_BACKENDS

    guide = (Path(__file__).resolve().parents[2] / "docs" / "guide.md").read_text()
    section = guide.split("## Dashboards (`logger=`)", 1)[1].split("\n## ", 1)[0]
    for backend in LOGGER_BACKENDS:
        assert f"`{backend}`" in section, backend
    for axis in STEP_AXES[1:]:
        assert f"`{axis}`" in section, axis
    assert "logger.mode=online" in section and "logger.group" in section
