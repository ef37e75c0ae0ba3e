"""Warm-start policy, checkpoints, behavior cloning and expert data collection."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

from torchrl_warmstart.config import load_group
from torchrl_warmstart.learning.bc import normalized_mse, split_indices, train_bc
from torchrl_warmstart.learning.checkpoint import load_checkpoint, load_policy, save_checkpoint
from torchrl_warmstart.learning.expert import (MANIFEST, collect_expert_data, load_expert_data,
                                               shard_name)
from torchrl_warmstart.learning.policy import ObservationNormalizer, WarmStartMLP, make_policy

REPO = Path(__file__).resolve().parents[2]
HIGH = torch.tensor([1.2, 5.0])
H, OBS = 25, 25


@pytest.fixture(scope="module")
def cfgs():
    return (OmegaConf.load(REPO / "conf" / "env" / "f1tenth.yaml"),
            load_group("solver", "cobyla"))


def _policy(hidden=(64, 64), seed=0):
    torch.manual_seed(seed)
    return make_policy(OBS, H, HIGH, hidden=hidden)


# ----------------------------------------------------------------------------- policy
def test_policy_shape_and_bounds_even_for_huge_inputs():
    policy = _policy()
    for scale in (1.0, 1e4, 1e30):
        obs = torch.randn(8, OBS) * scale
        out = policy(TensorDict({"observation": obs}, [8]))["action"]
        assert out.shape == (8, H, 2)
        assert torch.isfinite(out).all()
        assert (out.abs() <= HIGH).all()
    inf = torch.full((OBS,), float("inf"))
    out = policy(TensorDict({"observation": inf}, []))["action"]
    assert out.shape == (H, 2) and torch.isfinite(out).all() and (out.abs() <= HIGH).all()
    assert policy.in_keys == ["observation"] and policy.out_keys == ["action"]


def test_policy_accepts_full_action_spec_bound():
    policy = make_policy(OBS, H, HIGH.expand(H, 2), hidden=(8,))
    assert torch.equal(policy.module.action_high, HIGH)


def test_normalizer_fit_and_state_dict():
    x = torch.randn(1000, 3) * torch.tensor([2.0, 0.5, 0.0]) + torch.tensor([1.0, -3.0, 7.0])
    norm = ObservationNormalizer(3).fit(x)
    assert torch.allclose(norm.mean, x.mean(0), atol=1e-5)
    assert torch.allclose(norm.std[:2], x[:, :2].std(0, unbiased=False), atol=1e-5)
    assert norm.std[2] == pytest.approx(norm.min_std)  # constant feature: floored, no /0
    z = norm(x)
    assert torch.isfinite(z).all()
    assert torch.allclose(z[:, :2].mean(0), torch.zeros(2), atol=1e-4)
    assert torch.allclose(z[:, :2].std(0, unbiased=False), torch.ones(2), atol=1e-4)
    with pytest.raises(ValueError, match="expected"):
        norm.fit(torch.zeros(4, 2))
    sd = WarmStartMLP(OBS, H, HIGH).state_dict()
    assert "normalizer.mean" in sd and "normalizer.std" in sd


# ----------------------------------------------------------------------------- checkpoint
def test_checkpoint_round_trip_identical_outputs(tmp_path):
    policy = _policy(hidden=(32, 16))
    policy.module.normalizer.fit(torch.randn(100, OBS) * 3 + 1)
    path = save_checkpoint(tmp_path / "sub" / "policy.pt", policy, {"epoch": 7, "note": "x"})
    loaded = load_policy(path)
    assert loaded.module.hidden == (32, 16)
    obs = torch.randn(16, OBS) * 5
    a = policy(TensorDict({"observation": obs}, [16]))["action"]
    b = loaded(TensorDict({"observation": obs}, [16]))["action"]
    assert torch.equal(a, b)
    assert load_checkpoint(path)["extra"] == {"epoch": 7, "note": "x"}
    assert not list(path.parent.glob(".*tmp"))  # atomic write left no temp file


def test_missing_and_corrupt_checkpoints(tmp_path):
    with pytest.raises(FileNotFoundError) as e:
        load_policy(tmp_path / "nope.pt")
    assert "nope.pt" in str(e.value) and "torchrl_warmstart.train" in str(e.value)
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint at all")
    with pytest.raises(ValueError, match="corrupt"):
        load_policy(bad)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(ValueError, match="not a torchrl_warmstart policy checkpoint"):
        load_policy(other)
    good = save_checkpoint(tmp_path / "good.pt", _policy(hidden=(8,)))
    ckpt = torch.load(good, weights_only=True)
    ckpt["architecture"]["hidden"] = [9]
    torch.save(ckpt, tmp_path / "mismatch.pt")
    with pytest.raises(ValueError, match="does not match"):
        load_policy(tmp_path / "mismatch.pt")


# ----------------------------------------------------------------------------- bc
def test_split_and_loss():
    tr, va = split_indices(100, 0.2, 3)
    tr2, va2 = split_indices(100, 0.2, 3)
    assert torch.equal(tr, tr2) and torch.equal(va, va2) and len(va) == 20
    assert set(tr.tolist()).isdisjoint(va.tolist())
    # one full-range error on either control weighs the same
    z = torch.zeros(1, 1, 2)
    assert normalized_mse(torch.tensor([[[1.2, 0.0]]]), z, HIGH) == normalized_mse(
        torch.tensor([[[0.0, 5.0]]]), z, HIGH)


def test_bc_drives_validation_loss_down(tmp_path):
    g = torch.Generator().manual_seed(0)
    n = 768
    obs = torch.randn(n, OBS, generator=g) * 2 + 1
    w = torch.randn(OBS, H * 2, generator=g) / OBS ** 0.5
    sol = torch.tanh(obs @ w).reshape(n, H, 2) * HIGH * 0.9
    data = TensorDict({"observation": obs, ("expert", "solution"): sol,
                       ("expert", "valid"): torch.ones(n, 1, dtype=torch.bool)}, [n])
    policy = _policy(hidden=(64, 64))
    logged = []
    ckpt = tmp_path / "bc.pt"
    m = train_bc(policy, data, epochs=25, batch_size=64, lr=3e-3, val_fraction=0.2, seed=0,
                 checkpoint_path=ckpt, log_fn=lambda d, s: logged.append((s, d)),
                 progress_bar=False)
    assert m["train/bc_val_loss"] < 0.25 * m["train/bc_val_loss_initial"]
    assert m["train/n_val"] == round(0.2 * n)
    assert [s for s, _ in logged] == list(range(26))
    assert {"train/bc_loss", "train/bc_val_loss"} <= set(logged[-1][1])
    # the policy holds the best-validation weights and so does the checkpoint
    assert min(d["train/bc_val_loss"] for _, d in logged) == pytest.approx(m["train/bc_val_loss"])
    loaded = load_policy(ckpt)
    td = TensorDict({"observation": obs[:10]}, [10])
    assert torch.equal(loaded(td.clone())["action"], policy(td.clone())["action"])
    assert load_checkpoint(ckpt)["extra"]["epoch"] == m["train/bc_best_epoch"]
    # normalizer was fitted on the training observations
    assert torch.allclose(policy.module.normalizer.mean, torch.ones(OBS), atol=0.3)


def test_bc_progress_bar_counts_each_epoch_as_it_ends(monkeypatch):
    """The bar reads 1/3, 2/3, 3/3 as the epochs end (an iterating bar redrew 0/3 with
    every epoch's loss until it closed)."""
    import io

    import tqdm.auto
    import tqdm.std

    bars = []

    class Recorded(tqdm.std.tqdm):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, file=io.StringIO(), **kwargs)
            bars.append(self)

    monkeypatch.setattr(tqdm.auto, "tqdm", Recorded)
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(64, OBS, generator=g)
    data = TensorDict({"observation": obs, ("expert", "solution"): torch.zeros(64, H, 2)}, [64])
    shown = []
    train_bc(_policy(hidden=(8,)), data, epochs=3, batch_size=32, lr=1e-3, val_fraction=0.25,
             seed=0, progress_bar=True, log_fn=lambda d, step: step and shown.append(
                 (bars[0].n, bars[0].format_dict["postfix"])))
    assert len(bars) == 1 and bars[0].total == 3 and bars[0].n == 3
    assert [n for n, _ in shown] == [1, 2, 3]
    assert all("loss=" in postfix for _, postfix in shown)  # each epoch's loss beside its count


