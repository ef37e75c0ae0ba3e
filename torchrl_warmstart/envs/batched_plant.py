"""B plants stepped as one TorchRL env: batch ``[B]``, one TensorDict per step for all of them.

TorchRL's per-step machinery (specs, ``step_mdp``, the transform chain, the tensordicts
themselves) costs the same for one plant as for many: around a learned start at one
evaluation it costs ~15x the controller's whole step. :class:`BatchedPlantEnv` runs ``B``
independent plants -- each with its own scene, seeded noise and episode -- behind one
``EnvBase`` of batch size ``[B]``, so that the overhead is paid once per ``B`` vehicle-steps.
Under an :class:`~torchrl_warmstart.envs.mpc_transform.MPCTransform` each plant gets its own
solve (and its own copy of the solver, so stateful starts stay per vehicle); the policy sees
all ``B`` observations in one batch. Done plants are reset alone (TorchRL's partial
``"_reset"``), so ``env.rollout(T, break_when_any_done=False)`` or a collector keeps every
plant busy.

Each element is the same process as an unbatched plant seeded alike: its records are those
of ``Problem.make_env``'s env bit for bit (``tests/test_batched_plant.py``).

A plant takes part through four numpy-level methods (:class:`PlantCore`); the path-tracking
plant has them.
"""
from __future__ import annotations

from typing import Protocol, Sequence, runtime_checkable

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

__all__ = ["BatchedPlantEnv", "PlantCore"]

_DONE = ("terminated", "truncated", "done")


@runtime_checkable
class PlantCore(Protocol):
    """The numpy half of an unbatched plant env, as :class:`BatchedPlantEnv` drives it.

    ``core_reset()`` starts an episode (the plant's own seeded choices);
    ``core_step(control)`` applies a float64 control and returns ``(reward, terminated,
    truncated)``; ``core_write(buffers, i)`` writes the current observation entries into row
    ``i`` of ``buffers`` (one float32/bool numpy array per observation-spec key, shaped like
    the spec with a leading batch dimension); ``mpc_query()`` is the solver's problem now.
    """

    def core_reset(self) -> None:
        ...

    def core_step(self, control: np.ndarray) -> tuple[float, bool, bool]:
        ...

    def core_write(self, buffers: dict[str, np.ndarray], i: int) -> None:
        ...

    def mpc_query(self):
        ...


