"""The one episode runner: ``env.rollout`` with the policy's inference time recorded.

Evaluation, expert data and training-time evaluation all drive episodes through
:func:`rollout_episode`; :func:`run_episode` adds the problem's view (seeding and the
start of the episode, per-step records, how it ended). The reported solve time of a
step is the solver's wall time plus the policy's (``"policy_time"``, written by
:class:`TimedPolicy` next to the guess).
"""
from __future__ import annotations

import gc
import time
from typing import Callable

import torch
from tensordict import TensorDict, TensorDictBase, is_tensor_collection
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.envs import EnvBase

from torchrl_warmstart.problems.base import Episode, Problem

__all__ = ["TimedPolicy", "lean_rollout", "rollout_episode", "run_episode", "settle_heap"]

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


def _lean_parts(env: EnvBase):
    """``(base_env, mpc_transform)`` when ``env`` is a plant under exactly one
    :class:`~torchrl_warmstart.envs.mpc_transform.MPCTransform` (what ``Problem.make_env``
    builds), else ``None``."""
    from torchrl.envs import TransformedEnv

    from torchrl_warmstart.envs.mpc_transform import MPCTransform

    if type(env) is not TransformedEnv or not isinstance(env.transform, MPCTransform):
        return None
    if env.base_env.batch_size != torch.Size([]) or getattr(env.base_env, "run_type_checks", False):
        return None
    return env.base_env, env.transform


def lean_rollout(env: EnvBase, policy: TensorDictModuleBase, max_steps: int,
                 on_step: Callable[[TensorDictBase], None] | None = None) -> TensorDictBase:
    """``env.rollout(max_steps, policy, break_when_any_done=True)`` without TorchRL's
    per-step machinery, for a plant under an :class:`~torchrl_warmstart.envs.mpc_transform.
    MPCTransform`.

    Each step runs the same code as the TorchRL loop -- the policy, the transform's
    ``_inv_call`` (the solve) and ``_step`` (the reward), the plant's ``_step`` -- and
    skips what only costs time on this env: spec and device handling, the transform
    chain's dispatch and ``step_mdp``'s key bookkeeping (the next root is the ``next``
    entry without the reward). The stacked rollout has the entries of ``env.rollout``'s
    (``ProblemConformance.test_lean_loop_matches_torchrl`` checks the records of every
    shipped problem bit for bit), at a fraction of its cost per step
    (``benchmarks/bench_step.py``).

    Examples:
        >>> from torchrl_warmstart.infra.config_files import load_group
        >>> from torchrl_warmstart.mpc import ZerosWarmStart
        >>> from torchrl_warmstart.problems import make_problem
        >>> problem = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"))
        >>> env = problem.make_env(problem.load_scenes(["generated_0"]), seed=0,
        ...                        solver=problem.make_solver(budget=5))
        >>> ro = lean_rollout(env, TimedPolicy(ZerosWarmStart(25)), 4)
        >>> ro.batch_size, ro["next", "mpc", "n_evals"].shape
        (torch.Size([4]), torch.Size([4, 1]))
    """
    base, transform = _lean_parts(env)
    td = env.reset()
    steps = []
    for _ in range(int(max_steps)):
        td = policy(td)
        td_in = transform._inv_call(td.copy())
        nxt = transform._step(td_in, base._step(td_in))
        td.set("next", nxt)
        steps.append(td)
        td = nxt.exclude("reward")
        if on_step is not None:
            on_step(td)
        if bool(nxt.get("done").any()):
            break
    return _stack_steps(steps)


def _stack_steps(steps: list[TensorDictBase]) -> TensorDictBase:
    """``torch.stack(steps)`` for tensordicts of one structure, one ``torch.stack`` per leaf
    (tensordict's generic stack checks every step's every entry: ~0.3 ms per step here)."""
    first = steps[0]
    out = {}
    for key, value in first.items():
        if is_tensor_collection(value):
            out[key] = _stack_steps([s.get(key) for s in steps])
        else:
            out[key] = torch.stack([s.get(key) for s in steps])
    return TensorDict(out, batch_size=[len(steps), *first.batch_size], device=first.device)


