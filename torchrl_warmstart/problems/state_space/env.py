"""The plant of a state-space problem as a TorchRL env (action = the control applied).

Every step applies the control (clipped to the bounds, NaN as 0), steps the problem's
``step`` in float64 numpy, adds Gaussian noise of std ``noise_std`` to the states the
problem names in ``noise_on``, and reports the reward ``-running_cost`` of that step. The
episode succeeds once ``succeeded(x, p)`` held ``hold_steps`` consecutive steps (or, for
``success_at_timeout`` problems, once it lasted ``max_steps`` without failing), fails
(terminated) when ``failed(x, p)``, and is truncated after ``max_steps``.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from torchrl_warmstart.problems.state_space.model import Scene, StateSpaceQuery, _total

__all__ = ["StateSpaceEnv"]


class StateSpaceEnv(EnvBase):
    """A state-space problem's plant; one of ``scenes`` per episode.

    Entries: ``"observation"`` (the problem's ``observe``), ``"state"``, one ``(1,)`` float
    entry per ``signals`` name, the flags ``goal_name`` (the predicate this step),
    ``success_name`` and, when the problem has one, ``failure_name``.

    Args:
        problem: the :class:`~torchrl_warmstart.problems.state_space.problem.StateSpaceProblem`
            (its callables and names).
        scenes: the scenes (one drawn per episode when several).
        u_max: the symmetric control bounds.
        noise_std: std of the noise on the ``noise_on`` states per step.
        hold_steps: consecutive steps of ``succeeded`` for success.
        max_steps: truncation.
        random_start: the problem's random initial state (expert data, fine-tuning).
        seed: the RNG seed.

    Examples:
        >>> from torchrl.envs.utils import check_env_specs
        >>> from torchrl_warmstart.problems import make_problem
        >>> from torchrl_warmstart.infra.config_files import load_group
        >>> p = make_problem(load_group("env", "pendulum"), load_group("solver", "pendulum_mppi"))
        >>> env = p.make_plant(p.load_scenes(["default"]), seed=0)
        >>> check_env_specs(env)
        >>> env.rollout(3)["next", "swung_up"].shape
        torch.Size([3, 1])
    """

    batch_locked = True

    def __init__(self, problem: Any, scenes: Sequence[Scene], u_max: Sequence[float],
                 noise_std: float = 0.0, hold_steps: int = 1, max_steps: int = 200,
                 random_start: bool = False, seed: int | None = None) -> None:
        super().__init__(device="cpu", batch_size=torch.Size([]))
        if not scenes:
            raise ValueError("a state-space env needs at least one scene")
        if hold_steps < 1 or max_steps < 1 or not noise_std >= 0:
            raise ValueError(f"hold_steps and max_steps must be >= 1 and noise_std >= 0, got "
                             f"{hold_steps}, {max_steps}, {noise_std}")
        self.problem, self.scenes = problem, list(scenes)
        self.u_max = np.asarray(u_max, dtype=np.float64)
        self.noise_std, self.hold_steps, self.max_steps = float(noise_std), int(hold_steps), int(max_steps)
        self.random_start = bool(random_start)
        self._noisy = [problem.state_names.index(n) for n in problem.noise_on]
        self._weights = problem.cost_weights()
        self._rng = np.random.default_rng(seed)
        self.scene, self.x, self.u_last, self.steps, self.held = self.scenes[0], None, None, 0, 0
        self._make_specs()

    def _make_specs(self) -> None:
        p = self.problem

        def flag() -> Binary:
            return Binary(n=1, shape=(1,), dtype=torch.bool)

        n_obs = len(np.atleast_1d(np.asarray(
            p.observe(np.zeros(len(p.state_names)), np.zeros(len(p.control_names)),
                      self.scenes[0].params))))
        flags = [p.goal_name, p.success_name] + ([p.failure_name] if p.has_failure else [])
        self.observation_spec = Composite(
            observation=Unbounded(shape=(n_obs,)), state=Unbounded(shape=(len(p.state_names),)),
            **{s: Unbounded(shape=(1,)) for s in p.signal_names}, **{f: flag() for f in flags},
            shape=())
        self.action_spec = Bounded(low=torch.as_tensor(-self.u_max, dtype=torch.float32),
                                   high=torch.as_tensor(self.u_max, dtype=torch.float32),
                                   shape=(len(self.u_max),))
        self.reward_spec = Unbounded(shape=(1,))
        self.done_spec = Composite({k: flag() for k in ("done", "terminated", "truncated")},
                                   shape=())

    def _set_seed(self, seed: int | None) -> None:
        self._rng = np.random.default_rng(seed)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        if len(self.scenes) > 1:
            self.scene = self.scenes[int(self._rng.integers(len(self.scenes)))]
        self.x = np.array(self.problem.initial_state(self._rng, self.scene.params,
                                                     self.random_start), dtype=np.float64)
        self.u_last = np.zeros(len(self.u_max))
        self.steps = 0
        self.held = int(bool(self.problem.succeeded(self.x, self.scene.params)))
        return self._observe(False, False).update(self.full_done_spec.zero())

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        p = self.problem
        u = np.clip(np.nan_to_num(tensordict.get("action").double().numpy().reshape(-1)),
                    -self.u_max, self.u_max)
        params = self.scene.params
        self.x = np.array(p.step(self.x, u, params), dtype=np.float64)
        for i in self._noisy:
            if self.noise_std > 0:
                self.x[i] += self._rng.normal(0.0, self.noise_std)
        self.u_last = u
        self.steps += 1
        reward = -float(_total(p.running_cost(self.x, u, params), self._weights, float)[0])
        self.held = self.held + 1 if p.succeeded(self.x, params) else 0
        failure = p.has_failure and bool(p.failed(self.x, params))
        timeout = self.steps >= self.max_steps
        success = (timeout and not failure) if p.success_at_timeout else \
            (self.held >= self.hold_steps and not failure)
        terminated = failure or (success and not p.success_at_timeout)
        truncated = timeout and not terminated
        out = self._observe(success, failure)
        out.set("reward", torch.tensor([reward], dtype=torch.float32))
        for k, v in (("terminated", terminated), ("truncated", truncated),
                     ("done", terminated or truncated)):
            out.set(k, torch.tensor([v]))
        return out

    def _observe(self, success: bool, failure: bool) -> TensorDict:
        p, params = self.problem, self.scene.params
        f32 = torch.float32
        out = {"observation": torch.as_tensor(np.atleast_1d(np.asarray(
                   p.observe(self.x, self.u_last, params), dtype=np.float64)), dtype=f32),
               "state": torch.as_tensor(self.x, dtype=f32),
               p.goal_name: torch.tensor([bool(p.succeeded(self.x, params))]),
               p.success_name: torch.tensor([bool(success)])}
        if p.has_failure:
            out[p.failure_name] = torch.tensor([bool(failure)])
        for name, v in zip(p.signal_names, p.signals(self.x, params)):
            out[name] = torch.tensor([float(v)], dtype=f32)
        return TensorDict(out, batch_size=[])

    def mpc_query(self) -> StateSpaceQuery:
        """The MPC problem at the current (measured) state, for the MPC transform."""
        return StateSpaceQuery(self.x.copy(), self.scene)
