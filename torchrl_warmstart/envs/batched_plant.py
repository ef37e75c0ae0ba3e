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
plant has them. Any other unbatched plant env (navigation, the pendulum, a user's own) takes
part through its own ``_reset``/``_step`` (one small TensorDict per plant and step, the same
values; TorchRL's machinery is still paid once per batch).
"""
from __future__ import annotations

from typing import Protocol, Sequence, runtime_checkable

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

__all__ = ["BatchedPlantEnv", "PlantCore", "EnvCore"]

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


class EnvCore:
    """:class:`PlantCore` of any unbatched plant env, through its own TorchRL ``_reset`` and
    ``_step`` (the same code, so the same values as the plant stepped alone).

    Examples:
        >>> from torchrl_warmstart.problems.navigation.env import NavigationEnv
        >>> from torchrl_warmstart.problems.navigation.maps import get_map
        >>> core = EnvCore(NavigationEnv(get_map("straight_0"), seed=0))
        >>> core.core_reset()
        >>> reward, terminated, truncated = core.core_step(np.zeros(2))
        >>> terminated, truncated
        (False, False)
    """

    def __init__(self, env: EnvBase) -> None:
        self.env = env
        self._td: TensorDictBase | None = None

    def core_reset(self) -> None:
        self._td = self.env._reset(None)

    def core_step(self, control: np.ndarray) -> tuple[float, bool, bool]:
        # the action as the env would get it: float32 (control came from float32: exact)
        action = torch.from_numpy(np.asarray(control, dtype=np.float32)).to(self.env.device)
        out = self.env._step(TensorDict._new_unsafe({"action": action}, batch_size=torch.Size([]),
                                                    device=self.env.device))
        self._td = out
        return (float(out.get("reward").reshape(-1)[0]), bool(out.get("terminated")),
                bool(out.get("truncated")))

    def core_write(self, buffers: dict[str, np.ndarray], i: int) -> None:
        for key, buf in buffers.items():
            buf[i] = self._td.get(key).detach().cpu().numpy()

    def mpc_query(self):
        return self.env.mpc_query()


class BatchedPlantEnv(EnvBase):
    """``B`` unbatched plant envs of one kind as a single env of batch size ``[B]``.

    Args:
        plants: the plants (``Problem.make_plant``'s), all with the same specs; each keeps its
            scenes, seed and noise. Seeding this env seeds them in turn with TorchRL's chain
            (``seed`` for the first, the seed its ``set_seed`` returns for the next, as
            ``SerialEnv`` does), recorded in :attr:`seeds` (and :attr:`seed_epoch` counts the
            seedings: the MPC transform reseeds its per-element solvers from them).
            A plant without the :class:`PlantCore` methods is driven through
            :class:`EnvCore`. The plants' done flags are the root ``terminated``,
            ``truncated`` and ``done`` of shape ``(1,)`` (every plant of this library).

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
        first = plants[0]
        for p in plants:
            if not isinstance(p, EnvBase):
                raise TypeError(f"BatchedPlantEnv batches TorchRL plant envs; got "
                                f"{type(p).__name__}")
            if p.batch_size != torch.Size([]):
                raise ValueError(f"BatchedPlantEnv batches unbatched plants; got batch size "
                                 f"{tuple(p.batch_size)}")
            if p.observation_spec != first.observation_spec or p.action_spec != first.action_spec:
                raise ValueError(f"BatchedPlantEnv needs plants with one observation and action "
                                 f"spec; {type(p).__name__} #{plants.index(p)} differs from the "
                                 "first (build them with the same env config)")
        cores = [p if all(callable(getattr(p, m, None)) for m in
                          ("core_reset", "core_step", "core_write", "mpc_query"))
                 else EnvCore(p) for p in plants]
        super().__init__(device=first.device, batch_size=torch.Size([len(plants)]))
        self.plants = plants
        self._cores = cores
        self.seeds: list[int | None] = [None] * len(plants)
        self.seed_epoch = 0
        n = len(plants)
        self.observation_spec = first.observation_spec.clone().expand(n, *first.observation_spec.shape)
        self.action_spec = first.action_spec.clone().expand(n, *first.action_spec.shape)
        self.reward_spec = first.reward_spec.clone().expand(n, *first.reward_spec.shape)
        self.done_spec = first.full_done_spec.clone().expand(n, *first.full_done_spec.shape)
        # one numpy layout per observation entry: (B, *leaf shape), the spec's dtype
        self._layout = {k: (tuple(s.shape), _np_dtype(s.dtype))
                        for k, s in self.observation_spec.items(True, True)}

    # ------------------------------------------------------------------ the plant's view
    def mpc_query(self) -> list:
        """The solver's problem of every plant, in batch order."""
        return [c.mpc_query() for c in self._cores]

    # ------------------------------------------------------------------ TorchRL API
    def _set_seed(self, seed: int | None) -> None:
        for i, p in enumerate(self.plants):
            self.seeds[i] = seed
            seed = p.set_seed(seed)
        self.seed_epoch += 1

    def _new_buffers(self) -> dict[str, np.ndarray]:
        return {k: np.empty(shape, dtype) for k, (shape, dtype) in self._layout.items()}

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None
        if tensordict is not None:
            m = tensordict.get("_reset", None)
            if m is not None:
                mask = m.reshape(len(self.plants), -1).any(-1).tolist()
        bufs = self._new_buffers()
        for i, c in enumerate(self._cores):
            if mask is None or mask[i]:
                c.core_reset()
            c.core_write(bufs, i)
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
        for i, c in enumerate(self._cores):
            # a copy per plant: the plant keeps it as its last control
            r, term, trunc = c.core_step(u[i].copy())
            c.core_write(bufs, i)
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
