"""The batched plant env: B plants behind one TorchRL env of batch size [B].

Each element must be the unbatched ``Problem.make_env`` process seeded alike, bit for bit,
across partial resets; the solver's state must stay per element; a plant without the numpy
core is refused with a clear error.
"""
from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import check_env_specs

from torchrl_warmstart.envs.batched_plant import BatchedPlantEnv
from torchrl_warmstart.envs.mpc_transform import MPCTransform
from torchrl_warmstart.infra.config_files import load_group
from torchrl_warmstart.mpc.portfolio import with_portfolio
from torchrl_warmstart.problems import make_problem

B = 3


@pytest.fixture(scope="module")
def problem():
    return make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"))


@pytest.fixture(scope="module")
def scenes(problem):
    return problem.load_scenes(["generated_0", "generated_1"])


class RowwiseGuess(TensorDictModuleBase):
    """A guess that depends on each row's observation through elementwise ops only (the
    same bits in a batch as alone), so that the solves differ from row to row."""

    in_keys = ["observation"]
    out_keys = ["action"]

    def forward(self, td):
        obs = td.get("observation")
        steer = torch.tanh(obs[..., 0:1] + 0.5 * obs[..., 1:2])          # (..., 1)
        throttle = torch.sigmoid(obs[..., 2:3])
        guess = torch.stack([steer, throttle], -1).expand(*obs.shape[:-1], 25, 2)
        return td.set("action", guess.contiguous())


def _transform(solver):
    # reward from evaluation counts: deterministic, so rewards compare bit for bit too
    return MPCTransform(solver, reward_mode="evals", tracking_key="xte")


def _compare(got: TensorDict, ref: TensorDict) -> None:
    """Every entry bit for bit but the solve's wall time (the reward counts evaluations)."""
    for key in ref.keys(True, True):
        if (key if isinstance(key, str) else key[-1]) == "solve_time":
            continue
        np.testing.assert_array_equal(got.get(key).numpy(), ref.get(key).numpy(),
                                      err_msg=str(key))


@pytest.mark.parametrize("portfolio", [False, True])
def test_each_element_is_the_unbatched_env_bit_for_bit(problem, scenes, portfolio):
    """Element i of the batched rollout (partial resets included: plant i truncates every
    5 + 2i steps) records what the unbatched env seeded with ``seeds[i]`` records."""
    def solver():
        s = problem.make_solver(budget=6)
        return with_portfolio(s, ["guess", "previous"]) if portfolio else s

    plants = [problem.make_plant(scenes, max_steps=5 + 2 * i, random_start=True)
              for i in range(B)]
    env = TransformedEnv(BatchedPlantEnv(plants), _transform(solver()))
    env.set_seed(11)
    assert len(set(env.base_env.seeds)) == B
    check_env_specs(env)
    env.set_seed(11)
    ro = env.rollout(17, RowwiseGuess(), break_when_any_done=False)
    assert ro.batch_size == torch.Size([B, 17])
    # partial resets happened: 3, 2 and 1 truncations in 17 steps
    assert ro["next", "truncated"].sum(1).reshape(-1).tolist() == [3, 2, 1]
    for i in range(B):
        single = TransformedEnv(problem.make_plant(scenes, max_steps=5 + 2 * i,
                                                   random_start=True),
                                _transform(solver()))
        single.set_seed(env.base_env.seeds[i])
        ref = single.rollout(17, RowwiseGuess(), break_when_any_done=False)
        _compare(ro[i], ref)
    # the elements are not copies of each other
    assert not torch.equal(ro[0]["next", "state"], ro[1]["next", "state"])


def test_partial_reset_resets_only_the_done_elements_controllers(problem, scenes):
    """A portfolio's 'previous' candidate is per element: resetting element 0 forgets its
    plan, not element 1's."""
    solver = with_portfolio(problem.make_solver(budget=6), ["guess", "previous"])
    env = TransformedEnv(BatchedPlantEnv([problem.make_plant(scenes) for _ in range(2)]),
                         _transform(solver))
    env.set_seed(0)
    td = env.reset()
    for _ in range(3):
        td = env.rand_step(td)
        td = td.get("next")
    ctrls = env.transform.batch_controllers(2)
    prev = [c._prev.copy() for c in ctrls]
    assert all(np.abs(p).sum() > 0 for p in prev)
    td.set("_reset", torch.tensor([[True], [False]]))
    env.reset(td)
    assert np.abs(ctrls[0]._prev).sum() == 0
    np.testing.assert_array_equal(ctrls[1]._prev, prev[1])
    # deep copies: the elements do not share a solver
    assert ctrls[0].solver is not ctrls[1].solver


def test_a_plant_without_the_numpy_core_runs_through_its_own_step_bit_for_bit():
    """Navigation (MPPI, a stochastic solver) has no PlantCore methods: it is batched
    through EnvCore, and element i still equals make_env(seed=seeds[i]), the solver's
    sample stream included (each element's solver copy is reseeded with its plant seed)."""
    nav = make_problem(load_group("env", "nav"), load_group("solver", "mppi"))
    scenes = nav.load_scenes(["straight_0", "curved_2"])
    env = nav.make_batched_env(scenes, 2, seed=4, solver=nav.make_solver(budget=16))
    assert not callable(getattr(env.base_env.plants[0], "core_step", None))
    check_env_specs(env)
    env.set_seed(4)
    ro = env.rollout(6, RowwiseGuess(), break_when_any_done=False)
    for i in range(2):
        seed = env.base_env.seeds[i]
        single = nav.make_env(scenes, seed=seed, solver=nav.make_solver(budget=16, seed=seed))
        single.set_seed(seed)
        ref = single.rollout(6, RowwiseGuess(), break_when_any_done=False)
        for key in ref.keys(True, True):
            if (key if isinstance(key, str) else key[-1]) == "solve_time":
                continue
            np.testing.assert_array_equal(ro[i].get(key).numpy(), ref.get(key).numpy(),
                                          err_msg=str(key))
    # the two solver copies drew different samples (not one stream twice)
    assert not torch.equal(ro[0]["next", "mpc", "solution"], ro[1]["next", "mpc", "solution"])


def test_plants_that_cannot_be_batched_are_refused(problem, scenes):
    with pytest.raises(ValueError, match="at least one plant"):
        BatchedPlantEnv([])
    with pytest.raises(TypeError, match="batches TorchRL plant envs"):
        BatchedPlantEnv([object()])
    other = problem.make_plant(scenes, lookahead_points=4)
    with pytest.raises(ValueError, match="one observation and action spec"):
        BatchedPlantEnv([problem.make_plant(scenes), other])


def test_make_batched_env_runs_the_learned_policy_in_one_batch(problem, scenes):
    from torchrl_warmstart.config.warmstarts import load_learned

    policy = load_learned("pretrained:f1_cobyla")
    env = problem.make_batched_env(scenes, 4, seed=3, solver=problem.make_solver(budget=1))
    ro = env.rollout(5, policy, break_when_any_done=False)
    assert ro["action"].shape == (4, 5, 25, 2)
    assert bool((ro["next", "mpc", "n_evals"] == 1).all())
    # the plants drove: each element's car moved along its track
    assert bool((ro["next", "state"][:, -1, 3] > 0).all())
    with pytest.raises(ValueError, match="num_envs must be >= 1"):
        problem.make_batched_env(scenes, 0)
