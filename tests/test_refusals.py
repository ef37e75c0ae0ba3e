"""Issue 21: what must be refused is refused before any work, naming the key and the fix
(cases 7, 8, 9, 11, 12, 14, 15, 16)."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from torchrl_warmstart.config import load_group
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.learning.checkpoint import load_checkpoint, load_policy, save_checkpoint
from torchrl_warmstart.learning.policy import make_policy
from torchrl_warmstart.train import run_training

REPO = Path(__file__).resolve().parents[1]
CONF = str(REPO / "conf")


def _compose(name, *overrides):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        return compose(name, overrides=list(overrides))


def _train_cfg(tmp_path, *overrides):
    return _compose("train", "+exp=smoke", "progress_bar=false", f"data.dir={tmp_path / 'data'}",
                    *overrides)


# ----------------------------------------------------------------------------- train (8, 12, 16)
@pytest.mark.parametrize("override, match", [
    ("loss.gamma=2.0", r"loss\.gamma=2\.0 must lie in \[0, 1\)"),
    ("loss.gamma=-0.1", r"loss\.gamma"),
    ("loss.tau=3", r"loss\.tau=3(\.0)? must lie in \(0, 1\]"),
    ("loss.tau=0", r"loss\.tau"),
    ("loss.actor_lr=-1e-3", r"loss\.actor_lr=-0\.001 must lie in > 0"),
    ("loss.critic_lr=0", r"loss\.critic_lr"),
    ("bc.lr=-1", r"bc\.lr"),
    ("collector.exploration_sigma_init=-0.5", r"collector\.exploration_sigma_init=-0\.5"),
    ("collector.utd_ratio=0", r"collector\.utd_ratio"),
    ("threads=0", r"threads=0 must be an integer >= 1"),
    ("solver.rhobeg=0", r"solver\.rhobeg=0"),
    ("solver.rhoend=-1", r"solver\.rhoend"),
    ("expert.rhobeg=0", r"expert\.rhobeg=0"),
    ("expert.max_evals=0", r"expert\.max_evals=0 must be >= 1"),
    ("+device=cuda", r"device='cuda'.*removed"),
    ("+device=banana", r"device='banana'.*removed"),
    ("solver=mppi", r"solver=mppi.*path_tracking.*solver=cobyla"),
])
def test_bad_training_values_are_refused_before_any_work(tmp_path, override, match):
    run = tmp_path / "run"
    with pytest.raises(ConfigError, match=match) as info:
        run_training(_train_cfg(tmp_path, override), run)
    assert "unknown key" not in str(info.value) or "device" in override
    assert not (tmp_path / "data").exists() and not (run / "run_state.json").exists()


def test_the_device_key_is_gone_from_the_train_config():
    cfg = _compose("train", "+exp=smoke")
    assert "device" not in cfg  # never read: removed (infra/config_schema.py REMOVED_KEYS says why)


def test_nav_problem_with_the_race_solver_says_the_solver_does_not_fit(tmp_path):
    with pytest.raises(ConfigError, match=r"solver=cobyla.*navigation.*solver=mppi"):
        run_training(_compose("train", "+exp=nav_smoke", "solver=cobyla", "progress_bar=false",
                              f"data.dir={tmp_path / 'data'}"), tmp_path / "run")
    assert not (tmp_path / "data").exists()


def test_resume_with_overwrite_is_refused(tmp_path):
    """Case 2: the two flags together used to skip both the config check and the deletion."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "run_state.json").write_text('{"run_key": "abc", "bc_done": true}')
    with pytest.raises(ConfigError, match="resume=true and overwrite=true contradict"):
        run_training(_train_cfg(tmp_path, "resume=true", "overwrite=true", "loss.lambda_=0.5"),
                     run)
    assert (run / "run_state.json").read_text() == '{"run_key": "abc", "bc_done": true}'


