"""The pendulum plant as a TorchRL :class:`~torchrl.envs.EnvBase` (action = the torque applied).

Wrap it in :class:`~torchrl_warmstart.envs.mpc_transform.MPCTransform` with
``reward_mode="plant"`` and an :class:`~torchrl_warmstart.mpc.mppi.MPPISolver` on
:class:`~torchrl_warmstart.problems.pendulum.model.PendulumMPPIModel` to get an env whose
action is the MPC's initial guess ``(H, 1)``
(:meth:`PendulumProblem.make_env <torchrl_warmstart.problems.pendulum.problem.PendulumProblem>`
does exactly that).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from torchrl_warmstart.problems.pendulum.model import (PendulumCostWeights, PendulumParams,
                                                       PendulumQuery, pendulum_step,
                                                       upright_error)

__all__ = ["PendulumEnv", "PENDULUM_OBSERVATION"]

#: the entries of ``"observation"``
PENDULUM_OBSERVATION = ("cos_theta", "sin_theta", "theta_dot", "last_torque")


class PendulumEnv(EnvBase):
    """Torque-limited pendulum swing-up; one of ``scenes`` per episode.

    Every step applies the torque (clipped to ``[-torque_max, torque_max]``), integrates
    one semi-implicit Euler step of the scene's pendulum and adds Gaussian noise of std
    ``noise_std`` (rad/s) to ``theta_dot``. The episode succeeds (``swung_up``,
    terminated) once the angle error to the upright stayed below ``upright_tol`` for
    ``hold_steps`` consecutive steps, and is truncated after ``max_steps``.

    Entries: ``"observation"`` ``(4,)`` = ``[cos theta, sin theta, theta_dot, last
    torque]``, ``"state"`` ``(2,)`` = ``(theta, theta_dot)`` (``theta = 0`` hanging down,
    ``pi`` upright), ``"angle_error"`` ``(1,)`` (rad, signed, to the upright),
    ``"upright"`` (within ``upright_tol`` this step), ``"swung_up"``; reward ``-(angle e^2
    + velocity theta_dot^2 + torque u^2)`` of the step, the MPC's running cost with
    ``cost_weights``.

    Args:
        scenes: the pendulum variants (one drawn per episode).
        torque_max: the torque bound (N m).
        cost_weights: the running cost the reward negates (the solver's weights).
        noise_std: std of the noise on ``theta_dot`` per step (rad/s); 0: deterministic.
        upright_tol: |angle error| (rad) that counts as upright.
        hold_steps: consecutive upright steps for success.
        max_steps: truncation.
        random_start: ``theta`` uniform on the circle, ``theta_dot`` uniform in
            ``[-random_speed, random_speed]`` (expert data, fine-tuning); else hanging down
            at rest (evaluation).
        random_speed: see ``random_start`` (rad/s).
        seed: RNG seed (noise, scene and start draws).
        device: the specs' device.

    Examples:
        >>> from torchrl.envs.utils import check_env_specs
        >>> env = PendulumEnv([PendulumParams()], seed=0)
        >>> check_env_specs(env)
        >>> env.rollout(5)["next", "observation"].shape
        torch.Size([5, 4])
    """

    batch_locked = True

    def __init__(self, scenes: PendulumParams | Sequence[PendulumParams], torque_max: float = 4.0,
                 cost_weights: PendulumCostWeights = PendulumCostWeights(),
                 noise_std: float = 0.0, upright_tol: float = 0.1, hold_steps: int = 20,
                 max_steps: int = 300, random_start: bool = False, random_speed: float = 2.0,
                 seed: int | None = None, device: torch.device | str = "cpu") -> None:
        super().__init__(device=device, batch_size=torch.Size([]))
        self.scenes = [scenes] if isinstance(scenes, PendulumParams) else list(scenes)
        if not self.scenes:
            raise ValueError("PendulumEnv needs at least one scene (PendulumParams)")
        dts = {p.dt for p in self.scenes}
        if len(dts) > 1:
            raise ValueError(f"the scenes of one PendulumEnv share one control period, got "
                             f"dt {sorted(dts)}")
        if not torque_max > 0 or not upright_tol > 0 or hold_steps < 1 or max_steps < 1:
            raise ValueError(f"torque_max and upright_tol must be > 0, hold_steps and max_steps "
                             f">= 1; got {torque_max}, {upright_tol}, {hold_steps}, {max_steps}")
        if not noise_std >= 0 or not random_speed >= 0:
            raise ValueError(f"noise_std and random_speed must be >= 0, got {noise_std}, "
                             f"{random_speed}")
        self.torque_max = float(torque_max)
        self.cost_weights = cost_weights
        self.noise_std = float(noise_std)
        self.upright_tol = float(upright_tol)
        self.hold_steps = int(hold_steps)
        self.max_steps = int(max_steps)
        self.random_start = bool(random_start)
        self.random_speed = float(random_speed)
        self._rng = np.random.default_rng(seed)
        self._make_specs()
        self.scene_index = 0
        self._state = np.zeros(2)
        self._last_u = 0.0
        self._held = 0
        self._steps = 0
        if seed is not None:
            self.set_seed(seed)

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        dev = self.device

        def flag() -> Binary:
            return Binary(n=1, shape=(1,), dtype=torch.bool, device=dev)

        self.observation_spec = Composite(
            observation=Unbounded(shape=(len(PENDULUM_OBSERVATION),), dtype=torch.float32,
                                  device=dev),
            state=Unbounded(shape=(2,), dtype=torch.float32, device=dev),
            angle_error=Bounded(low=-math.pi, high=math.pi, shape=(1,), dtype=torch.float32,
                                device=dev),
            upright=flag(), swung_up=flag(),
            shape=(),
        )
        self.action_spec = Bounded(low=-self.torque_max, high=self.torque_max, shape=(1,),
                                   dtype=torch.float32, device=dev)
        self.reward_spec = Unbounded(shape=(1,), dtype=torch.float32, device=dev)
        self.done_spec = Composite({k: flag() for k in ("done", "terminated", "truncated")},
                                   shape=())

    # ------------------------------------------------------------------ TorchRL API
    def _set_seed(self, seed: int | None) -> None:
        self._rng = np.random.default_rng(seed)

    @property
    def scene(self) -> PendulumParams:
        """The pendulum of the current episode."""
        return self.scenes[self.scene_index]

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        self.scene_index = int(self._rng.integers(len(self.scenes))) if len(self.scenes) > 1 else 0
        if self.random_start:
            self._state = np.array([self._rng.uniform(-math.pi, math.pi),
                                    self._rng.uniform(-self.random_speed, self.random_speed)])
        else:
            self._state = np.zeros(2)
        self._last_u = 0.0
        self._steps = 0
        self._held = int(self._upright())
        out = self._observe()
        out.update(self.full_done_spec.zero())
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        u = float(tensordict.get("action").reshape(-1)[0])
        u = min(max(0.0 if math.isnan(u) else u, -self.torque_max), self.torque_max)
        self._state = pendulum_step(self._state, u, self.scene)
        if self.noise_std > 0:
            self._state[1] += self._rng.normal(0.0, self.noise_std)
        self._last_u = u
        self._steps += 1
        self._held = self._held + 1 if self._upright() else 0
        out = self._observe()
        w = self.cost_weights
        e = float(upright_error(self._state[0]))
        reward = -(w.angle * e * e + w.velocity * self._state[1] ** 2 + w.torque * u * u)
        success = self._held >= self.hold_steps
        truncated = (not success) and self._steps >= self.max_steps
        dev = self.device
        out.set("reward", torch.tensor([reward], dtype=torch.float32, device=dev))
        out.set("terminated", torch.tensor([success], dtype=torch.bool, device=dev))
        out.set("truncated", torch.tensor([truncated], dtype=torch.bool, device=dev))
        out.set("done", torch.tensor([success or truncated], dtype=torch.bool, device=dev))
        return out

    def _upright(self) -> bool:
        return abs(float(upright_error(self._state[0]))) < self.upright_tol

    def _observe(self) -> TensorDict:
        theta, omega = self._state
        e = float(upright_error(theta))
        upright = abs(e) < self.upright_tol
        dev = self.device
        f32 = torch.float32
        return TensorDict({
            "observation": torch.tensor([math.cos(theta), math.sin(theta), omega, self._last_u],
                                        dtype=f32, device=dev),
            "state": torch.tensor([theta, omega], dtype=f32, device=dev),
            "angle_error": torch.tensor([e], dtype=f32, device=dev),
            "upright": torch.tensor([upright], dtype=torch.bool, device=dev),
            "swung_up": torch.tensor([self._held >= self.hold_steps], dtype=torch.bool, device=dev),
        }, batch_size=[], device=dev)

    # ------------------------------------------------------------------ the MPC's view
    def mpc_query(self) -> PendulumQuery:
        """The MPC problem at the current (measured) state, for the MPC transform."""
        return PendulumQuery(self._state.copy(), self.scene)

    @property
    def state_np(self) -> np.ndarray:
        """The current ``(theta, theta_dot)`` in float64."""
        return self._state.copy()
