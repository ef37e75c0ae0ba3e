"""The DAgger gate: label the states where the policy's guess is poor with an expert solve.

Paper, Alg. 2: at every step the guess is rolled through the MPC's noise-free model; if
the plan's quality (the problem's own measure) exceeds a threshold, the expert (the problem's
``make_expert()``) is run from all zeros on the same problem and its solution becomes
the imitation label of that state. The gate asks the expert solver for the quality
(:meth:`Solver.evaluate_plan <torchrl_warmstart.mpc.solver.Solver.evaluate_plan>`), so
it works with any solver.
"""
from __future__ import annotations

import math

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Binary, Composite, Unbounded
from torchrl.envs import Transform

from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.mpc.solver import SolverDivergedError
from torchrl_warmstart.mpc.solver import SolveResult, Solver

__all__ = ["DAggerGate"]

log = get_logger(__name__)


class DAggerGate(Transform):
    """Queries an expert solver for a label whenever the policy's initial guess is poor.

    Compose it OUTSIDE the :class:`~torchrl_warmstart.envs.mpc_transform.MPCTransform`,
    i.e. after it in the list: ``Compose(MPCTransform(...), DAggerGate(...))``.
    :class:`~torchrl.envs.transforms.Compose` applies ``_inv_call`` from the last
    transform to the first, so the gate reads the raw guess ``"action"`` (``H x 2``)
    before the MPC transform replaces it by the control (``2``); the other order is
    rejected when the specs are built.

    At every step (``_inv_call``) the gate evaluates the guess's quality, one
    ``expert_solver.evaluate_plan`` of the guess on the base env's ``mpc_query()`` (the
    problem's quality measure, e.g. the accumulated ``|xte|`` of the plan rolled through
    the noise-free model); when that exceeds ``threshold`` (or is not finite) it runs
    ``expert_solver`` from all zeros on the same query and keeps its solution as the
    label. It then writes into ``"next"`` (``_step``):

    - ``("expert", "solution")``: ``(H, 2)`` float32, the label (zeros when not queried);
    - ``("expert", "valid")``: ``(1,)`` bool, whether a label was queried;
    - ``("expert", "guess_quality")``: ``(1,)`` float32, the guess's plan quality;
    - ``("expert", "solve_time")``: ``(1,)`` float32, the expert's solve time (s, 0 when
      not queried).

    The label of the guess ``action[t]`` is thus ``("next", "expert", ...)[t]`` in a
    rollout (see :func:`~torchrl_warmstart.learning.dagger.align_expert_labels`);
    :meth:`_reset` writes zeros at the root.

    Args:
        expert_solver: the expert (any :class:`~torchrl_warmstart.mpc.solver.Solver`, e.g.
            the problem's ``make_expert()``: COBYLA with its stop rule off and a high cap).
        threshold: the quality (in the problem's unit) above which a label is queried
            (strictly above); ``0`` queries at every step whose guess plan has any error
            (not, e.g., for the all-zero guess of a car standing on the centerline, whose
            plan error is exactly 0), ``math.inf`` never.
        action_key: the guess entry.
        out_key: the entry under ``"next"`` the outputs are written to.

    Attributes:
        n_steps: steps seen since construction.
        n_queries: expert solves run since construction.
        last_result: the last expert :class:`~torchrl_warmstart.mpc.solver.SolveResult`.

    Examples:
        >>> from torchrl.envs import Compose, TransformedEnv
        >>> from torchrl_warmstart.envs import MPCTransform
        >>> from torchrl_warmstart.problems.path_tracking.env import PathTrackingEnv
        >>> from torchrl_warmstart.mpc import CobylaSolver
        >>> from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> gate = DAggerGate(CobylaSolver(PathTrackingObjective(), max_evals=200), threshold=1.0)
        >>> fast = CobylaSolver(PathTrackingObjective(), max_evals=20)
        >>> env = TransformedEnv(PathTrackingEnv(generate_track(0), seed=0),
        ...                      Compose(MPCTransform(fast), gate))
        >>> td = env.rollout(3)
        >>> td["next", "expert", "solution"].shape, gate.n_steps
        (torch.Size([3, 25, 2]), 3)
    """

    def __init__(self, expert_solver: Solver, threshold: float,
                 action_key: NestedKey = "action", out_key: NestedKey = "expert") -> None:
        threshold = float(threshold)
        if math.isnan(threshold):
            raise ValueError("DAggerGate threshold must be a number (the problem's plan "
                             "quality), got NaN")
        for attr in ("u_scale", "horizon", "solve", "evaluate_plan"):
            if not hasattr(expert_solver, attr):
                raise TypeError(f"DAggerGate needs a Solver expert (solve, evaluate_plan, "
                                f"horizon, u_scale); {type(expert_solver).__name__} has no "
                                f"{attr!r}")
        if getattr(expert_solver, "early_stop", False):
            log.warning("the DAgger expert solver has a stop rule: its labels stop at the "
                        "early-stop threshold; the paper's expert runs to its evaluation cap "
                        "(stop=None)")
        super().__init__(in_keys=[], out_keys=[], in_keys_inv=[action_key],
                         out_keys_inv=[action_key])
        self.expert_solver = expert_solver
        self.threshold = threshold
        self.action_key = action_key
        self.out_key = out_key
        self.n_steps = 0
        self.n_queries = 0
        self.last_result: SolveResult | None = None
        self._spec_cache: dict = {}

    # ------------------------------------------------------------------ specs
    @property
    def horizon(self) -> int:
        """The expert's horizon ``H``."""
        return int(self.expert_solver.horizon)

    @property
    def control_dim(self) -> int:
        return int(np.asarray(self.expert_solver.u_scale).shape[0])

    def _expert_spec(self, device) -> Composite:
        spec = self._spec_cache.get(device)
        if spec is None:  # built once per device (not at every step)
            spec = self._spec_cache[device] = self._build_expert_spec(device)
        return spec.clone()

    def _entry(self, device, quality: float, result: SolveResult | None) -> TensorDictBase:
        """The step's ``out_key`` entry, built directly (its values match its spec)."""
        want = (self.horizon, self.control_dim)
        if result is None:
            solution = torch.zeros(want, dtype=torch.float32, device=device)
            f32 = torch.tensor([quality, 0.0], dtype=torch.float32, device=device)
        else:
            solution = torch.as_tensor(result.solution, dtype=torch.float32, device=device)
            f32 = torch.tensor([quality, result.solve_time], dtype=torch.float32, device=device)
        source = {"solution": solution,
                  "valid": torch.tensor([result is not None], dtype=torch.bool, device=device),
                  "guess_quality": f32[0:1], "solve_time": f32[1:2]}
        return TensorDict._new_unsafe(source, batch_size=torch.Size([]), device=device)

    def _build_expert_spec(self, device) -> Composite:
        return Composite(
            solution=Unbounded(shape=(self.horizon, self.control_dim), dtype=torch.float32,
                               device=device),
            valid=Binary(n=1, shape=(1,), dtype=torch.bool, device=device),
            guess_quality=Unbounded(shape=(1,), dtype=torch.float32, device=device),
            solve_time=Unbounded(shape=(1,), dtype=torch.float32, device=device),
            shape=(),
            device=device,
        )

    def transform_input_spec(self, input_spec: Composite) -> Composite:
        guess = input_spec["full_action_spec", self.action_key]
        want = (self.horizon, self.control_dim)
        if tuple(guess.shape[-2:]) != want:
            raise ValueError(
                f"DAggerGate expects the action to be the MPC initial guess of shape {want}, "
                f"the env's is {tuple(guess.shape)}: compose the gate after (outside) the "
                "MPCTransform, Compose(MPCTransform(...), DAggerGate(...)), so that it sees "
                "the guess before the MPC transform replaces it by the control")
        return input_spec

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec[self.out_key] = self._expert_spec(observation_spec.device)
        return observation_spec

    # ------------------------------------------------------------------ data
    def _base_env(self):
        parent = self.parent
        if parent is None:
            raise RuntimeError("DAggerGate must sit in a TransformedEnv over a plant env that "
                               "exposes mpc_query()")
        env = parent.base_env
        if not hasattr(env, "mpc_query"):
            raise TypeError(f"{type(env).__name__} has no mpc_query(); the DAgger gate needs "
                            "the plant env to describe its MPC problem")
        return env

    def guess_quality(self, query, guess: np.ndarray) -> float:
        """The problem's quality of the plan of ``guess`` (``(H, m)``, physical units).

        One ``expert_solver.evaluate_plan`` on the expert's noise-free model; non-finite
        guess entries count as 0 and out-of-bound ones are clipped, as the solvers do.
        """
        _cost, quality = self.expert_solver.evaluate_plan(query, np.asarray(guess, dtype=np.float64))
        return float(quality)

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        guess = tensordict.get(self.action_key)
        want = (self.horizon, self.control_dim)
        if tuple(guess.shape) != want:
            raise ValueError(f"DAggerGate got an action of shape {tuple(guess.shape)}, expected "
                             f"the initial guess {want}; compose it after the MPCTransform")
        query = self._base_env().mpc_query()
        g = guess.detach()
        quality = self.guess_quality(query, g.numpy() if g.device.type == "cpu" else g.cpu().numpy())
        dev = guess.device
        self.n_steps += 1
        result = None
        if not quality <= self.threshold:  # worse than the threshold, or NaN
            try:
                result = self.expert_solver.solve(query, np.zeros(want))
            except SolverDivergedError as err:
                log.warning("DAgger expert solve failed, no label for this state: %s", err)
            else:
                self.n_queries += 1
                self.last_result = result
        out = self._entry(dev, quality, result)
        # set the whole entry (not its leaves): the input is a shallow clone whose nested
        # tensordicts are shared with the caller's
        tensordict.set(self.out_key, out)
        return tensordict

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase
              ) -> TensorDictBase:
        next_tensordict.set(self.out_key, tensordict.get(self.out_key))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
               ) -> TensorDictBase:
        tensordict_reset.set(self.out_key, self._expert_spec(tensordict_reset.device).zero())
        return tensordict_reset

    @property
    def query_rate(self) -> float:
        """``n_queries / n_steps`` (0 before the first step)."""
        return self.n_queries / self.n_steps if self.n_steps else 0.0

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(threshold={self.threshold}, "
                f"expert_max_evals={getattr(self.expert_solver, 'max_evals', None)}, "
                f"n_queries={self.n_queries}/{self.n_steps})")
