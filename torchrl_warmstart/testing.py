"""The problem conformance suite, for the library's tests and for a user's own.

Every :class:`~torchrl_warmstart.problems.base.Problem` passes the same checks (on the
model of TorchRL's ``LossModuleTestBase``): the registry finds it from its ``env.name``,
its env's specs are consistent, a guess round-trips through the MPC transform, the
solver ranks plans, a short episode gives the records and summary rows the report
reads, the same seed gives the same episode, and expert data collects and loads.

From pytest, subclass :class:`ProblemConformance` and give it a ``case`` fixture::

    import pytest
    from torchrl_warmstart.testing import ConformanceCase, ProblemConformance

    class TestMyProblem(ProblemConformance):
        @pytest.fixture(scope="class")
        def case(self):
            return ConformanceCase(MyProblem(env_cfg, solver_cfg, expert_cfg), scene="a")

Without pytest, :func:`check_problem` runs every check and raises ``AssertionError`` on the
first that fails.
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torchrl.envs.utils import check_env_specs

from torchrl_warmstart.envs.mpc_transform import MPC_KEYS
from torchrl_warmstart.infra.scene_keys import SCENE_COLUMN
from torchrl_warmstart.learning.expert import collect_expert_data, load_expert_data
from torchrl_warmstart.mpc.warmstart import ZerosWarmStart
from torchrl_warmstart.problems.base import Episode, Problem
from torchrl_warmstart.problems.registry import get_problem_class
from torchrl_warmstart.problems.runner import run_episode

__all__ = ["ConformanceCase", "ProblemConformance", "CHECKS", "check_problem"]


@dataclass(frozen=True)
class ConformanceCase:
    """A problem built from small configs, and one of its scenes.

    Attributes:
        problem: the problem (small solver and expert budgets keep the checks fast).
        scene: a scene name (small: the checks drive a few steps on it).
    """

    problem: Problem
    scene: str

    def env(self, seed: int = 0):
        return self.problem.make_env(self.problem.load_scenes([self.scene]), seed=seed)


def check_registry(case: ConformanceCase) -> None:
    """``env.name`` finds the problem's class, and its scenes and records are declared."""
    p = case.problem
    assert get_problem_class(p.env_cfg.get("name") or p.name) is type(p), \
        f"env.name={p.env_cfg.get('name')!r} does not resolve to {type(p).__name__}"
    assert p.name, "a problem needs a name (its class attribute)"
    assert p.scene_names("train") and p.scene_names("test")
    assert p.load_scenes([case.scene]), f"scene {case.scene!r} does not load"
    assert set(p.record_fields) >= {"solve_time", "policy_time", "n_evals"}
    assert p.control_names, "declare control_names (one per control)"


def check_env_specs_hold(case: ConformanceCase) -> None:
    """TorchRL's ``check_env_specs`` on the plant in the MPC transform."""
    check_env_specs(case.env())


def check_guess_round_trip(case: ConformanceCase) -> None:
    """A random guess goes through the MPC transform: a solution within bounds, the MPC
    entries, a finite quality and reward."""
    env = case.env()
    spec = env.action_spec
    horizon, m = spec.shape[-2:]
    assert horizon == case.problem.make_solver().horizon
    assert len(case.problem.control_names) == m, "control_names has one name per control"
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


def check_evaluate_plan(case: ConformanceCase) -> None:
    """``evaluate_plan`` is finite, and the expert's solve from zeros is no worse than zeros."""
    env = case.env()
    env.reset()
    query = env.base_env.mpc_query()
    solver = case.problem.make_expert(seed=0)
    zeros = np.zeros(tuple(env.action_spec.shape))
    cost, quality = solver.evaluate_plan(query, zeros)
    assert math.isfinite(cost) and math.isfinite(quality)
    res = solver.solve(query, zeros)
    assert res.cost <= cost + 1e-6 * max(abs(cost), 1.0)
    assert math.isfinite(res.quality)


def check_records_and_summary(case: ConformanceCase) -> None:
    """A 4-step episode: every record field, a summary row with the meta, an aggregate."""
    p = case.problem
    env = case.env()
    policy = ZerosWarmStart(*env.action_spec.shape[-2:])
    meta = {SCENE_COLUMN: case.scene, "method": "zeros", "cap": 1, "seed": 0}
    ep = run_episode(p, env, policy, seed=0, max_steps=4, meta=meta)
    assert isinstance(ep, Episode) and ep.steps == 4 and ep.truncated
    assert set(p.record_fields) <= set(ep.records)
    for k in p.record_fields:
        assert ep.records[k].shape == (4,), k
        assert np.isfinite(ep.records[k]).all(), k
    assert (ep.records["policy_time"] >= 0).all()
    row = p.summarize(ep)
    assert {k: row[k] for k in meta} == meta
    spec = p.report_spec()
    missing = [k for k in (spec.done_key, *spec.metrics) if k not in row]
    assert not missing, f"summary rows lack the report spec's {missing}"
    agg = p.aggregate([row, dict(row, seed=1)])
    assert len(agg) == 1 and agg[0]["episodes"] == 2
    assert isinstance(p.log_line(agg[0]), str)
    metrics = p.eval_metrics(agg[0])
    assert metrics and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           for v in metrics.values())


