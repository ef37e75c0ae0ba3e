"""The path-tracking value head (the per-state target of the near_target stop rule)."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.fit_value_head import main
from torchrl_warmstart.problems.path_tracking.value import (fit_value_head, load_value_head,
                                                            query_observation,
                                                            save_value_head)


def test_query_observation_is_the_envs_observation(gen_track):
    from torchrl_warmstart.problems.path_tracking.env import PathTrackingEnv

    env = PathTrackingEnv(gen_track, seed=0)
    td = env.reset()
    for k in range(30):
        obs = query_observation(env.mpc_query())
        # (at reset the pose sits exactly on the loop's closing vertex, where the last and the
        # first segment tie; from the first step on both resolve the same segment)
        if k > 0:
            assert np.allclose(obs, td["observation"].numpy(), atol=1e-5), k
        td.set("action", torch.tensor([0.05 * np.sin(k), 2.0]))
        td = env.step(td)["next"]


def test_fit_learns_the_quantile_and_round_trips(tmp_path):
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(1500, 5)).astype(np.float32)
    # log-normal noise around a cost that grows with the first feature (|xte| in the env)
    cost = np.exp(1.5 * obs[:, 0] + 0.3 * rng.normal(size=1500))
    head, rep = fit_value_head(obs, cost, quantile=0.8, hidden=(32,), epochs=400)
    low, rep_low = fit_value_head(obs, cost, quantile=0.2, hidden=(32,), epochs=400)
    # held out: about the requested share of costs at or below the prediction
    assert 0.6 <= rep["val_coverage"] <= 0.95 and rep["val_corr"] > 0.9
    assert 0.05 <= rep_low["val_coverage"] <= 0.4
    assert np.all(head.predict_cost(obs[:200]) >= low.predict_cost(obs[:200]) * 0.9)
    path = save_value_head(head, tmp_path / "head.pt", rep)
    again = load_value_head(path)
    assert np.allclose(again.predict_cost(obs[:50]), head.predict_cost(obs[:50]), rtol=1e-5)
    # the numpy twin is the torch module
    with torch.no_grad():
        ref = torch.exp(head(torch.as_tensor(obs[:50]))).numpy() - head.config["offset"]
    assert np.allclose(head.predict_cost(obs[:50]), ref, rtol=1e-4, atol=1e-6)
    with pytest.raises(ValueError, match="quantile"):
        fit_value_head(obs, cost, quantile=1.0)


def test_missing_or_wrong_value_head_names_the_fix(tmp_path):
    with pytest.raises(ConfigError, match="fit_value_head --out"):
        load_value_head(tmp_path / "none.pt")
    torch.save({"weights": 1}, tmp_path / "bad.pt")
    with pytest.raises(ConfigError, match="not a value head"):
        load_value_head(tmp_path / "bad.pt")


def test_the_value_head_fits_on_training_tracks_only(tmp_path, capsys):
    # one error: line and exit 2, not a traceback (issue 29 item 8)
    assert main(["--out", str(tmp_path / "h.pt"), "--tracks", "Zandvoort", "Nuerburgring"]) == 2
    assert "zero-shot" in capsys.readouterr().err


def _problem(stop):
    from omegaconf import OmegaConf

    from torchrl_warmstart.config import load_group
    from torchrl_warmstart.problems import make_problem

    solver = OmegaConf.to_container(load_group("solver", "cobyla"), resolve=True)
    solver["stop"] = stop
    return make_problem(OmegaConf.to_container(load_group("env", "f1tenth"), resolve=True), solver,
                        OmegaConf.to_container(load_group("expert", "cobyla"), resolve=True))


def test_the_problem_wraps_a_near_target_solver_with_the_shipped_head(gen_track):
    import yaml

    from torchrl_warmstart.infra.config_files import conf_dir
    from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery
    from torchrl_warmstart.mpc.targeted import StopTargetSolver

    cfg = yaml.safe_load((conf_dir() / "solver" / "stop" / "near_target.yaml").read_text())
    problem = _problem(cfg)
    solver = problem.make_solver(budget=100)
    assert isinstance(solver, StopTargetSolver) and solver.max_evals == 100
    q = PathTrackingQuery(gen_track, np.r_[gen_track.pose_at(12.0), 6.0], np.zeros(2))
    res = solver.solve(q, np.zeros((25, 2)))
    target = res.info["stop_target"]
    assert np.isfinite(target) and target >= 0 and q.stop_target == target
    limit = (1 + cfg["rel_tol"]) * target + cfg["abs_tol"]
    assert res.cost <= limit if res.early_stop else res.n_evals == 100
    # the expert never gets a stop rule, hence no wrapper
    assert not isinstance(problem.make_expert(), StopTargetSolver)
    with pytest.raises(ConfigError, match="value_head"):
        _problem({k: v for k, v in cfg.items() if k != "value_head"}).make_solver(budget=10)
