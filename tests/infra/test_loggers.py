from __future__ import annotations

import importlib.util
import os

import pytest

from torchrl_warmstart.infra.loggers import log_metrics, make_logger


def test_csv_logger_writes_scalars(tmp_path):
    lg = make_logger({"backend": "csv"}, tmp_path, "exp")
    log_metrics(lg, {"train/loss": 1.5, "eval/xte": 0.1, "time/s": 2.0}, step=3)
    files = {p.relative_to(tmp_path / "exp" / "scalars").as_posix() for p in tmp_path.rglob("*.csv")}
    assert {"train/loss.csv", "eval/xte.csv", "time/s.csv"} <= files
    assert (tmp_path / "exp" / "scalars" / "train" / "loss.csv").read_text().strip() == "3,1.5"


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


def _rows(path):
    return [tuple(r.split(",")) for r in path.read_text().split()]


def test_csv_dashboard_has_no_duplicate_rows_after_a_resume_or_a_restart(tmp_path):
    f = tmp_path / "exp" / "scalars" / "train" / "loss.csv"
    first = make_logger({"backend": "csv"}, tmp_path, "exp")
    for step in (100, 200, 300):  # killed after step 300, last resume point at 200
        log_metrics(first, {"train/loss": step / 100}, step=step)
    del first
    resumed = make_logger({"backend": "csv"}, tmp_path, "exp")
    for step in (300, 400):
        log_metrics(resumed, {"train/loss": step / 10}, step=step)
    assert _rows(f) == [("100", "1.0"), ("200", "2.0"), ("300", "30.0"), ("400", "40.0")]
    del resumed
    restarted = make_logger({"backend": "csv"}, tmp_path, "exp")  # overwrite=true: from 0
    log_metrics(restarted, {"train/loss": 7.0}, step=100)
    assert _rows(f) == [("100", "7.0")]


def test_a_fresh_csv_logger_starts_from_empty_files(tmp_path):
    old = make_logger({"backend": "csv"}, tmp_path, "exp")
    log_metrics(old, {"train/gone": 1.0}, step=5)
    del old
    new = make_logger({"backend": "csv"}, tmp_path, "exp", fresh=True)
    log_metrics(new, {"train/loss": 1.0}, step=9)
    assert not (tmp_path / "exp" / "scalars" / "train" / "gone.csv").exists()
