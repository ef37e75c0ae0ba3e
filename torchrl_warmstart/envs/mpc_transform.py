"""The MPC transform: the policy's initial guess in, a solve, the first control out.

This is the piece that turns "learn a warm start" into an ordinary RL problem: the
transformed env's action is the initial guess ``U0`` (``H x m``), the reward is the
negative solve effort plus the problem's tracking term, and any TorchRL policy, loss or
collector works on it unchanged.
"""
from __future__ import annotations

import copy

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Binary, Bounded, Composite, Unbounded
from torchrl.envs import Transform

from torchrl_warmstart.mpc.controller import WarmStartedMPC
from torchrl_warmstart.mpc.solver import SolveResult, Solver

__all__ = ["MPCTransform", "REWARD_MODES", "MPC_KEYS"]

REWARD_MODES = ("time", "evals", "plant")
#: the entries written under ``"mpc"`` at every step
MPC_KEYS = ("solution", "solve_time", "n_evals", "early_stop", "quality", "cost")


class MPCTransform(Transform):
    """Wraps a plant env whose action is a control so that the action is the MPC's initial guess.

    At every step it reads the guess (``action``, ``H x m``), runs ``solver`` warm-started
    from it on the base env's current problem (``base_env.mpc_query()``), writes the
    solve's outputs under ``"mpc"`` (``solution``, ``solve_time``, ``n_evals``,
    ``early_stop``, ``quality`` -- the problem's plan-quality measure --, ``cost``),
    applies ``solution[0]`` to the base env, and sets ``reward = -effort - tracking``:
    ``effort`` is the solve time in seconds (``reward_mode="time"``, the paper's) or
    ``n_evals / max_evals`` (``reward_mode="evals"``, deterministic, for reproducible
    runs); ``tracking`` is ``tracking_scale * |next[tracking_key]|``, the problem's
    tracking term (none when ``tracking_key`` is ``None``). With ``reward_mode="plant"``
    the base env's own reward is kept (e.g. when a problem's reward has no solve-effort
    term).

    The solver knows nothing of TorchRL and this transform nothing of the solver's
    algorithm: any :class:`~torchrl_warmstart.mpc.solver.Solver` fits. A solver that keeps
    state across solves (a portfolio start remembering the previous solution) is told of
    every new episode through its optional ``reset()``.

    The solve goes through a :class:`~torchrl_warmstart.mpc.controller.WarmStartedMPC`
    (:attr:`controller`, the object a deployment uses without TorchRL); the ``"mpc"``
    entries are written from tensors built once per step (no spec is rebuilt or zeroed
    per step; the specs are built once per device).

    Args:
        solver: the MPC solver.
        reward_mode: ``"time"``, ``"evals"`` or ``"plant"``.
        tracking_key: the base env's entry whose magnitude is the reward's tracking term
            (the problem's
            :attr:`~torchrl_warmstart.problems.definition.ProblemDefinition.tracking_key`);
            ``None``: the reward is the effort alone.
        time_scale: multiplies the solve time (s) in the reward.
        tracking_scale: multiplies ``|next[tracking_key]|`` in the reward.
        action_key: the action entry (guess outside, control inside).

    Examples:
        >>> from torchrl.envs import TransformedEnv
        >>> from torchrl.envs.utils import check_env_specs
        >>> from torchrl_warmstart.problems.path_tracking.env import PathTrackingEnv
        >>> from torchrl_warmstart.mpc import CobylaSolver
        >>> from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> env = TransformedEnv(PathTrackingEnv(generate_track(0), seed=0),
        ...                      MPCTransform(CobylaSolver(PathTrackingObjective(), max_evals=20),
        ...                                   tracking_key="xte"))
        >>> check_env_specs(env)
        >>> env.rollout(3)["next", "mpc", "solution"].shape
        torch.Size([3, 25, 2])
    """

    def __init__(self, solver: Solver, reward_mode: str = "time",
                 tracking_key: NestedKey | None = None, time_scale: float = 1.0,
                 tracking_scale: float = 1.0, action_key: NestedKey = "action") -> None:
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be one of {REWARD_MODES}, got {reward_mode!r}")
        super().__init__(in_keys=[], out_keys=[], in_keys_inv=[action_key],
                         out_keys_inv=[action_key])
        self.controller = WarmStartedMPC(solver, warm_start="zeros")
        self.reward_mode = reward_mode
        self.tracking_key = tracking_key
        self.time_scale = float(time_scale)
        self.tracking_scale = float(tracking_scale)
        self.action_key = action_key
        self._specs: dict = {}
        self._zero_mpc: dict = {}
        self._batch_controllers: list[WarmStartedMPC] = []
        self._batch_epoch = -1

    @property
    def solver(self) -> Solver:
        """The MPC solver (the controller's)."""
        return self.controller.solver

    @solver.setter
    def solver(self, solver: Solver) -> None:
        self.controller.solver = solver
        self._batch_controllers = []  # rebuilt from the new solver on the next batched step

    def batch_controllers(self, n: int) -> list[WarmStartedMPC]:
        """One controller per element of a batched plant
        (:class:`~torchrl_warmstart.envs.batched_plant.BatchedPlantEnv`), each solving with
        its own deep copy of :attr:`solver` (a solver's state across solves -- the
        portfolio's previous plan, MPPI's sample stream -- stays per vehicle). A solver with
        ``reseed(seed)`` (MPPI) is reseeded with element ``i``'s plant seed whenever the
        batched plant is seeded, as ``make_env(seed=...)`` seeds its solver."""
        if len(self._batch_controllers) != n:
            self._batch_controllers = [WarmStartedMPC(copy.deepcopy(self.solver), "zeros")
                                       for _ in range(n)]
            self._batch_epoch = -1
        base = self.parent.base_env if self.parent is not None else None
        epoch = getattr(base, "seed_epoch", None)
        if epoch is not None and epoch != self._batch_epoch:
            self._batch_epoch = epoch
            for ctrl, seed in zip(self._batch_controllers, base.seeds):
                reseed = getattr(ctrl.solver, "reseed", None)
                if reseed is not None and seed is not None:
                    reseed(seed)
        return self._batch_controllers

    @property
    def last_result(self) -> SolveResult | None:
        """The last solve's result."""
        return self.controller.last_result

    # ------------------------------------------------------------------ specs
    @property
    def horizon(self) -> int:
        return int(self.solver.horizon)

    @property
    def control_dim(self) -> int:
        """Controls per step ``m`` (the length of the solver's bounds)."""
        return int(np.asarray(self.solver.u_scale).reshape(-1).shape[0])

    def transform_input_spec(self, input_spec: Composite) -> Composite:
        input_spec = input_spec.clone()
        control = input_spec["full_action_spec", self.action_key]
        if not isinstance(control, Bounded):
            raise TypeError(f"MPCTransform needs a Bounded control spec, got {type(control)}")
        # (*batch, m) -> (*batch, H, m): the control's bounds at every step of the plan
        shape = (*control.shape[:-1], self.horizon, control.shape[-1])
        low = control.space.low.unsqueeze(-2).expand(shape).clone()
        high = control.space.high.unsqueeze(-2).expand(shape).clone()
        input_spec["full_action_spec", self.action_key] = Bounded(
            low=low, high=high, shape=shape, dtype=control.dtype, device=control.device)
        return input_spec

    def _mpc_spec(self, device, batch: tuple = ()) -> Composite:
        spec = self._specs.get((device, batch))
        if spec is None:
            spec = self._specs[(device, batch)] = self._build_mpc_spec(device, batch)
        return spec.clone()

    def _build_mpc_spec(self, device, batch: tuple = ()) -> Composite:
        h = self.horizon
        return Composite(
            solution=Unbounded(shape=(*batch, h, self.control_dim), dtype=torch.float32,
                               device=device),
            solve_time=Unbounded(shape=(*batch, 1), dtype=torch.float32, device=device),
            n_evals=Unbounded(shape=(*batch, 1), dtype=torch.int64, device=device),
            early_stop=Binary(n=1, shape=(*batch, 1), dtype=torch.bool, device=device),
            quality=Unbounded(shape=(*batch, 1), dtype=torch.float32, device=device),
            cost=Unbounded(shape=(*batch, 1), dtype=torch.float32, device=device),
            shape=batch,
            device=device,
        )

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec["mpc"] = self._mpc_spec(observation_spec.device,
                                                 tuple(observation_spec.shape))
        return observation_spec

    # ------------------------------------------------------------------ data
    def _base_env(self):
        parent = self.parent
        if parent is None:
            raise RuntimeError("MPCTransform must sit in a TransformedEnv over a plant env "
                               "that exposes mpc_query()")
        env = parent.base_env
        if not hasattr(env, "mpc_query"):
            raise TypeError(f"{type(env).__name__} has no mpc_query(); the MPC transform needs "
                            "the plant env to describe its MPC problem")
        return env

    def _mpc_td(self, result: SolveResult, sol: torch.Tensor, device) -> TensorDictBase:
        """The ``"mpc"`` entry of one step (built directly: its values match its spec)."""
        f32 = torch.tensor([result.solve_time, result.quality, result.cost], device=device)
        source = {"solution": sol, "solve_time": f32[0:1], "n_evals":
                  torch.tensor([result.n_evals], device=device), "early_stop":
                  torch.tensor([result.early_stop], device=device), "quality": f32[1:2],
                  "cost": f32[2:3]}
        # _new_unsafe: no per-entry validation (TorchRL's own envs build their outputs so)
        return TensorDict._new_unsafe(source, batch_size=torch.Size([]), device=device)

    def _zero_mpc_td(self, device, batch: tuple = ()) -> TensorDictBase:
        zero = self._zero_mpc.get((device, batch))
        if zero is None:
            zero = self._zero_mpc[(device, batch)] = self._mpc_spec(device, batch).zero()
        return zero.clone()

    def _inv_call_batched(self, tensordict: TensorDictBase, queries: list) -> TensorDictBase:
        """A batched plant's step: one solve per element, by its own controller; the same
        values, element by element, as the unbatched path."""
        guess = tensordict.get(self.action_key)
        g = guess.detach()
        g = g.numpy() if g.device.type == "cpu" else g.cpu().numpy()
        n = len(queries)
        ctrls = self.batch_controllers(n)
        sol = np.empty((n, self.horizon, self.control_dim), dtype=np.float32)
        f32 = np.empty((3, n, 1), dtype=np.float32)  # solve time, quality, cost
        n_evals = np.empty((n, 1), dtype=np.int64)
        early = np.empty((n, 1), dtype=bool)
        for i, (ctrl, query) in enumerate(zip(ctrls, queries)):
            r = ctrl.solve(query, g[i])
            sol[i] = r.solution
            f32[0, i, 0], f32[1, i, 0], f32[2, i, 0] = r.solve_time, r.quality, r.cost
            n_evals[i, 0] = r.n_evals
            early[i, 0] = r.early_stop
        dev = guess.device
        s = torch.from_numpy(sol).to(dtype=guess.dtype, device=dev)
        f = torch.from_numpy(f32).to(dev)
        tensordict.set(self.action_key, s[:, 0])
        tensordict.set("mpc", TensorDict._new_unsafe(
            {"solution": s, "solve_time": f[0], "n_evals": torch.from_numpy(n_evals).to(dev),
             "early_stop": torch.from_numpy(early).to(dev), "quality": f[1], "cost": f[2]},
            batch_size=torch.Size([n]), device=dev))
        return tensordict

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        guess = tensordict.get(self.action_key)
        query = self._base_env().mpc_query()
        if isinstance(query, list):  # a batched plant: one query per element
            return self._inv_call_batched(tensordict, query)
        g = guess.detach()
        result = self.controller.solve(query, g.numpy() if g.device.type == "cpu"
                                       else g.cpu().numpy())
        dev = guess.device
        sol = torch.as_tensor(result.solution, dtype=guess.dtype, device=dev)
        tensordict.set(self.action_key, sol[0])
        tensordict.set("mpc", self._mpc_td(result, sol, dev))
        return tensordict

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase
              ) -> TensorDictBase:
        mpc = tensordict.get("mpc")
        next_tensordict.set("mpc", mpc)
        if self.reward_mode == "plant":
            return next_tensordict
        tracking = None
        if self.tracking_key is not None:
            tracking = next_tensordict.get(self.tracking_key, None)
            if tracking is None:
                raise KeyError(f"MPCTransform(tracking_key={self.tracking_key!r}): the plant "
                               f"wrote no {self.tracking_key!r} entry; set tracking_key to the "
                               "plant's tracking-error entry, or None for an effort-only reward")
            if (tracking.device.type != "cpu" or tracking.numel() != 1
                    or next_tensordict.batch_dims):
                return self._step_batched(mpc, next_tensordict, tracking)
        # float32 scalar arithmetic, as the tensors' (the same IEEE operations, one tensor)
        f32 = np.float32
        if self.reward_mode == "time":
            effort = f32(self.time_scale) * mpc.get("solve_time").numpy()[0]
        else:
            effort = f32(mpc.get("n_evals").numpy()[0]) / f32(self.solver.max_evals)
        if tracking is None:
            reward = -effort
        else:
            reward = -(effort + f32(self.tracking_scale) * abs(tracking.numpy().reshape(-1)[0]))
        dtype = next_tensordict.get("reward").dtype
        next_tensordict.set("reward", torch.tensor([reward], dtype=torch.float32).to(dtype))
        return next_tensordict

    def _step_batched(self, mpc: TensorDictBase, next_tensordict: TensorDictBase,
                      tracking: torch.Tensor) -> TensorDictBase:
        if self.reward_mode == "time":
            effort = self.time_scale * mpc.get("solve_time").float()
        else:
            effort = mpc.get("n_evals").float() / float(self.solver.max_evals)
        reward = -(effort + self.tracking_scale * tracking.abs())
        next_tensordict.set("reward", reward.to(next_tensordict.get("reward").dtype))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
               ) -> TensorDictBase:
        batch = tuple(tensordict_reset.batch_size)
        if batch:  # a batched plant: reset the controllers of the elements being reset
            mask = None if tensordict is None else tensordict.get("_reset", None)
            rows = (range(batch[0]) if mask is None
                    else np.flatnonzero(mask.reshape(batch[0], -1).any(-1).cpu().numpy()))
            ctrls = self.batch_controllers(batch[0])
            for i in rows:
                ctrls[int(i)].reset()
        else:
            self.controller.reset()  # and the solver's optional reset() (Solver protocol)
        tensordict_reset.set("mpc", self._zero_mpc_td(tensordict_reset.device, batch))
        return tensordict_reset