def test_finetune_state_error_suggests_a_fix_that_is_accepted(tmp_path):
    from torchrl_warmstart.learning.finetune_state import FinetuneStateError, load_finetune_state

    bad = tmp_path / "finetune_state.pt"
    bad.write_bytes(os.urandom(500))
    with pytest.raises(FinetuneStateError) as info:
        load_finetune_state(bad)
    msg = str(info.value)
    assert "resume=false" not in msg and "overwrite=true" in msg and str(bad) in msg


# ----------------------------------------------------------------------------- evaluate (7, 16)
def _eval_cfg(**kw):
    c = {"env": OmegaConf.to_container(load_group("env", "f1tenth")),
         "solver": OmegaConf.to_container(load_group("solver", "cobyla")),
         "tracks": ["generated_0"], "methods": ["zeros"], "caps": [20], "seeds": [0],
         "checkpoint": None, "max_steps": 3, "n_jobs": 1, "progress_bar": False}
    c.update(kw)
    return c


def test_evaluate_refuses_an_unknown_key(tmp_path):
    from torchrl_warmstart.evaluate import evaluate

    cfg = _compose("evaluate", "+bogus=1", "tracks=[generated_0]", "seeds=[0]", "caps=[20]",
                   "max_steps=3", f"output_dir={tmp_path / 'out'}")
    with pytest.raises(ConfigError, match=r"unknown config key\(s\) \['bogus'\] for evaluate"):
        evaluate(cfg, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_evaluate_refuses_threads_zero_in_its_own_words(tmp_path):
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-m", "torchrl_warmstart.evaluate", "threads=0",
                          "tracks=[generated_0]", f"output_dir={tmp_path / 'o'}"],
                         capture_output=True, text=True, cwd=REPO, timeout=300,
                         env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert res.returncode == 2
    assert "threads=0 must be an integer >= 1" in res.stderr and "Traceback" not in res.stderr
    assert "set_num_threads" not in res.stderr


def test_empty_seeds_example_is_a_seed(tmp_path):
    from torchrl_warmstart.evaluate import evaluate

    with pytest.raises(ConfigError, match=r"seeds is empty.*seeds=\[0\]"):
        evaluate(_eval_cfg(seeds=[]), tmp_path)


def _copy_shipped(name, tmp_path):
    dst = tmp_path / f"{name}.pt"
    shutil.copyfile(REPO / "assets" / "policies" / name / "policy.pt", dst)
    return dst


def test_checkpoint_of_the_other_problem_names_the_env_option(tmp_path):
    from torchrl_warmstart.evaluate import evaluate

    nav = _copy_shipped("nav_mppi", tmp_path)
    with pytest.raises(ConfigError) as info:
        evaluate(_eval_cfg(methods=["learned"], checkpoint=str(nav)), tmp_path / "o")
    assert "env=f1tenth" in str(info.value) and "env=navigation" not in str(info.value)
    f1 = _copy_shipped("f1_cobyla", tmp_path)
    nav_cfg = _eval_cfg(methods=["learned"], checkpoint=str(f1), tracks=["straight_0"],
                        env=OmegaConf.to_container(load_group("env", "nav")),
                        solver=OmegaConf.to_container(load_group("solver", "mppi")))
    with pytest.raises(ConfigError) as info:
        evaluate(nav_cfg, tmp_path / "o2")
    assert "env=nav " in str(info.value) + " " and "env=navigation" not in str(info.value)


# ----------------------------------------------------------------------------- checkpoints (9, 16)
def test_checkpoint_with_nan_weights_and_a_valid_checksum_is_refused(tmp_path):
    policy = make_policy(25, 25, torch.tensor([1.2, 5.0]), hidden=(8,))
    with torch.no_grad():
        next(policy.module.parameters())[0, 0] = float("nan")
    f = save_checkpoint(tmp_path / "policy.pt", policy)
    with pytest.raises(ValueError, match=r"non-finite.*mlp"):
        load_policy(f)


