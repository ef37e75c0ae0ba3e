from __future__ import annotations

import pytest
from omegaconf import OmegaConf

from torchrl_warmstart.config import load_group
from torchrl_warmstart.config.builders import ConfigError, make_env, make_solver, make_warmstart
from torchrl_warmstart.problems.path_tracking.tracks import generate_track

ENV = OmegaConf.load("conf/env/f1tenth.yaml")
SOLVER = load_group("solver", "cobyla")


def test_unknown_keys_are_named():
    bad = OmegaConf.merge(SOLVER, {"max_evls": 3})
    with pytest.raises(ConfigError, match=r"\['max_evls'\] in config group 'solver'"):
        make_solver(bad, ENV)
    bad = OmegaConf.merge(SOLVER, {"weights": {"xtee": 1.0}})
    with pytest.raises(ConfigError, match=r"\['xtee'\] in solver.weights"):
        make_solver(bad, ENV)
    with pytest.raises(ConfigError, match="'env'"):
        make_solver(SOLVER, OmegaConf.merge(ENV, {"wheel_base": 3.0}))


def test_bad_values_are_named():
    with pytest.raises(ConfigError, match="backend 'fortran'"):
        make_solver(OmegaConf.merge(SOLVER, {"backend": "fortran"}), ENV)
    with pytest.raises(ConfigError, match="reward_mode"):
        make_env(ENV, OmegaConf.merge(SOLVER, {"reward_mode": "speed"}), [generate_track(0)])
    with pytest.raises(ConfigError, match="unknown warm start"):
        make_warmstart("ours")


def test_env_from_config_uses_the_config_values():
    env = make_env(ENV, OmegaConf.merge(SOLVER, {"max_evals": 77}), [generate_track(0)], seed=0)
    assert env.transform.solver.max_evals == 77
    assert env.base_env.params.wheelbase == 2.89
    assert float(env.action_spec.space.high[0, 0]) == pytest.approx(float(ENV.steer_max)) == pytest.approx(1.4)