# ----------------------------------------------------------------------------- expert
EXPERT = dict(track_names=["generated_0"], num_pairs=120, seed=3, shard_size=40,
              progress_bar=False)


def _problem(cfgs, expert_max_evals=60):
    from torchrl_warmstart.problems import make_problem

    env_cfg, solver_cfg = cfgs
    return make_problem(env_cfg, solver_cfg, {"max_evals": expert_max_evals, "stop": None})


def _all_tensors(td: TensorDict) -> dict:
    return {k: v for k, v in td.items(include_nested=True, leaves_only=True)}


def _assert_same(a: TensorDict, b: TensorDict) -> None:
    ta, tb = _all_tensors(a), _all_tensors(b)
    assert set(ta) == set(tb)
    for k in ta:
        assert torch.equal(ta[k], tb[k]), k


@pytest.fixture(scope="module")
def expert_dir(cfgs, tmp_path_factory):
    out = tmp_path_factory.mktemp("expert") / "data"
    collect_expert_data(_problem(cfgs), out_dir=out, **EXPERT)
    return out


def test_expert_collection_layout_and_labels(expert_dir):
    assert sorted(p.name for p in expert_dir.glob("shard_*.pt")) == [shard_name(i) for i in range(3)]
    manifest = json.loads((expert_dir / MANIFEST).read_text())
    assert manifest["complete"] and manifest["num_pairs"] == 120 and manifest["seed"] == 3
    assert [s["file"] for s in manifest["shards"]] == [shard_name(i) for i in range(3)]
    assert manifest["config"]["expert"] == {"max_evals": 60, "stop": None}
    assert manifest["config"]["problem"] == "path_tracking"
    stats = manifest["expert_stats"]["generated_0"]
    assert stats["steps"] == 120 and stats["episodes"] >= 3
    data = load_expert_data(expert_dir)
    assert data.batch_size == (120,)
    assert data["observation"].shape == (120, OBS)
    assert data["state"].shape == (120, 4) and data["xte"].shape == (120, 1)
    sol = data["expert", "solution"]
    assert sol.shape == (120, H, 2) and (sol.abs() <= HIGH + 1e-6).all()
    assert data["expert", "valid"].all()
    assert (data["expert", "n_evals"] == 60).all()  # no early stop, full cap
    # the label's first control is what the plant applied: the next observation's last control
    ep = data["episode"]
    same = (ep["shard"][1:] == ep["shard"][:-1]) & (ep["id"][1:] == ep["id"][:-1])
    same = same.reshape(-1)
    assert same.sum() > 100
    applied = sol[:-1, 0][same]
    assert torch.allclose(data["observation"][1:, 3:5][same], applied, atol=1e-6)
    # each shard starts a fresh episode from rest
    starts = data["episode", "step"].reshape(-1)[::40]
    assert (starts == 0).all()


