from __future__ import annotations

import importlib.util
import os

import pytest

from torchrl_warmstart.infra.dashboard import dashboard_names, read_dashboard
from torchrl_warmstart.infra.loggers import log_metrics, make_logger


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


@pytest.mark.skipif(importlib.util.find_spec("tensorboard") is None, reason="tensorboard not installed")
def test_tensorboard_logger(tmp_path):
    lg = make_logger({"backend": "tensorboard"}, tmp_path, "exp")
    log_metrics(lg, {"train/loss": 1.0}, step=0)
    lg.experiment.flush()
    assert list(tmp_path.rglob("events.out.tfevents.*"))


@pytest.mark.skipif(importlib.util.find_spec("wandb") is None, reason="wandb not installed")
def test_wandb_logger_is_offline_by_default(tmp_path, monkeypatch):
    monkeypatch.delenv("WANDB_MODE", raising=False)
    monkeypatch.setenv("WANDB_SILENT", "true")
    lg = make_logger({"backend": "wandb"}, tmp_path, "exp", config={"seed": 0})
    log_metrics(lg, {"train/loss": 1.0}, step=0)
    assert os.environ["WANDB_MODE"] == "offline"
    lg.experiment.finish()
    assert list(tmp_path.rglob("offline-run-*"))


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
