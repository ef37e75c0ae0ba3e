"""Executors: the same shards whatever runs them, and clear errors for missing engines."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
import torch

from torchrl_warmstart.infra import executors
from torchrl_warmstart.infra.executors import (LocalExecutor, SubmititExecutor, check_executor,
                                               make_executor)
from torchrl_warmstart.learning.expert import collect_expert_data, shard_name

REPO = Path(__file__).resolve().parents[2]
# two shards on one generated track, a small expert cap: a few seconds per shard
EXPERT = dict(track_names=["generated_0"], num_pairs=20, shard_size=10,
              seed=5, progress_bar=False)


def _cfgs():
    """The problem whose expert collects (a small cap: a few seconds per shard)."""
    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.problems import make_problem

    return (make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"),
                         {"max_evals": 20, "stop": None}),)


def _shards(out: Path) -> list[dict]:
    out_ = []
    for i in range(2):
        td = torch.load(out / shard_name(i), weights_only=False)
        out_.append({k: v for k, v in td.items(include_nested=True, leaves_only=True)})
    return out_


def _assert_identical(a: Path, b: Path) -> None:
    for sa, sb in zip(_shards(a), _shards(b)):
        assert set(sa) == set(sb)
        for k in sa:
            assert sa[k].dtype == sb[k].dtype and sa[k].shape == sb[k].shape, k
            assert sa[k].numpy().tobytes() == sb[k].numpy().tobytes(), k


@pytest.fixture(scope="module")
def local_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("exec") / "local"
    collect_expert_data(*_cfgs(), out_dir=out, n_workers=2, executor="local", **EXPERT)
    return out


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="pip install -e .[ray]")
def test_ray_local_cluster_writes_the_same_shards_as_local_processes(local_data, tmp_path):
    out = collect_expert_data(*_cfgs(), out_dir=tmp_path / "ray", n_workers=2, executor="ray",
                              **EXPERT)
    _assert_identical(local_data, out)
    import ray

    assert not ray.is_initialized()  # the local cluster it started is shut down again


@pytest.mark.skipif(importlib.util.find_spec("submitit") is None, reason="pip install -e .[slurm]")
def test_submitit_jobs_write_the_same_shards(local_data, tmp_path):
    out = collect_expert_data(*_cfgs(), out_dir=tmp_path / "sub", n_workers=2,
                              executor="submitit", executor_options={"submitit": {
                                  "cluster": "debug", "timeout_min": 5}}, **EXPERT)
    _assert_identical(local_data, out)
    assert list((out / "submitit").iterdir())  # the jobs' files are kept beside the data


def test_in_process_collection_matches_worker_processes(local_data, tmp_path):
    out = collect_expert_data(*_cfgs(), out_dir=tmp_path / "one", n_workers=1, **EXPERT)
    _assert_identical(local_data, out)


def test_missing_engine_names_the_extra(monkeypatch, tmp_path):
    real = importlib.util.find_spec
    monkeypatch.setattr(executors.importlib.util, "find_spec",
                        lambda name, *a: None if name in ("ray", "submitit") else real(name, *a))
    with pytest.raises(ImportError, match=r"pip install -e \.\[ray\]"):
        check_executor("ray")
    with pytest.raises(ImportError, match=r"pip install -e \.\[slurm\]"):
        make_executor("submitit", 2, submitit={"cluster": "debug"}, default_folder=tmp_path)
    # collect_expert_data refuses before doing any work
    with pytest.raises(ImportError, match=r"\.\[ray\]"):
        collect_expert_data(*_cfgs(), out_dir=tmp_path / "x", executor="ray", **EXPERT)
    assert not (tmp_path / "x").exists()


def test_unknown_executor_lists_the_choices():
    with pytest.raises(ValueError, match=r"'dask'.*\['local', 'ray', 'submitit'\]"):
        check_executor("dask")


def test_local_executor_runs_in_worker_processes_and_closes():
    import os

    with LocalExecutor(2) as ex:
        pids = set(ex.map_unordered(os.getpid, [()] * 4))
        assert os.getpid() not in pids and 1 <= len(pids) <= 2
    assert ex._pool is None


@pytest.mark.skipif(importlib.util.find_spec("submitit") is None, reason="pip install -e .[slurm]")
def test_submitit_parameters_get_their_cluster_prefix(tmp_path):
    ex = make_executor("submitit", 3, submitit={"cluster": "debug", "folder": str(tmp_path),
                                                "partition": "gpu", "timeout_min": 7},
                       default_folder="/unused")
    assert isinstance(ex, SubmititExecutor) and ex.cluster == "debug"
    assert ex.folder == tmp_path / "%j"
    assert sorted(ex.map_unordered(pow, [(2, 3), (3, 2)])) == [8, 9]