def test_expert_resume_reproduces_identical_data(expert_dir, cfgs, tmp_path):
    reference = load_expert_data(expert_dir)
    out = tmp_path / "resume"
    shutil.copytree(expert_dir, out)
    kept = {i: (out / shard_name(i)).stat().st_mtime_ns for i in range(2)}
    (out / shard_name(2)).unlink()  # as if interrupted during the last shard
    collect_expert_data(_problem(cfgs), out_dir=out, **EXPERT)
    assert {i: (out / shard_name(i)).stat().st_mtime_ns for i in range(2)} == kept
    _assert_same(load_expert_data(out), reference)
    # a different setting in the same directory is refused
    with pytest.raises(ValueError, match="other settings"):
        collect_expert_data(_problem(cfgs), out_dir=out, **{**EXPERT, "seed": 4})


def test_expert_two_workers_same_data(expert_dir, cfgs, tmp_path):
    out = collect_expert_data(_problem(cfgs), out_dir=tmp_path / "w2", n_workers=2, **EXPERT)
    _assert_same(load_expert_data(out), load_expert_data(expert_dir))


def test_load_expert_data_errors(expert_dir, tmp_path):
    with pytest.raises(FileNotFoundError, match="no expert data directory"):
        load_expert_data(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="manifest.json"):
        load_expert_data(tmp_path / "empty")
    broken = tmp_path / "broken"
    shutil.copytree(expert_dir, broken)
    (broken / shard_name(1)).write_bytes(b"\x00garbage")
    with pytest.raises(ValueError, match=shard_name(1)):
        load_expert_data(broken)


def test_numpy_twin_matches_the_torch_policy_batched_and_single():
    from tensordict import TensorDict

    from torchrl_warmstart.learning.fast_policy import NumpyWarmStart
    from torchrl_warmstart.learning.policy import make_policy

    torch.manual_seed(0)
    pol = make_policy(25, 25, torch.tensor([1.2, 5.0]), hidden=(64, 64))
    pol.module.normalizer.fit(torch.randn(100, 25) * 3 + 1)
    fast = NumpyWarmStart(pol)
    for shape in ([], [7]):
        td = TensorDict({"observation": torch.randn(*shape, 25) * 5}, shape)
        with torch.no_grad():
            ref = pol(td.clone())["action"]
        got = fast(td.clone())["action"]
        assert got.shape == ref.shape and got.dtype == torch.float32
        assert torch.allclose(got, ref, atol=1e-5)
    with pytest.raises(TypeError, match="WarmStartMLP"):
        NumpyWarmStart(torch.nn.Linear(2, 2))
