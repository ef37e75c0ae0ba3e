"""ONNX / TorchScript export of the warm-start policy: round trips for both domains, the
command line and its check, and a clear error when the ONNX packages are missing."""
from __future__ import annotations

import importlib.util
import json
import warnings

import numpy as np
import pytest
import torch

from torchrl_warmstart import export as export_mod
from torchrl_warmstart.problems.navigation.env import navigation_observation_size
from torchrl_warmstart.export import (ExportedWarmStart, check_export, export_policy,
                                      load_exported, main)
from torchrl_warmstart.learning.checkpoint import save_checkpoint
from torchrl_warmstart.learning.policy import make_policy
from torchrl_warmstart.problems.navigation.problem import NavigationProblem

HAVE_ONNX = all(importlib.util.find_spec(m) is not None
                for m in ("onnx", "onnxscript", "onnxruntime"))
FORMATS = ["torchscript", pytest.param("onnx", marks=pytest.mark.skipif(
    not HAVE_ONNX, reason="pip install -e .[export]"))]
# (observation size, control bounds) of each domain: path tracking 5 + 2 x 10 lookahead
# points, navigation 8 + 16 beams (conf/env/f1tenth.yaml, conf/env/nav.yaml)
DOMAINS = {"path_tracking": (25, (1.2, 5.0)),
           "navigation": (navigation_observation_size(16), (0.6, 5.0))}


def _policy(domain: str, seed: int = 0):
    obs_dim, high = DOMAINS[domain]
    torch.manual_seed(seed)
    policy = make_policy(obs_dim, 25, torch.tensor(high), hidden=(64, 64))
    # a fitted normalizer, so that folding it into the graph is actually exercised
    policy.module.normalizer.fit(torch.randn(500, obs_dim) * torch.linspace(0.1, 8.0, obs_dim)
                                 + torch.linspace(-3.0, 3.0, obs_dim))
    return policy.eval()


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("domain", sorted(DOMAINS))
def test_export_round_trip_matches_the_torch_policy(domain, fmt, tmp_path):
    policy = _policy(domain)
    ckpt = save_checkpoint(tmp_path / "policy.pt", policy)
    out = export_policy(ckpt, tmp_path / f"policy.{fmt}", fmt)
    assert check_export(out, policy, fmt) <= 1e-5
    obs_dim, high = DOMAINS[domain]
    run = load_exported(out, fmt)
    guess = run(np.full((3, obs_dim), 1e6, dtype=np.float32))  # far outside: clipped, bounded
    assert guess.shape == (3, 25, 2) and np.isfinite(guess).all()
    assert (np.abs(guess) <= np.asarray(high, dtype=np.float32) + 1e-6).all()
    # a different policy is caught by the check
    assert check_export(out, _policy(domain, seed=1), fmt) > 1e-3


@pytest.mark.skipif(not HAVE_ONNX, reason="pip install -e .[export]")
def test_onnx_file_names_its_input_output_and_layout(tmp_path):
    import onnx
    import onnxruntime as ort

    out = export_policy(_policy("navigation"), tmp_path / "nav.onnx", "onnx",
                        controls=NavigationProblem.control_names)
    sess = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    (inp,), (outp,) = sess.get_inputs(), sess.get_outputs()
    assert inp.name == "observation" and inp.type == "tensor(float)" and inp.shape[1] == 24
    assert outp.name == "action" and outp.shape[1:] == [25, 2]
    meta = {p.key: p.value for p in onnx.load(str(out)).metadata_props}
    assert meta["obs_dim"] == "24" and meta["horizon"] == "25"
    assert meta["controls"] == "steer,throttle" and meta["action_high"] == "0.600000024,5"


def test_torchscript_file_carries_its_metadata(tmp_path):
    out = export_policy(_policy("path_tracking"), tmp_path / "p.ts", "torchscript")
    extra = {"meta.json": ""}
    with warnings.catch_warnings():  # torch marks torch.jit deprecated
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.jit.load(str(out), _extra_files=extra)
    assert json.loads(extra["meta.json"])["output_shape"] == "batch,25,2"


@pytest.mark.parametrize("fmt", FORMATS)
def test_cli_exports_checks_and_fails_on_mismatch(fmt, tmp_path, monkeypatch, capsys):
    ckpt = save_checkpoint(tmp_path / "policy.pt", _policy("path_tracking"))
    out = tmp_path / f"p.{fmt}"
    assert main([str(ckpt), "--format", fmt, "--out", str(out), "--check"]) == 0
    text = capsys.readouterr().out
    assert "(batch, 25)" in text and "(batch, 25, 2)" in text and "ok" in text

    class Off(ExportedWarmStart):  # an exporter bug: the graph drifts from the policy
        def forward(self, observation: torch.Tensor) -> torch.Tensor:
            x = ((observation - self.mean) / self.std).clamp(-self.clip, self.clip)
            y = torch.tanh(self.mlp(x)).reshape(-1, self.horizon, self.control_dim)
            return y * self.action_high + 1e-3

    monkeypatch.setattr("torchrl_warmstart.learning.policy.ExportedWarmStart", Off)
    assert main([str(ckpt), "--format", fmt, "--out", str(tmp_path / f"bad.{fmt}"),
                 "--check"]) == 1
    assert "MISMATCH" in capsys.readouterr().out


