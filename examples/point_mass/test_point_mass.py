"""The point-mass problem's own tests: the library's conformance suite, and training.

Run from the repository root: ``python -m pytest examples/point_mass`` (pytest puts this
directory on ``sys.path``, so ``env.name: point_mass:PointMassProblem`` imports).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from torchrl_warmstart.config import conf_dir
from torchrl_warmstart.testing import ConformanceCase, ProblemConformance
from torchrl_warmstart.train import run_training

from point_mass import PointMassProblem

CONF = Path(__file__).resolve().parent / "conf"


def _group(group: str, option: str = "point_mass", **overrides) -> dict:
    return {**OmegaConf.to_container(OmegaConf.load(CONF / group / f"{option}.yaml")),
            **overrides}


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


class TestPointMassConformance(ProblemConformance):
    @pytest.fixture(scope="class")
    def case(self):
        problem = PointMassProblem(_group("env"), _group("solver", max_evals=20),
                                   _group("expert", max_evals=40))
        return ConformanceCase(problem, scene="circle")


class TestPointMassMPPIConformance(ProblemConformance):
    """The same callables under MPPI: only the solver and expert groups differ."""

    @pytest.fixture(scope="class")
    def case(self):
        problem = PointMassProblem(_group("env"), _group("solver", "point_mass_mppi", num_samples=16),
                                   _group("expert", "point_mass_mppi", num_samples=32))
        return ConformanceCase(problem, scene="circle")


def test_cobyla_and_mppi_evaluate_a_plan_alike():
    """One definition, three backends: the compiled COBYLA kernel, the torch MPPI model and
    the plan cost agree on the cost of the same plan."""
    cobyla = PointMassProblem(_group("env"), _group("solver", blocking=None))
    mppi = PointMassProblem(_group("env"), _group("solver", "point_mass_mppi"))
    env = cobyla.make_env(cobyla.load_scenes(["eight"]), seed=0)
    env.reset()
    query = env.base_env.mpc_query()
    plan = np.random.default_rng(0).uniform(-4, 4, (15, 2))
    c_cobyla = cobyla.make_solver().evaluate_plan(query, plan)
    c_mppi = mppi.make_solver().evaluate_plan(query, plan)
    np.testing.assert_allclose(c_cobyla, c_mppi, rtol=1e-5)
    scenes = cobyla.load_scenes(["eight"])
    td = TensorDict(cobyla.encode_query(query, scenes), []).unsqueeze(0)
    cost, quality = cobyla.plan_cost(["eight"])(td, torch.as_tensor(plan)[None])  # torch twin
    np.testing.assert_allclose([cost.item(), quality.item()], c_cobyla, rtol=1e-10)


def test_trains_end_to_end(tmp_path):
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("train", overrides=[f"hydra.searchpath=[file://{CONF}]", "+exp=point_mass",
                                          "progress_bar=false", f"data.dir={tmp_path / 'data'}"])
    result = run_training(cfg, tmp_path / "run")
    assert (tmp_path / "run" / "policy.pt").is_file()
    assert result["bc"]["train/bc_val_loss"] < result["bc"]["train/bc_val_loss_initial"]
    assert {a["method"] for a in result["eval"]} == {"learned", "zeros", "previous"}
    assert {a["scene"] for a in result["eval"]} == {"circle", "eight", "fast_circle"}
    zeros = {a["scene"]: a for a in result["eval"] if a["method"] == "zeros"}
    assert zeros["circle"]["success"] == 1  # the MPC tracks the slow circle from rest
