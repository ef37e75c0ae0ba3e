"""One (problem config, scene, method, cap, seed, policy) gives the same numbers wherever
it is run: ``evaluate``, ``train``'s evaluation (the same function, given the training
run's problem and a dict config), ``frontier``'s closed loop, whatever else ran before in
the process and in whatever order the jobs come.

Counts are bit-for-bit reproducible on one machine; across CPUs with other vector
instruction sets compiled kernels round differently (``run_info.cpu_signature`` is in
every result's metadata), which is why a pretrained card made elsewhere can differ.
"""
from __future__ import annotations

import pytest
import torch
from omegaconf import OmegaConf

from torchrl_warmstart.config import load_group
from torchrl_warmstart.evaluate import evaluate
from torchrl_warmstart.frontier import _policies, closed_loop_ladder
from torchrl_warmstart.learning.checkpoint import save_checkpoint
from torchrl_warmstart.learning.policy import make_policy
from torchrl_warmstart.problems import make_problem

TRACK, CAP, SEED, STEPS = "generated_0", 30, 1, 40
KEYS = ("steps", "n_evals_mean", "xte_abs_mean", "lap_completed", "off_track",
        "early_stop_rate", "progress")


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("same")
    env = OmegaConf.to_container(load_group("env", "f1tenth"), resolve=True)
    solver = OmegaConf.to_container(load_group("solver", "cobyla"), resolve=True)
    problem = make_problem(env, solver)
    probe = problem.make_env(problem.load_scenes([TRACK]))
    torch.manual_seed(0)
    policy = make_policy(probe.observation_spec["observation"].shape[-1],
                         probe.action_spec.shape[-2], probe.action_spec.space.high[0].clone(),
                         hidden=(32, 32))
    ckpt = save_checkpoint(tmp / "policy.pt", policy)
    return tmp, env, solver, problem, str(ckpt)


def _eval_rows(tmp, name, env, solver, ckpt, methods, problem=None, caps=(CAP,), **extra):
    cfg = {"env": env, "solver": solver, "tracks": [TRACK], "methods": list(methods),
           "caps": list(caps), "seeds": [SEED], "checkpoint": ckpt, "max_steps": STEPS,
           "progress_bar": False, "save_records": False, "verdict": False, **extra}
    rows = evaluate(cfg, tmp / name, problem=problem)["runs"]
    return {(r["method"], r["cap"]): {k: r[k] for k in KEYS} for r in rows}


def test_evaluate_train_evaluation_and_frontier_give_identical_numbers(case):
    tmp, env, solver, problem, ckpt = case
    methods = ("zeros", "previous", "learned")
    cli = _eval_rows(tmp, "cli", env, solver, ckpt, methods)
    # train's evaluation: the training run's (already used) problem, learned first, two
    # caps and the training reward (which must not change any count)
    train_solver = dict(solver, reward_mode="evals")
    train_problem = make_problem(env, train_solver)
    train_problem.load_scenes(train_problem.scene_names("train"))
    in_train = _eval_rows(tmp, "train", env, train_solver, ckpt, ("learned", "previous", "zeros"),
                          problem=train_problem, caps=(CAP + 10, CAP))
    # frontier's closed loop, after a different episode has run in this process
    fc = {"env": env, "solver": solver, "scenes": [TRACK], "caps": [CAP], "seed": SEED,
          "max_steps": STEPS, "methods": list(methods), "checkpoint": ckpt}
    laps, _ = closed_loop_ladder(fc, _policies(fc))
    frontier = {(r["method"], r["cap"]): {k: r[k] for k in KEYS} for r in laps}
    assert set(cli) == set(frontier) == {(m, CAP) for m in methods}
    for key in cli:
        assert cli[key] == in_train[key] == frontier[key], key
    # the three starts really differ (a test that compares constants would pass anyway)
    assert len({cli[(m, CAP)]["xte_abs_mean"] for m in methods}) == 3


def test_an_episode_does_not_depend_on_what_ran_before(case):
    tmp, env, solver, problem, ckpt = case
    alone = _eval_rows(tmp, "alone", env, solver, ckpt, ("previous",))
    after = _eval_rows(tmp, "after", env, solver, ckpt, ("zeros", "learned", "previous"),
                       problem=problem)
    assert alone[("previous", CAP)] == after[("previous", CAP)]
