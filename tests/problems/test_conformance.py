"""Conformance of every registered problem to the :class:`Problem` contract.

On the model of TorchRL's ``LossModuleTestBase``: one set of checks that every problem
must pass, run here for each name of ``available_problems()`` with that problem's small
configs (:data:`CASES`). A new problem passes this file before it is merged; register it
and add its case (small solver and expert budgets, one training scene, its smoke
experiment).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from torchrl.envs.utils import check_env_specs

from torchrl_warmstart.config import load_group
from torchrl_warmstart.envs.mpc_transform import MPC_KEYS
from torchrl_warmstart.learning.expert import collect_expert_data, load_expert_data
from torchrl_warmstart.mpc.warmstart import ZerosWarmStart
from torchrl_warmstart.problems import Episode, Problem, available_problems, make_problem
from torchrl_warmstart.problems.runner import run_episode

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
def case(request) -> tuple[Problem, ProblemCase]:
    c = _case(request.param)
    problem = make_problem(_group("env", *c.env), _group("solver", *c.solver),
                           _group("expert", *c.expert))
    return problem, c


def _env(problem: Problem, c: ProblemCase, seed: int = 0):
    return problem.make_env(problem.load_scenes([c.scene]), seed=seed)


@pytest.mark.usefixtures("one_torch_thread")
class TestProblemConformance:
    """The checks every registered problem passes (one parametrization per problem)."""

    def test_name_and_registry_agree(self, case):
        problem, c = case
        assert problem.name in available_problems()
        assert problem.name == _group("env", *c.env)["name"]
        assert problem.scene_names("train") and problem.scene_names("test")
        assert set(problem.record_fields) >= {"solve_time", "policy_time", "n_evals"}

    def test_env_specs(self, case):
        problem, c = case
        check_env_specs(_env(problem, c))

    def test_guess_round_trips_through_the_mpc_transform(self, case):
        problem, c = case
        env = _env(problem, c)
        spec = env.action_spec
        horizon, m = spec.shape[-2:]
        assert horizon == problem.make_solver().horizon
        td = env.reset()
        td.set("action", spec.rand())
        nxt = env.step(td).get("next")
        sol = nxt.get(("mpc", "solution"))
        assert sol.shape == spec.shape == torch.Size([horizon, m])
        assert env.observation_spec["mpc", "solution"].shape == spec.shape
        low, high = spec.space.low, spec.space.high
        tol = 1e-5 * (high - low).abs().clamp_min(1.0)
        assert bool(((sol >= low - tol) & (sol <= high + tol)).all())
        assert set(MPC_KEYS) <= set(nxt.get("mpc").keys())
        assert math.isfinite(float(nxt.get(("mpc", "quality"))))
        assert math.isfinite(float(nxt.get("reward")))

    def test_evaluate_plan_is_finite_and_ranks_the_solution(self, case):
        problem, c = case
        env = _env(problem, c)
        env.reset()
        query = env.base_env.mpc_query()
        solver = problem.make_expert(seed=0)
        zeros = np.zeros(tuple(env.action_spec.shape))
        cost, quality = solver.evaluate_plan(query, zeros)
        assert math.isfinite(cost) and math.isfinite(quality)
        # the plan an expert solve from zeros returns is no worse than zeros themselves
        res = solver.solve(query, zeros)
        assert res.cost <= cost + 1e-6 * max(abs(cost), 1.0)
        assert math.isfinite(res.quality)

    def test_short_rollout_records_and_summary(self, case):
        problem, c = case
        env = _env(problem, c)
        policy = ZerosWarmStart(*env.action_spec.shape[-2:])
        meta = {"track": c.scene, "method": "zeros", "cap": 1, "seed": 0}
        ep = run_episode(problem, env, policy, seed=0, max_steps=4, meta=meta)
        assert isinstance(ep, Episode) and ep.steps == 4 and ep.truncated
        assert set(problem.record_fields) <= set(ep.records)
        for k in problem.record_fields:
            assert ep.records[k].shape == (4,), k
            assert np.isfinite(ep.records[k]).all(), k
        assert (ep.records["policy_time"] >= 0).all()
        row = problem.summarize(ep)
        assert {k: row[k] for k in meta} == meta
        agg = problem.aggregate([row, dict(row, seed=1)])
        assert len(agg) == 1 and agg[0]["episodes"] == 2
        assert isinstance(problem.log_line(agg[0]), str)
        metrics = problem.eval_metrics(agg[0])  # logged as scalars
        assert metrics and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                               for v in metrics.values())

    def test_same_seed_same_episode(self, case):
        problem, c = case
        runs = []
        for _ in range(2):
            env = _env(problem, c, seed=3)
            policy = ZerosWarmStart(*env.action_spec.shape[-2:])
            runs.append(run_episode(problem, env, policy, seed=3, max_steps=3).records)
        for k in problem.record_fields:
            if k not in ("solve_time", "policy_time"):
                np.testing.assert_allclose(runs[0][k], runs[1][k], err_msg=k)

    def test_expert_data_loads(self, case, tmp_path):
        problem, c = case
        out = collect_expert_data(problem, [c.scene], num_pairs=6, out_dir=tmp_path / "data",
                                  seed=0, shard_size=3, progress_bar=False)
        data = load_expert_data(out)
        horizon, m = _env(problem, c).action_spec.shape[-2:]
        assert data.batch_size == torch.Size([6])
        assert data["expert", "solution"].shape == (6, horizon, m)
        assert bool(data["expert", "valid"].all())
        assert torch.isfinite(data["expert", "quality"]).all()
        obs_spec = _env(problem, c).observation_spec["observation"]
        assert data["observation"].shape[-1] == obs_spec.shape[-1]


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
    scenes = set(cfg.eval.tracks) | set(cfg.eval.zero_shot_tracks)
    assert {a["track"] for a in result["eval"]} == scenes
