"""What the bicycle plants share: control specs, seeding, the noisy step, the MPC state.

:class:`BicyclePlant` is the base of
:class:`~torchrl_warmstart.problems.path_tracking.env.PathTrackingEnv`
and :class:`~torchrl_warmstart.problems.navigation.env.NavigationEnv`: an
:class:`~torchrl.envs.EnvBase`
whose action is the control ``[steer, throttle]`` actually applied (a ``Bounded`` spec
the MPC transform widens to the ``(H, 2)`` guess), whose plant is the paper's kinematic
bicycle with Gaussian noise on every state update, seeded through ``set_seed``.
"""
from __future__ import annotations

from typing import Mapping

import numba
import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Binary, Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.problems.vehicle.dynamics import BicycleParams, bicycle_step_np

__all__ = ["BicyclePlant", "bicycle_params", "bicycle_records"]


def bicycle_params(env: Mapping) -> BicycleParams:
    """Vehicle parameters from an ``env`` group (shared by the bicycle problems).

    Examples:
        >>> bicycle_params({"wheelbase": 2.89, "dt": 0.02, "v_max": 10, "v_min": 0,
        ...                 "noise_std": 0.01}).dt
        0.02
    """
    try:
        p = BicycleParams(wheelbase=float(env["wheelbase"]), dt=float(env["dt"]),
                          v_max=float(env["v_max"]), v_min=float(env["v_min"]),
                          noise_std=float(env["noise_std"]))
    except KeyError as err:
        raise ConfigError(f"env.{err.args[0]} is missing (vehicle parameters)") from err
    for key, ok in (("wheelbase", p.wheelbase > 0), ("dt", p.dt > 0), ("noise_std", p.noise_std >= 0),
                    ("v_max", p.v_max > p.v_min >= 0)):
        if not ok:
            raise ConfigError(f"env.{key}={env[key]} is invalid: need wheelbase > 0, dt > 0, "
                              "noise_std >= 0 and v_max > v_min >= 0")
    return p


def bicycle_records(rollout: TensorDictBase) -> dict[str, np.ndarray]:
    """The bicycle's per-step columns of a rollout: ``x, y, yaw, v`` (the state after the
    step) and the applied ``steer, throttle`` (the solution's first control)."""
    s = rollout.get(("next", "state")).double().numpy()
    u = rollout.get(("next", "mpc", "solution"))[:, 0].double().numpy()
    return {"x": s[:, 0], "y": s[:, 1], "yaw": s[:, 2], "v": s[:, 3],
            "steer": u[:, 0], "throttle": u[:, 1]}


@numba.njit(cache=True)
def _clean_control(u: np.ndarray, high: np.ndarray) -> None:
    """In place: NaN -> 0, then clipped to ``[-high, high]`` (+-inf go to the bounds), as
    ``np.clip(np.nan_to_num(u, nan=0.0), -high, high)``."""
    for i in range(u.shape[0]):
        v = u[i]
        if v != v:
            v = 0.0
        u[i] = min(max(v, -high[i]), high[i])


class BicyclePlant(EnvBase):
    """Base of the bicycle plants: subclasses add their observation spec and episode logic.

    Args:
        params: vehicle parameters (the plant adds ``params.noise_std`` noise).
        steer_max: steering bound (rad).
        throttle_max: acceleration bound (m/s^2).
        seed: RNG seed of the plant noise (and of the subclass's random choices).
        device: the specs' device.

    Examples:
        >>> from torchrl_warmstart.problems.path_tracking.env import PathTrackingEnv
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> isinstance(PathTrackingEnv(generate_track(0), seed=0), BicyclePlant)
        True
    """

    batch_locked = True
    #: per-step episode state (plain Python / numpy values): assigned without
    #: ``nn.Module.__setattr__``'s checks, which cost more than a plant step
    _episode_attrs = frozenset({"_state", "_last_u", "_steps", "_frame", "_segment", "_s",
                                "_progress", "_obs", "_goal_dist", "_n_hits", "_pinned", "track",
                                "_lap_flag"})

    def __setattr__(self, name: str, value) -> None:
        if name in self._episode_attrs:
            object.__setattr__(self, name, value)
        else:
            super().__setattr__(name, value)

    def __init__(self, params: BicycleParams = BicycleParams(), steer_max: float = 1.2,
                 throttle_max: float = 5.0, seed: int | None = None,
                 device: torch.device | str = "cpu") -> None:
        super().__init__(device=device, batch_size=torch.Size([]))
        self.params = params
        self.u_high = np.array([steer_max, throttle_max], dtype=np.float64)
        self._rng = np.random.default_rng(seed)
        # episode state (numpy float64; cast to the specs' float32 on output)
        self._state = np.zeros(4)
        self._last_u = np.zeros(2)
        self._steps = 0

    def _make_control_specs(self) -> None:
        """The action (the applied control), reward and done specs every plant has."""
        dev = self.device
        high = torch.as_tensor(self.u_high, dtype=torch.float32, device=dev)
        self.action_spec = Bounded(low=-high, high=high, shape=(2,), dtype=torch.float32,
                                   device=dev)
        self.reward_spec = Unbounded(shape=(1,), dtype=torch.float32, device=dev)
        self.done_spec = Composite(
            {k: Binary(n=1, shape=(1,), dtype=torch.bool, device=dev)
             for k in ("done", "terminated", "truncated")},
            shape=(),
        )

    def _set_seed(self, seed: int | None) -> None:
        self._rng = np.random.default_rng(seed)

    def _apply_control(self, tensordict: TensorDictBase) -> np.ndarray:
        """Steps the noisy bicycle with the action (NaN -> 0, clipped to the bounds);
        returns the control applied."""
        a = tensordict.get("action").detach()
        u = (a.numpy() if a.device.type == "cpu" else a.cpu().numpy()).astype(np.float64).reshape(2)
        self.advance(u)
        return u

    def advance(self, control: np.ndarray) -> np.ndarray:
        """Applies ``control`` (float64 ``(2,)``, cleaned in place: NaN -> 0, clipped to the
        bounds) to the noisy bicycle: the plant half of a step, without TensorDicts (the
        TorchRL ``_step`` and a controller loop share it)."""
        _clean_control(control, self.u_high)
        self._state = bicycle_step_np(self._state, control, self.params, rng=self._rng)
        self._last_u = control
        self._steps += 1
        return control

    def _done_entries(self, out: TensorDictBase, terminated: bool, truncated: bool) -> None:
        terminated, truncated = bool(terminated), bool(truncated)
        flags = torch.tensor([terminated, truncated, terminated or truncated], dtype=torch.bool,
                             device=self.device)
        out.set("terminated", flags[0:1])
        out.set("truncated", flags[1:2])
        out.set("done", flags[2:3])

    @property
    def state_np(self) -> np.ndarray:
        """The current plant state ``(x, y, yaw, v)`` in float64."""
        return self._state.copy()