def rollout_episode(env: EnvBase, policy: TensorDictModuleBase, max_steps: int | None = None,
                    on_step: Callable[[TensorDictBase], None] | None = None,
                    lean: bool = True) -> TensorDictBase:
    """One episode of ``env`` (reset included) with ``policy`` timed at every step.

    Args:
        env: any env, typically the MPC env (action = initial guess).
        policy: the warm-start policy.
        max_steps: hard stop (``None``: until the env is done).
        on_step: called with each step's tensordict (progress bars).
        lean: run an MPC env (``Problem.make_env``'s) through :func:`lean_rollout` (same
            entries, a fraction of the per-step cost); ``False``, or any other env: TorchRL's
            ``env.rollout``.

    Returns:
        The stacked rollout (``[T]``), ``"policy_time"`` at the root of every step.
    """
    def callback(_env, td):
        if on_step is not None:
            on_step(td)

    steps = _NO_LIMIT if max_steps is None else int(max_steps)
    with torch.no_grad():
        if lean and _lean_parts(env) is not None:
            return lean_rollout(env, TimedPolicy(policy), steps, on_step)
        return env.rollout(steps, TimedPolicy(policy), break_when_any_done=True,
                           callback=callback if on_step else None)


def settle_heap() -> None:
    """Collects garbage and freezes what survives (``gc.freeze``), before a timed episode.

    A process that has imported torch, TorchRL and the library holds about 420k objects;
    a full collection of them, when Python's collector happens to run one inside a timed
    step, took 445 ms of CPU on the project's 2-core machine and so added ~160 µs to the
    mean step of the one episode it fell in (whichever start was being timed). Frozen,
    those objects are never traversed again; the episode's own garbage is still collected.
    Real-time controllers do the same after start-up (see docs/controller.md).
    """
    gc.collect()
    gc.freeze()


def run_episode(problem: Problem, env: EnvBase, policy: TensorDictModuleBase, seed: int,
                start: int = 0, max_steps: int | None = None, progress_bar: bool = False,
                desc: str = "episode", meta: dict | None = None, lean: bool = True) -> Episode:
    """Seeds torch and the problem's episode, drives it, and returns its :class:`Episode`.

    Args:
        problem: the problem the env belongs to: its defining half
            (:class:`~torchrl_warmstart.problems.definition.ProblemDefinition`) seeds, starts
            and judges the episode (``begin_episode``, ``controller_episode``, ``outcome``),
            its reporting half records it (``records``).
        env: the MPC env from ``problem.make_env``.
        policy: the warm-start policy.
        seed: seeds torch, the plant's noise and the problem's solver streams.
        start: the problem's start index (a spawn; 0 for a lap).
        max_steps: hard stop; an episode cut there is ``truncated``.
        progress_bar: a tqdm bar of the env's ``"progress"`` entry when it has one.
        desc: the bar's label.
        meta: copied into ``Episode.meta``.
        lean: drive an MPC env through :func:`lean_rollout` (the same records; ``False``:
            TorchRL's ``env.rollout``).
    """
    from tqdm.auto import tqdm

    torch.manual_seed(seed)
    problem.begin_episode(env, seed, start)
    settle_heap()
    # per cent of the episode driven (no rate: "%/s" says nothing), or steps without a lap
    bar = tqdm(total=100, desc=desc, unit="%", leave=False, disable=not progress_bar,
               mininterval=0.5, bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}]")
    shown = [0]

    def on_step(td: TensorDictBase) -> None:
        # the rollout calls back with the next step's root (after step_mdp): the env's
        # "progress" (lap fraction) is there; an env without one advances the bar by steps
        prog = td.get("progress", None)
        if prog is None:
            prog = td.get(("next", "progress"), None)
        if prog is None:
            if bar.unit != "step":
                bar.unit, bar.total = "step", max_steps
            bar.update(1)
            return
        pct = int(min(max(float(prog.reshape(-1)[0]), 0.0), 1.0) * 100)
        if pct > shown[0]:
            bar.update(pct - shown[0])
            shown[0] = pct

    ws = getattr(policy, "controller_warm_start", None) if lean else None
    if ws is not None and _lean_parts(env) is not None:
        # the deployed controller drives the episode (the same records, its cost per step)
        def progress(frac: float) -> None:
            pct = int(min(max(frac, 0.0), 1.0) * 100)
            if pct > shown[0]:
                bar.update(pct - shown[0])
                shown[0] = pct

        ep = problem.controller_episode(env, ws(), max_steps,
                                        progress if progress_bar else None, meta)
        if ep is not None:
            bar.refresh()  # show where the episode ended before the bar is cleared
            bar.close()
            return ep
    rollout = rollout_episode(env, policy, max_steps, on_step if progress_bar else None,
                              lean=lean)
    bar.refresh()  # show where the episode ended before the bar is cleared
    bar.close()
    last = rollout[-1].get("next")
    success, failure, _timed_out = problem.outcome(last)
    cut = not bool(last.get("done"))  # stopped by max_steps, not by the env
    return Episode(problem.records(rollout), success=success, failure=failure, truncated=cut,
                   meta=dict(meta or {}))
