"""Conformance of every built-in problem to the :class:`Problem` contract.

The checks are the library's (:class:`torchrl_warmstart.testing.ProblemConformance`, which
a user's own tests subclass for their problem); this file runs them for each name of
``available_problems()`` with that problem's small configs (:data:`CASES`), plus each
problem's smoke training end to end.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from torchrl_warmstart.config import load_group
from torchrl_warmstart.problems import Problem, available_problems, make_problem
from torchrl_warmstart.testing import ConformanceCase, ProblemConformance

CONF = str(Path(__file__).resolve().parents[2] / "conf")


@dataclass(frozen=True)
class ProblemCase:
    """A problem's small configs for the conformance checks.

    Attributes:
        env, solver, expert: ``(conf group option, overrides)`` of the three groups.
        scene: one training scene.
        smoke_exp: the ``+exp=`` option of its end-to-end smoke training.
        smoke_slow: the smoke training is marked slow (covered by its own end-to-end test).
    """

    env: tuple[str, dict]
    solver: tuple[str, dict]
    expert: tuple[str, dict]
    scene: str
    smoke_exp: str
    smoke_slow: bool = False


CASES: dict[str, ProblemCase] = {
    "path_tracking": ProblemCase(env=("f1tenth", {}), solver=("cobyla", {"max_evals": 20}),
                                 expert=("cobyla", {"max_evals": 30}), scene="generated_0",
                                 smoke_exp="smoke", smoke_slow=True),
    "navigation": ProblemCase(env=("nav", {}),
                              solver=("mppi", {"num_samples": 16, "device": "cpu"}),
                              expert=("mppi", {"num_samples": 32, "iterations": 1}),
                              scene="straight_0", smoke_exp="nav_smoke", smoke_slow=True),
    "pendulum": ProblemCase(env=("pendulum", {}), solver=("pendulum_mppi", {"num_samples": 32}),
                            expert=("pendulum_mppi", {"num_samples": 64, "iterations": 1}),
                            scene="default", smoke_exp="pendulum_smoke"),
}


def _group(group: str, option: str, overrides: dict) -> dict:
    cfg = OmegaConf.to_container(load_group(group, option), resolve=True)
    cfg.update(overrides)
    return cfg


def _case(name: str) -> ProblemCase:
    if name not in CASES:
        pytest.fail(f"problem {name!r} is registered but has no conformance case: add its small "
                    f"configs to CASES in {__file__}")
    return CASES[name]


@pytest.fixture(scope="module", params=available_problems())
def problem_case(request) -> tuple[Problem, ProblemCase]:
    c = _case(request.param)
    problem = make_problem(_group("env", *c.env), _group("solver", *c.solver),
                           _group("expert", *c.expert))
    return problem, c


@pytest.mark.usefixtures("one_torch_thread")
class TestProblemConformance(ProblemConformance):
    """The library's conformance suite (:mod:`torchrl_warmstart.testing`), once per problem."""

    @pytest.fixture(scope="class")
    def case(self, problem_case) -> ConformanceCase:
        problem, c = problem_case
        return ConformanceCase(problem, c.scene)

    def test_name_matches_the_env_group(self, problem_case):
        problem, c = problem_case
        assert problem.name in available_problems()
        assert problem.name == _group("env", *c.env)["name"]


def _smoke_params():
    out = []
    for name in available_problems():
        c = CASES.get(name)
        marks = (pytest.mark.slow,) if c is not None and c.smoke_slow else ()
        out.append(pytest.param(name, marks=marks, id=name))
    return out


@pytest.mark.usefixtures("one_torch_thread")
@pytest.mark.parametrize("name", _smoke_params())
def test_smoke_training_end_to_end(name, tmp_path):
    """``+exp=<smoke>``: expert data -> BC -> fine-tune -> evaluation of every method."""
    from torchrl_warmstart.train import run_training

    c = _case(name)
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("train", overrides=[f"+exp={c.smoke_exp}", "progress_bar=false",
                                          f"data.dir={tmp_path / 'data'}"])
    result = run_training(cfg, tmp_path / "run")
    assert (tmp_path / "run" / "policy.pt").is_file()
    assert result["bc"]["train/bc_val_loss"] < result["bc"]["train/bc_val_loss_initial"]
    assert result["rl"]["frames"] >= int(cfg.collector.total_frames)
    assert {a["method"] for a in result["eval"]} == {"learned", *cfg.eval.baselines}
    scenes = set(cfg.eval.scenes) | set(cfg.eval.zero_shot_scenes)
    assert {a["scene"] for a in result["eval"]} == scenes
