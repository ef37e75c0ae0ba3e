"""The race-track plant as a TorchRL :class:`~torchrl.envs.EnvBase`.

Its action is the control ``[steer, throttle]`` actually applied; wrap it in
:class:`~torchrl_warmstart.envs.mpc_transform.MPCTransform` to get an env whose
action is the MPC's initial guess.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Composite, Unbounded

from torchrl_warmstart.problems.path_tracking.io import frame_observation
from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery
from torchrl_warmstart.problems.path_tracking.tracks.track import Track, TrackFrame
from torchrl_warmstart.problems.vehicle.dynamics import BicycleParams
from torchrl_warmstart.problems.vehicle.plant import BicyclePlant

__all__ = ["PathTrackingEnv", "observation_size"]

_STATE_FEATURES = 5  # xte, heading error, speed, last steer, last throttle


def observation_size(lookahead_points: int) -> int:
    """Length of the ``"observation"`` vector for ``lookahead_points`` centerline points."""
    return _STATE_FEATURES + 2 * lookahead_points


class PathTrackingEnv(BicyclePlant):
    """Kinematic-bicycle path tracking on closed race tracks; an episode is one lap.

    Observation (what a warm-start policy needs to generalize to unseen tracks):
    ``"observation"`` = ``[xte, heading_error, v, last_steer, last_throttle]`` followed by
    ``lookahead_points`` upcoming centerline points in the vehicle frame (x forward, y
    left), spaced ``lookahead_spacing`` metres apart along the track. Also exposed:
    ``"state"`` (x, y, yaw, v), ``"xte"``, ``"progress"`` (fraction of the lap) and
    ``"lap_completed"``.

    The episode terminates when the car leaves the track (``|xte|`` beyond the track
    width) or completes a lap (``lap_completed`` tells them apart); it is truncated
    after ``max_steps``. The reward of this plant alone is ``-|xte|``.

    Args:
        tracks: a track or several; each reset picks one uniformly (seeded).
        params: vehicle parameters (the plant adds ``params.noise_std`` noise).
        steer_max: steering bound (rad).
        throttle_max: acceleration bound (m/s^2).
        lookahead_points: number of centerline points in the observation.
        lookahead_spacing: their spacing (m).
        random_start: start each lap at a random point of the track (else at waypoint 0).
        v0: initial speed (m/s).
        max_steps: truncation; default 3x the steps of a lap at ``params.v_max``.
        seed: RNG seed (noise, track and start choice).

    Examples:
        >>> from torchrl.envs.utils import check_env_specs
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> env = PathTrackingEnv(generate_track(0), seed=0)
        >>> check_env_specs(env)
        >>> env.rollout(5)["next", "xte"].shape
        torch.Size([5, 1])
    """

    def __init__(self, tracks: Track | Sequence[Track], params: BicycleParams = BicycleParams(),
                 steer_max: float = 1.2, throttle_max: float = 5.0, lookahead_points: int = 10,
                 lookahead_spacing: float = 0.5, random_start: bool = False, v0: float = 0.0,
                 max_steps: int | None = None, seed: int | None = None,
                 device: torch.device | str = "cpu") -> None:
        super().__init__(params, steer_max, throttle_max, seed=seed, device=device)
        self.tracks = [tracks] if isinstance(tracks, Track) else list(tracks)
        if not self.tracks:
            raise ValueError("PathTrackingEnv needs at least one track")
        self.lookahead_points = int(lookahead_points)
        self.lookahead_spacing = float(lookahead_spacing)
        self._offsets = self.lookahead_spacing * np.arange(1, self.lookahead_points + 1)
        self.random_start = bool(random_start)
        self.v0 = float(v0)
        self._max_steps_cfg = max_steps
        self._make_specs()
        self.track = self.tracks[0]
        self._segment = 0
        self._s = 0.0
        self._progress = 0.0
        self._frame = None
        self._lap_flag = False
        if seed is not None:
            self.set_seed(seed)

    def _make_specs(self) -> None:
        obs_dim = observation_size(self.lookahead_points)
        self.observation_spec = Composite(
            observation=Unbounded(shape=(obs_dim,), dtype=torch.float32, device=self.device),
            state=Unbounded(shape=(4,), dtype=torch.float32, device=self.device),
            xte=Unbounded(shape=(1,), dtype=torch.float32, device=self.device),
            progress=Unbounded(shape=(1,), dtype=torch.float32, device=self.device),
            lap_completed=Binary(n=1, shape=(1,), dtype=torch.bool, device=self.device),
            shape=(),
        )
        self._make_control_specs()

    # ------------------------------------------------------------------ TorchRL API
    def _max_steps(self) -> int:
        if self._max_steps_cfg is not None:
            return int(self._max_steps_cfg)
        return int(math.ceil(3.0 * self.track.length / (self.params.v_max * self.params.dt)))

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        self.begin_lap()
        out = self._observe(lap_completed=False)
        out.update(self.full_done_spec.zero())
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        self._apply_control(tensordict)
        lap, off, truncated = self.track_step()
        out = self._observe(lap_completed=lap)
        out.set("reward", torch.tensor([-abs(self._frame.xte)], dtype=torch.float32,
                                        device=self.device))
        self._done_entries(out, bool(lap or off), bool(truncated))
        return out

    # ------------------------------------------------------------------ numpy core
    def begin_lap(self) -> None:
        """The numpy half of a reset: picks the track and start, puts the car there."""
        self.track = self.tracks[int(self._rng.integers(len(self.tracks)))] if len(self.tracks) > 1 \
            else self.tracks[0]
        s0 = float(self._rng.uniform(0, self.track.length)) if self.random_start else 0.0
        pose = self.track.pose_at(s0)
        self._state = np.array([pose[0], pose[1], pose[2], self.v0])
        self._last_u = np.zeros(2)
        self._project(None)
        self._s = self._frame.s
        self._progress = 0.0
        self._steps = 0

    def track_step(self, observe: bool = True) -> tuple[bool, bool, bool]:
        """The numpy half of a step after :meth:`advance`: the car's track frame, lap
        progress and ending. Returns ``(lap_completed, off_track, truncated)``.

        ``observe=False`` skips the observation (a controller loop computes its own).
        """
        self._project(self._segment, observe)
        self._progress += self.track.progress_delta(self._s, self._frame.s)
        self._s = self._frame.s
        lap = self._progress >= self.track.length
        off = self._frame.off_track
        truncated = (not lap and not off) and self._steps >= self._max_steps()
        return bool(lap), bool(off), bool(truncated)

    # ------------------------------------------------------------------ PlantCore (batching)
    def core_reset(self) -> None:
        """:class:`~torchrl_warmstart.envs.batched_plant.PlantCore`: :meth:`begin_lap`."""
        self.begin_lap()
        self._lap_flag = False

    def core_step(self, control: np.ndarray) -> tuple[float, bool, bool]:
        """:class:`~torchrl_warmstart.envs.batched_plant.PlantCore`: one step, what
        :meth:`_step` computes, as ``(reward, terminated, truncated)``."""
        self.advance(control)
        lap, off, truncated = self.track_step()
        self._lap_flag = lap
        return -abs(self._frame.xte), bool(lap or off), bool(truncated)

    def core_write(self, buffers: dict[str, np.ndarray], i: int) -> None:
        """:class:`~torchrl_warmstart.envs.batched_plant.PlantCore`: row ``i`` of the
        observation entries (the float32 values :meth:`_observe` writes)."""
        buffers["observation"][i] = self._obs
        buffers["state"][i] = self._state
        buffers["xte"][i, 0] = self._frame.xte
        buffers["progress"][i, 0] = self._progress / self.track.length
        buffers["lap_completed"][i, 0] = self._lap_flag

    @property
    def progress(self) -> float:
        """The lap fraction driven so far."""
        return self._progress / self.track.length

    def _project(self, hint: int | None, observe: bool = True) -> None:
        """The track frame of the current state (and its float32 observation), one call."""
        obs = np.empty(observation_size(self.lookahead_points) if observe else 0, dtype=np.float32)
        seg, t, s, xte, eth, off = frame_observation(self.track, self._state, self._last_u,
                                                     self._offsets, obs, hint)
        self._frame = TrackFrame(int(seg), float(t), float(s), float(xte), float(eth), bool(off))
        self._segment = self._frame.segment
        self._obs = obs

    # ------------------------------------------------------------------ helpers
    def _observe(self, lap_completed: bool) -> TensorDict:
        f = self._frame
        dev = self.device
        f32 = torch.tensor([f.xte, self._progress / self.track.length], dtype=torch.float32,
                           device=dev)
        source = {
            "observation": torch.from_numpy(self._obs).to(dev),
            "state": torch.as_tensor(self._state, dtype=torch.float32, device=dev),
            "xte": f32[0:1],
            "progress": f32[1:2],
            "lap_completed": torch.tensor([lap_completed], dtype=torch.bool, device=dev),
        }
        # built directly (no per-entry validation: the values match the specs by construction)
        return TensorDict._new_unsafe(source, batch_size=torch.Size([]), device=dev)

    def mpc_query(self) -> PathTrackingQuery:
        """The MPC problem at the current (measured) state, for the MPC transform."""
        return PathTrackingQuery(self.track, self._state.copy(), self._last_u.copy(),
                                 self._segment)