def test_missing_onnx_packages_name_the_extra(tmp_path, monkeypatch, capsys):
    real = importlib.util.find_spec
    monkeypatch.setattr(export_mod.importlib.util, "find_spec",
                        lambda name, *a: None if name.startswith("onnx") else real(name, *a))
    with pytest.raises(ImportError, match=r"pip install -e \.\[export\].*torchscript"):
        export_policy(_policy("path_tracking"), tmp_path / "p.onnx", "onnx")
    assert not (tmp_path / "p.onnx").exists()
    ckpt = save_checkpoint(tmp_path / "policy.pt", _policy("path_tracking"))
    assert main([str(ckpt), "--format", "onnx", "--out", str(tmp_path / "p.onnx")]) == 2
    assert ".[export]" in capsys.readouterr().err


def test_cli_missing_checkpoint_says_how_to_train(tmp_path, capsys):
    assert main([str(tmp_path / "nope.pt"), "--format", "torchscript", "--out",
                 str(tmp_path / "x.ts")]) == 2
    assert "torchrl_warmstart.train" in capsys.readouterr().err


def test_control_names_come_from_the_checkpoints_problem(tmp_path):
    from torchrl_warmstart.export import control_names, export_metadata

    run = tmp_path / "run"
    run.mkdir()
    ckpt = save_checkpoint(run / "policy.pt", _policy("path_tracking"))
    assert control_names(ckpt, 2) == ("u0", "u1")  # no config beside it: generic names
    (run / "config.yaml").write_text("env:\n  name: path_tracking\n")
    assert control_names(ckpt, 2) == ("steer", "throttle")
    assert control_names("pretrained:f1_cobyla", 2) == ("steer", "throttle")
    module = ExportedWarmStart(_policy("path_tracking"))
    assert export_metadata(module, None, ["a", "b"])["controls"] == "a,b"
    with pytest.raises(ValueError, match="names 1 controls"):
        export_metadata(module, None, ["a"])



def _residual_policy(seed: int = 0):
    """A navigation residual policy (``policy.residual=true``) with a fitted normalizer and a
    trained-looking last layer (an untrained one is the shifted previous plan exactly)."""
    obs_dim, high = DOMAINS["navigation"]
    torch.manual_seed(seed)
    policy = make_policy(obs_dim, 25, torch.tensor(high), hidden=(64, 64), residual=True)
    policy.module.normalizer.fit(torch.randn(500, obs_dim) * 3.0 + 1.0)
    torch.nn.init.normal_(policy.module.mlp[-1].weight, std=0.05)
    return policy.eval()


@pytest.mark.parametrize("fmt", FORMATS)
def test_residual_policy_exports_with_the_previous_solution_as_second_input(fmt, tmp_path):
    """The shipped safe start (``pretrained:nav_mppi_residual``) is a residual policy: its file
    takes the MPC's last solution too, shifts it as the previous start does and adds the
    correction, the same numbers as the torch policy."""
    policy = _residual_policy()
    ckpt = save_checkpoint(tmp_path / "policy.pt", policy)
    out = export_policy(ckpt, tmp_path / f"res.{fmt}", fmt)
    assert check_export(out, policy, fmt) <= 1e-5
    run = load_exported(out, fmt)
    assert run.residual and run.input_names == ("observation", "previous_solution")
    obs = np.zeros((2, 24), dtype=np.float32)
    prev = np.random.default_rng(0).uniform(-0.5, 0.5, (2, 25, 2)).astype(np.float32)
    guess = run(obs, prev)
    assert guess.shape == (2, 25, 2) and (np.abs(guess) <= np.array([0.6, 5.0]) + 1e-6).all()
    # it reads the previous solution: another one gives another guess
    assert np.abs(run(obs, prev[::-1].copy()) - guess).max() > 1e-3
    with pytest.raises(ValueError, match="previous_solution"):
        run(obs)
    # a different residual policy is caught by the check
    assert check_export(out, _residual_policy(seed=1), fmt) > 1e-3
    # an untrained residual policy's file is the previous start: the shifted solution
    fresh = make_policy(24, 25, torch.tensor([0.6, 5.0]), hidden=(8,), residual=True)
    shifted = load_exported(export_policy(fresh, tmp_path / f"fresh.{fmt}", fmt), fmt)(obs, prev)
    np.testing.assert_array_equal(shifted[:, :-1], prev[:, 1:])
    np.testing.assert_array_equal(shifted[:, -1], prev[:, -1])


def test_residual_export_metadata_and_cli_name_both_inputs(tmp_path, capsys):
    from torchrl_warmstart.export import export_metadata
    from torchrl_warmstart.learning.policy import ExportedResidualWarmStart, exported_module

    policy = _residual_policy()
    module = exported_module(policy)
    assert isinstance(module, ExportedResidualWarmStart)
    meta = export_metadata(module)
    assert meta["inputs"] == "observation,previous_solution" and meta["residual"] == "true"
    assert export_metadata(exported_module(_policy("navigation")))["inputs"] == "observation"
    with pytest.raises(TypeError, match="residual"):
        ExportedWarmStart(policy)
    ckpt = save_checkpoint(tmp_path / "policy.pt", policy)
    assert main([str(ckpt), "--format", "torchscript", "--out", str(tmp_path / "r.ts"),
                 "--check"]) == 0
    text = capsys.readouterr().out
    assert "'previous_solution' float32 (batch, 25, 2)" in text and "ok" in text
    plain = load_exported(export_policy(_policy("navigation"), tmp_path / "p.ts", "torchscript"),
                          "torchscript")
    with pytest.raises(ValueError, match="observation only"):
        plain(np.zeros((1, 24), np.float32), np.zeros((1, 25, 2), np.float32))