def check_same_seed_same_episode(case: ConformanceCase) -> None:
    """Two 3-step episodes with the same seed record the same values (timings aside)."""
    runs = []
    for _ in range(2):
        env = case.env(seed=3)
        policy = ZerosWarmStart(*env.action_spec.shape[-2:])
        runs.append(run_episode(case.problem, env, policy, seed=3, max_steps=3).records)
    for k in case.problem.record_fields:
        if k not in TIMING_FIELDS:
            np.testing.assert_allclose(runs[0][k], runs[1][k], err_msg=k)


#: record columns that are wall times (the only ones two drives of one seed may differ in)
TIMING_FIELDS = ("solve_time", "policy_time", "step_time")


def check_lean_loop_matches_torchrl(case: ConformanceCase, steps: int = 6) -> None:
    """The loops the library drives episodes with (the lean rollout and, where the problem
    has one, the controller's own loop) record what TorchRL's ``env.rollout`` records, bit
    for bit (timings aside), from zeros and from the previous solution."""
    from torchrl_warmstart.mpc.warmstart import PreviousSolutionWarmStart

    for make_policy in (lambda env: ZerosWarmStart(*env.action_spec.shape[-2:]),
                        lambda env: PreviousSolutionWarmStart()):
        eps = []
        for lean in (False, True):
            env = case.env(seed=5)
            eps.append(run_episode(case.problem, env, make_policy(env), seed=5, max_steps=steps,
                                   lean=lean))
        ref, got = eps
        assert (ref.success, ref.failure, ref.truncated) == (got.success, got.failure,
                                                             got.truncated)
        for k in case.problem.record_fields:
            if k not in TIMING_FIELDS:
                np.testing.assert_array_equal(got.records[k], ref.records[k], err_msg=k)


def check_expert_data(case: ConformanceCase, out_dir: str | Path | None = None) -> None:
    """Six expert pairs collect, load, and match the env's shapes."""
    p = case.problem
    with tempfile.TemporaryDirectory() as tmp:
        out = collect_expert_data(p, [case.scene], num_pairs=6,
                                  out_dir=Path(out_dir or tmp) / "data", seed=0, shard_size=3,
                                  progress_bar=False)
        data = load_expert_data(out)
    env = case.env()
    horizon, m = env.action_spec.shape[-2:]
    assert data.batch_size == torch.Size([6])
    assert data["expert", "solution"].shape == (6, horizon, m)
    assert bool(data["expert", "valid"].all())
    assert torch.isfinite(data["expert", "quality"]).all()
    assert data["observation"].shape[-1] == env.observation_spec["observation"].shape[-1]


#: every check, by name
CHECKS: dict[str, Callable[[ConformanceCase], None]] = {
    "registry": check_registry,
    "env_specs": check_env_specs_hold,
    "guess_round_trip": check_guess_round_trip,
    "evaluate_plan": check_evaluate_plan,
    "records_and_summary": check_records_and_summary,
    "same_seed_same_episode": check_same_seed_same_episode,
    "lean_loop_matches_torchrl": check_lean_loop_matches_torchrl,
    "expert_data": check_expert_data,
}


def check_problem(case: ConformanceCase) -> None:
    """Runs every check of :data:`CHECKS` on ``case`` (``AssertionError`` on a failure)."""
    for name, check in CHECKS.items():
        try:
            check(case)
        except AssertionError as err:
            raise AssertionError(f"{type(case.problem).__name__} fails the {name!r} "
                                 f"conformance check: {err}") from err


class ProblemConformance:
    """Base class of a pytest class that runs every check; subclasses give a ``case`` fixture
    (a :class:`ConformanceCase`). Name the subclass ``Test...`` so that pytest collects it."""

    def test_registry(self, case):
        check_registry(case)

    def test_env_specs(self, case):
        check_env_specs_hold(case)

    def test_guess_round_trips_through_the_mpc_transform(self, case):
        check_guess_round_trip(case)

    def test_evaluate_plan_is_finite_and_ranks_the_solution(self, case):
        check_evaluate_plan(case)

    def test_short_rollout_records_and_summary(self, case):
        check_records_and_summary(case)

    def test_same_seed_same_episode(self, case):
        check_same_seed_same_episode(case)

    def test_lean_loop_matches_torchrl(self, case):
        check_lean_loop_matches_torchrl(case)

    def test_expert_data_loads(self, case, tmp_path):
        check_expert_data(case, tmp_path)