class BatchedPlantEnv(EnvBase):
    """``B`` unbatched plant envs of one kind as a single env of batch size ``[B]``.

    Args:
        plants: the plants (``Problem.make_plant``'s), all with the same specs; each keeps its
            scenes, seed and noise. Seeding this env seeds them in turn with TorchRL's chain
            (``seed`` for the first, the seed its ``set_seed`` returns for the next, as
            ``SerialEnv`` does), recorded in :attr:`seeds`.

    Examples:
        >>> from torchrl.envs.utils import check_env_specs
        >>> from torchrl_warmstart.problems.path_tracking.env import PathTrackingEnv
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> env = BatchedPlantEnv([PathTrackingEnv(generate_track(i)) for i in range(3)])
        >>> _ = env.set_seed(0)
        >>> check_env_specs(env)
        >>> env.rollout(4, break_when_any_done=False)["next", "xte"].shape  # [B, T, 1]
        torch.Size([3, 4, 1])
    """

    batch_locked = True

    def __init__(self, plants: Sequence[EnvBase]) -> None:
        plants = list(plants)
        if not plants:
            raise ValueError("BatchedPlantEnv needs at least one plant")
        for p in plants:
            missing = [m for m in ("core_reset", "core_step", "core_write", "mpc_query")
                       if not callable(getattr(p, m, None))]
            if missing:
                raise TypeError(f"{type(p).__name__} cannot be batched: it lacks "
                                f"{', '.join(missing)} (the PlantCore protocol of "
                                "torchrl_warmstart.envs.batched_plant); step it unbatched")
            if p.batch_size != torch.Size([]):
                raise ValueError(f"BatchedPlantEnv batches unbatched plants; got batch size "
                                 f"{tuple(p.batch_size)}")
        first = plants[0]
        super().__init__(device=first.device, batch_size=torch.Size([len(plants)]))
        self.plants = plants
        self.seeds: list[int | None] = [None] * len(plants)
        n = len(plants)
        self.observation_spec = first.observation_spec.clone().expand(n, *first.observation_spec.shape)
        self.action_spec = first.action_spec.clone().expand(n, *first.action_spec.shape)
        self.reward_spec = first.reward_spec.clone().expand(n, *first.reward_spec.shape)
        self.done_spec = first.full_done_spec.clone().expand(n, *first.full_done_spec.shape)
        # one numpy layout per observation entry: (B, *leaf shape), the spec's dtype
        self._layout = {k: (tuple(s.shape), _np_dtype(s.dtype))
                        for k, s in self.observation_spec.items(True, True)}
        self._cached_obs: dict[str, np.ndarray] | None = None

    # ------------------------------------------------------------------ the plant's view
    def mpc_query(self) -> list:
        """The solver's problem of every plant, in batch order."""
        return [p.mpc_query() for p in self.plants]

    # ------------------------------------------------------------------ TorchRL API
    def _set_seed(self, seed: int | None) -> None:
        for i, p in enumerate(self.plants):
            self.seeds[i] = seed
            seed = p.set_seed(seed)

    def _new_buffers(self) -> dict[str, np.ndarray]:
        return {k: np.empty(shape, dtype) for k, (shape, dtype) in self._layout.items()}

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None
        if tensordict is not None:
            m = tensordict.get("_reset", None)
            if m is not None:
                mask = m.reshape(len(self.plants), -1).any(-1).tolist()
        bufs = self._new_buffers()
        for i, p in enumerate(self.plants):
            if mask is None or mask[i]:
                p.core_reset()
            p.core_write(bufs, i)
        out = self._to_td(bufs)
        flags = torch.zeros((len(self.plants), 1), dtype=torch.bool, device=self.device)
        for k in _DONE:
            out.set(k, flags.clone())
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        a = tensordict.get("action").detach()
        u = (a.numpy() if a.device.type == "cpu" else a.cpu().numpy()).astype(np.float64)
        n = len(self.plants)
        bufs = self._new_buffers()
        reward = np.empty((n, 1), dtype=np.float32)
        flags = np.zeros((3, n, 1), dtype=bool)
        for i, p in enumerate(self.plants):
            # a copy per plant: the plant keeps it as its last control
            r, term, trunc = p.core_step(u[i].copy())
            p.core_write(bufs, i)
            reward[i, 0] = r
            flags[0, i, 0] = term
            flags[1, i, 0] = trunc
        flags[2] = flags[0] | flags[1]
        out = self._to_td(bufs)
        out.set("reward", torch.from_numpy(reward).to(self.device))
        f = torch.from_numpy(flags).to(self.device)
        for j, k in enumerate(_DONE):
            out.set(k, f[j])
        return out

    def _to_td(self, bufs: dict[str, np.ndarray]) -> TensorDictBase:
        dev = self.device
        source: dict = {}
        nested = False
        for key, arr in bufs.items():
            t = torch.from_numpy(arr).to(dev)
            if isinstance(key, tuple):  # nested observation entries
                nested = True
                node = source
                for part in key[:-1]:
                    node = node.setdefault(part, {})
                node[key[-1]] = t
            else:
                source[key] = t
        if nested:
            return TensorDict(source, batch_size=self.batch_size, device=dev)
        # built directly (no per-entry validation: the buffers have the specs' shapes)
        return TensorDict._new_unsafe(source, batch_size=self.batch_size, device=dev)


def _np_dtype(dtype: torch.dtype):
    return torch.empty((), dtype=dtype).numpy().dtype