def test_random_bytes_checkpoint_error_has_no_torch_advice(tmp_path):
    f = tmp_path / "policy.pt"
    f.write_bytes(np.random.default_rng(0).bytes(3000))
    with pytest.raises(ValueError) as info:
        load_checkpoint(f)
    msg = str(info.value)
    assert "corrupt or not a torch checkpoint" in msg and "weights_only" not in msg
    assert "python -m torchrl_warmstart.train" in msg


# ----------------------------------------------------------------------------- solver guesses (11)
def test_complex_and_bool_guesses_are_refused():
    from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery
    from torchrl_warmstart.problems import make_problem
    from torchrl_warmstart.problems.path_tracking.tracks.registry import get_track

    problem = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"))
    solver = problem.make_solver(budget=5)
    track = get_track("generated_0")
    q = PathTrackingQuery(track, np.r_[track.pose_at(10.0), 5.0], np.zeros(2))
    with pytest.raises(TypeError, match="complex"):
        solver.solve(q, np.zeros((25, 2)) + 0.1j)
    with pytest.raises(TypeError, match="bool"):
        solver.solve(q, np.ones((25, 2), dtype=bool))
    assert solver.solve(q, np.zeros((25, 2), dtype=np.float32)).solution.shape == (25, 2)
    assert solver.solve(q, np.zeros((25, 2), dtype=np.int64)).solution.shape == (25, 2)


# ----------------------------------------------------------------------------- frontier (14)
@pytest.mark.parametrize("override, match", [
    ("warmstart=all", r"pretrained:nav_mppi.*navigation problem"),
    ("candidate=learnd", r"candidate='learnd'.*choose from"),
    ("baseline=prev", r"baseline='prev'"),
    ("reference_cap=7", r"reference_cap=7 is not in caps"),
    ("+bogus=1", r"unknown config key\(s\) \['bogus'\] for frontier"),
])
def test_frontier_refuses_before_any_lap(tmp_path, override, match, monkeypatch):
    from torchrl_warmstart import frontier

    def no_laps(*a, **k):
        raise AssertionError("a lap ran before the config was checked")

    monkeypatch.setattr(frontier, "closed_loop_ladder", no_laps)
    cfg = _compose("frontier", override, "warmstart.checkpoint=pretrained:nav_mppi",
                   "progress_bar=false") if override == "warmstart=all" else \
        _compose("frontier", override, "progress_bar=false")
    with pytest.raises(ConfigError, match=match):
        frontier.run_frontier(cfg, tmp_path / "out")


# ----------------------------------------------------------------------------- calibrate, export (15)
@pytest.mark.parametrize("argv, option", [
    (["--cost-quantile", "2.0"], "--cost-quantile"),
    (["--quality-quantile", "-0.1"], "--quality-quantile"),
    (["--states", "0"], "--states"),
    (["--expert-cap", "0"], "--expert-cap"),
])
def test_calibrate_refuses_bad_arguments_before_solving(argv, option, capsys, monkeypatch):
    from torchrl_warmstart import calibrate

    monkeypatch.setattr("torchrl_warmstart.problems.calibration.closed_loop_queries",
                        lambda *a, **k: (_ for _ in ()).throw(AssertionError("solved")))
    with pytest.raises(SystemExit) as info:
        calibrate.main(argv)
    assert info.value.code == 2 and option in capsys.readouterr().err


@pytest.mark.parametrize("argv, option", [
    (["--samples", "0"], "--samples"), (["--atol", "-1"], "--atol"), (["--rtol", "-1"], "--rtol"),
])
def test_export_refuses_bad_check_arguments(tmp_path, argv, option, capsys):
    from torchrl_warmstart.export import main

    ckpt = save_checkpoint(tmp_path / "p.pt", make_policy(25, 25, torch.tensor([1.2, 5.0]),
                                                          hidden=(8,)))
    with pytest.raises(SystemExit) as info:
        main([str(ckpt), "--format", "torchscript", "--out", str(tmp_path / "p.ts"), "--check",
              *argv])
    assert info.value.code == 2 and option in capsys.readouterr().err
    assert not (tmp_path / "p.ts").exists()
