"""The one episode runner: ``env.rollout`` with the policy's inference time recorded.

Evaluation, expert data and training-time evaluation all drive episodes through
:func:`rollout_episode`; :func:`run_episode` adds the problem's view (seeding and the
start of the episode, per-step records, how it ended). The reported solve time of a
step is the solver's wall time plus the policy's (``"policy_time"``, written by
:class:`TimedPolicy` next to the guess).
"""
from __future__ import annotations

import time
from typing import Callable

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.envs import EnvBase

from torchrl_warmstart.problems.base import Episode, Problem

__all__ = ["TimedPolicy", "rollout_episode", "run_episode"]

_NO_LIMIT = 10**9


class TimedPolicy(TensorDictModuleBase):
    """Runs ``policy`` and writes its wall time (s) under ``time_key`` as a ``(1,)`` float.

    Examples:
        >>> from tensordict import TensorDict
        >>> from torchrl_warmstart.mpc import ZerosWarmStart
        >>> td = TimedPolicy(ZerosWarmStart(25))(TensorDict({}, []))
        >>> td["action"].shape, bool(td["policy_time"] >= 0)
        (torch.Size([25, 2]), True)
    """

    def __init__(self, policy: TensorDictModuleBase, time_key: NestedKey = "policy_time") -> None:
        super().__init__()
        self.policy = policy
        self.time_key = time_key
        self.in_keys = list(getattr(policy, "in_keys", []))
        self.out_keys = [*getattr(policy, "out_keys", []), time_key]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        t0 = time.perf_counter()
        out = self.policy(tensordict)
        elapsed = time.perf_counter() - t0
        out.set(self.time_key, torch.tensor([elapsed], dtype=torch.float64, device=out.device))
        return out


def rollout_episode(env: EnvBase, policy: TensorDictModuleBase, max_steps: int | None = None,
                    on_step: Callable[[TensorDictBase], None] | None = None) -> TensorDictBase:
    """One episode of ``env`` (reset included) with ``policy`` timed at every step.

    Args:
        env: any env, typically the MPC env (action = initial guess).
        policy: the warm-start policy.
        max_steps: hard stop (``None``: until the env is done).
        on_step: called with each step's tensordict (progress bars).

    Returns:
        The stacked rollout (``[T]``), ``"policy_time"`` at the root of every step.
    """
    def callback(_env, td):
        if on_step is not None:
            on_step(td)

    with torch.no_grad():
        return env.rollout(_NO_LIMIT if max_steps is None else int(max_steps), TimedPolicy(policy),
                           break_when_any_done=True, callback=callback if on_step else None)


def run_episode(problem: Problem, env: EnvBase, policy: TensorDictModuleBase, seed: int,
                start: int = 0, max_steps: int | None = None, progress_bar: bool = False,
                desc: str = "episode", meta: dict | None = None) -> Episode:
    """Seeds torch and the problem's episode, drives it, and returns its :class:`Episode`.

    Args:
        problem: the problem the env belongs to (seeding, start, records, outcome).
        env: the MPC env from ``problem.make_env``.
        policy: the warm-start policy.
        seed: seeds torch, the plant's noise and the problem's solver streams.
        start: the problem's start index (a spawn; 0 for a lap).
        max_steps: hard stop; an episode cut there is ``truncated``.
        progress_bar: a tqdm bar of the env's ``"progress"`` entry when it has one.
        desc: the bar's label.
        meta: copied into ``Episode.meta``.
    """
    from tqdm.auto import tqdm

    torch.manual_seed(seed)
    problem.begin_episode(env, seed, start)
    bar = tqdm(total=100, desc=desc, unit="%", leave=False, disable=not progress_bar,
               mininterval=1.0)
    shown = [0]

    def on_step(td: TensorDictBase) -> None:
        prog = td.get(("next", "progress"), None)
        if prog is None:
            return
        pct = int(min(max(float(prog.reshape(-1)[0]), 0.0), 1.0) * 100)
        if pct > shown[0]:
            bar.update(pct - shown[0])
            shown[0] = pct

    rollout = rollout_episode(env, policy, max_steps, on_step if progress_bar else None)
    bar.close()
    last = rollout[-1].get("next")
    success, failure, _timed_out = problem.outcome(last)
    cut = not bool(last.get("done"))  # stopped by max_steps, not by the env
    return Episode(problem.records(rollout), success=success, failure=failure, truncated=cut,
                   meta=dict(meta or {}))
