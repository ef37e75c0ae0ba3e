"""Records the MPC query of every step, so that replay data carries what a plan cost needs.

:class:`PlanQueryRecorder` writes the problem's encoding of ``plant.mpc_query()`` (state,
last control, scene index, ... : :meth:`ProblemDefinition.encode_query
<torchrl_warmstart.problems.definition.ProblemDefinition.encode_query>`) under ``"query"``
at every reset and step, so that in a rollout the root ``("query", ...)[t]`` is the
problem the guess ``action[t]`` was solved at (like ``"observation"[t]``), and a sampled
replay batch can be scored by :meth:`ProblemDefinition.plan_cost
<torchrl_warmstart.problems.definition.ProblemDefinition.plan_cost>` without the env.
"""
from __future__ import annotations

from typing import Any, Sequence

from tensordict import TensorDictBase
from torchrl.data import Composite
from torchrl.envs import Transform

__all__ = ["PlanQueryRecorder", "QUERY_KEY"]

#: where the encoded query lives
QUERY_KEY = "query"


class PlanQueryRecorder(Transform):
    """Writes ``problem.encode_query(plant.mpc_query(), scenes)`` under ``"query"``.

    Args:
        problem: the :class:`~torchrl_warmstart.problems.base.Problem`.
        scenes: the scene objects a query's ``scene`` index refers to (those the problem's
            plan cost is built on, e.g. the training scenes, in that order).

    Examples:
        >>> from torchrl.envs import TransformedEnv
        >>> from torchrl_warmstart.problems import make_problem
        >>> from torchrl_warmstart.infra.config_files import load_group
        >>> p = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"))
        >>> scenes = p.load_scenes(["generated_0"])
        >>> env = p.make_env(scenes, seed=0)
        >>> env.append_transform(PlanQueryRecorder(p, scenes))
        TransformedEnv(...)
        >>> env.rollout(2)["query", "state"].dtype
        torch.float64
    """

    def __init__(self, problem: Any, scenes: Sequence[Any]) -> None:
        super().__init__(in_keys=[], out_keys=[])
        self.problem = problem
        self.scenes = list(scenes)

    def _plant(self):
        parent = self.parent
        if parent is None:
            raise RuntimeError("PlanQueryRecorder must sit in a TransformedEnv over a plant env "
                               "that exposes mpc_query()")
        return parent.base_env

    def _write(self, td: TensorDictBase) -> TensorDictBase:
        entries = self.problem.encode_query(self._plant().mpc_query(), self.scenes)
        for k, v in entries.items():
            td.set((QUERY_KEY, k), v)
        return td

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec[QUERY_KEY] = self.problem.query_spec()
        return observation_spec

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase
              ) -> TensorDictBase:
        return self._write(next_tensordict)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
               ) -> TensorDictBase:
        return self._write(tensordict_reset)
