"""A transformed env that can be saved mid-episode and continue that very episode.

TorchRL's :class:`~torchrl.collectors.Collector` keeps the tensordict its next step
starts from (the observation, the step count, the episode's reward so far, ...) to
itself, and resets its env when it is built. :class:`ResumableEnv` makes a resume
point out of public API only:

- it remembers the tensordict its last :meth:`~torchrl.envs.EnvBase.reset` or
  :meth:`~torchrl.envs.EnvBase.step_and_maybe_reset` handed out (:attr:`last_output`,
  which is what a collector steps from next),
- it pickles without its weak reference to the collector
  (:meth:`~torchrl.envs.EnvBase.register_collector`; the unpickled env has none until a
  collector registers itself again),
- :meth:`resume_at` makes its next ``reset()`` return a saved tensordict instead of
  resetting anything, so a collector *built from the unpickled env* starts where the saved
  one stopped: same plant state, same solver and expert generators, same carrier.

Examples:
    >>> data = ResumableEnv.snapshot(env)          # between two batches  # doctest: +SKIP
    >>> env = ResumableEnv.restore(data)            # armed: reset() continues  # doctest: +SKIP
    >>> collector = Collector(env, policy, frames_per_batch=10)  # doctest: +SKIP
"""
from __future__ import annotations

import pickle
import weakref
from typing import Any

from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv

__all__ = ["ResumableEnv"]


class ResumableEnv(TransformedEnv):
    """A :class:`~torchrl.envs.TransformedEnv` whose episode survives a pickle.

    Built and used exactly like a ``TransformedEnv`` (same arguments, same steps: nothing
    changes while no :meth:`resume_at` is pending).

    Examples:
        >>> from torchrl.envs import PendulumEnv, StepCounter
        >>> env = ResumableEnv(PendulumEnv(seed=0), StepCounter())
        >>> _, td = env.step_and_maybe_reset(env.rand_action(env.reset()))
        >>> copy = ResumableEnv.restore(ResumableEnv.snapshot(env))
        >>> copy.reset()["step_count"]  # the episode goes on
        tensor([1])
        >>> copy.reset()["step_count"]  # then resets are resets again
        tensor([0])
    """

    #: what the last reset / step_and_maybe_reset returned (class defaults: the
    #: TransformedEnv's attribute look-up must not fall through to the base env)
    _wst_last: TensorDictBase | None = None
    #: the tensordict the next reset returns instead of resetting
    _wst_resume: TensorDictBase | None = None

    @property
    def last_output(self) -> TensorDictBase | None:
        """The tensordict the last ``reset()`` or ``step_and_maybe_reset()`` returned (the
        next step's input), ``None`` before the first reset."""
        return self._wst_last

    def resume_at(self, tensordict: TensorDictBase) -> None:
        """Makes the next ``reset()`` return a copy of ``tensordict`` and touch nothing:
        no plant, transform or generator is reset, the episode continues from there."""
        self._wst_resume = tensordict.clone()

    def reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        """:meth:`~torchrl.envs.EnvBase.reset`, or the pending :meth:`resume_at` tensordict."""
        if self._wst_resume is not None:
            out, self._wst_resume = self._wst_resume, None
        else:
            out = super().reset(tensordict, **kwargs)
        self._wst_last = out
        return out

    def step_and_maybe_reset(self, tensordict: TensorDictBase
                             ) -> tuple[TensorDictBase, TensorDictBase]:
        """:meth:`~torchrl.envs.EnvBase.step_and_maybe_reset`, remembering the second
        tensordict (:attr:`last_output`)."""
        out, nxt = super().step_and_maybe_reset(tensordict)
        self._wst_last = nxt
        return out, nxt

    def __getstate__(self) -> dict[str, Any]:
        # weak references (the registered collector's) cannot be pickled; the class default
        # (no collector) stands in for them until a collector registers itself again
        return {k: v for k, v in super().__getstate__().items()
                if not isinstance(v, weakref.ReferenceType)}

    @staticmethod
    def snapshot(env: ResumableEnv) -> bytes:
        """The pickled ``env``, mid-episode, with its :attr:`last_output`.

        Raises:
            pickle.PicklingError, TypeError, AttributeError: something in the env cannot be
                pickled.
        """
        return pickle.dumps(env)

    @staticmethod
    def restore(snapshot: bytes) -> ResumableEnv:
        """The env of a :meth:`snapshot`, armed to continue its episode on the next
        ``reset()`` (the one a collector makes when it is built)."""
        env = pickle.loads(snapshot)
        if not isinstance(env, ResumableEnv):
            raise TypeError(f"not a ResumableEnv snapshot: {type(env).__name__}")
        if env.last_output is not None:
            env.resume_at(env.last_output)
        return env
