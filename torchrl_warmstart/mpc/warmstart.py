"""Warm starts: the one registry of their names, the one shift, the classical starts.

Every warm start has a name here, and every module that names one imports it from here:
the evaluation's methods and baselines (:data:`WARMSTARTS`), the deployable controller's
built-in starts (:data:`CLASSICAL`), a portfolio's candidates
(:data:`PORTFOLIO_CANDIDATES`), the per-start solver settings a config may key by start
(``solver.stop.rhobeg_by_start``, passed to the stop rules by the builder), and what each
start reads (:class:`WarmStartKind`: the previous solution, the observation, a trained
policy). :func:`reads_previous` answers "is this a residual policy?" for every face of a
policy (its module, its numpy twin, the controller's function).

"The previous solution shifted by one step, last step repeated" has one implementation
with two faces that give the same values, bit for bit (``tests/mpc/test_warmstart.py``):
:func:`shift_plan` (numpy, the deployable controller, the portfolio, the numpy policy
twin) and :func:`shift_solution` (torch, the MPPI fallback, the residual policy); its
TensorDict face is :class:`PreviousSolutionWarmStart`.

Every warm start, the learned one included, is a TensorDict module that writes an
initial guess ``(..., H, m)`` under ``"action"``, which the
:class:`~torchrl_warmstart.envs.mpc_transform.MPCTransform` consumes.

Examples:
    >>> WARMSTARTS, CLASSICAL, PORTFOLIO_CANDIDATES
    (('zeros', 'previous', 'learned'), ('zeros', 'previous'), ('guess', 'previous', 'zeros'))
    >>> WARM_STARTS["residual"].reads_previous, WARM_STARTS["learned"].needs_policy
    (True, True)
"""
from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Collection, Mapping

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey

from torchrl_warmstart.infra.errors import ConfigError

__all__ = ["WarmStartKind", "WARM_STARTS", "WARMSTARTS", "CLASSICAL", "PORTFOLIO_CANDIDATES",
           "ZEROS", "PREVIOUS", "LEARNED", "RESIDUAL", "GUESS", "check_warm_start",
           "reads_previous", "warm_start_name", "shift_plan", "shift_solution",
           "ZerosWarmStart", "PreviousSolutionWarmStart"]

ZEROS, PREVIOUS, LEARNED, RESIDUAL, GUESS = "zeros", "previous", "learned", "residual", "guess"


@dataclass(frozen=True)
class WarmStartKind:
    """One warm-start name and what the start reads.

    Attributes:
        name: the name (configs, rows, file names).
        summary: what the start is, in a few words (errors and docs).
        reads_previous: it reads the previous solution (shifted by one step).
        reads_observation: it reads the policy's observation.
        needs_policy: it is a trained policy (a checkpoint).
        method: an evaluation method (``methods=[...]``, ``eval.baselines``).
        classical: built in, no policy: the deployable controller computes it itself.
        candidate: a portfolio candidate (``solver.portfolio=[...]``).
    """

    name: str
    summary: str
    reads_previous: bool = False
    reads_observation: bool = False
    needs_policy: bool = False
    method: bool = False
    classical: bool = False
    candidate: bool = False


#: every warm-start name, in its registry order
WARM_STARTS: Mapping[str, WarmStartKind] = MappingProxyType({k.name: k for k in (
    WarmStartKind(ZEROS, "all zeros", method=True, classical=True, candidate=True),
    WarmStartKind(PREVIOUS, "the previous solution shifted by one step, last step repeated "
                  "(zeros at the start of an episode)", reads_previous=True, method=True,
                  classical=True, candidate=True),
    WarmStartKind(LEARNED, "a trained policy of the observation", reads_observation=True,
                  needs_policy=True, method=True),
    WarmStartKind(RESIDUAL, "a trained policy that corrects the shifted previous solution "
                  "(policy.residual=true; evaluated as the method 'learned')",
                  reads_previous=True, reads_observation=True, needs_policy=True),
    WarmStartKind(GUESS, "the warm start's own guess (a portfolio candidate)", candidate=True),
)})

#: the evaluation's methods (``methods=[...]``; the baselines: those without a policy)
WARMSTARTS: tuple[str, ...] = tuple(n for n, k in WARM_STARTS.items() if k.method)
#: the starts the deployable controller computes itself (besides a policy function)
CLASSICAL: tuple[str, ...] = tuple(n for n, k in WARM_STARTS.items() if k.classical)
#: a portfolio's candidates in their default order (the first wins ties: the guess)
PORTFOLIO_CANDIDATES: tuple[str, ...] = (GUESS, PREVIOUS, ZEROS)
assert {n for n, k in WARM_STARTS.items() if k.candidate} == set(PORTFOLIO_CANDIDATES)


def check_warm_start(name: Any, allowed: Collection[str] = WARMSTARTS,
                     key: str = "methods") -> str:
    """``name`` when it is one of ``allowed``, else a :class:`ConfigError` (a ``ValueError``)
    naming ``key`` and the allowed names.

    Examples:
        >>> check_warm_start("previous")
        'previous'
        >>> check_warm_start("ours")
        Traceback (most recent call last):
        ...
        torchrl_warmstart.infra.errors.ConfigError: unknown warm start 'ours' in methods; choose from ('zeros', 'previous', 'learned')
    """
    if isinstance(name, str) and name in allowed:
        return name
    raise ConfigError(f"unknown warm start {name!r} in {key}; choose from {tuple(allowed)}")


def reads_previous(warm_start: Any) -> bool:
    """Whether a warm start reads the previous solution: a name whose start does
    (``previous``), or a residual policy in any of its faces (the policy module, its
    TensorDict wrapper, its numpy twin, the controller's function ``guess(obs, previous)``).

    Examples:
        >>> reads_previous("previous"), reads_previous("zeros"), reads_previous(len)
        (True, False, False)
    """
    if isinstance(warm_start, str):
        kind = WARM_STARTS.get(warm_start)
        return bool(kind is not None and kind.reads_previous)
    for face in (warm_start, getattr(warm_start, "module", None)):
        if face is not None and (getattr(face, "needs_previous", False) is True
                                 or getattr(face, "residual", False) is True):
            return True
    return False


def warm_start_name(warm_start: Any) -> str:
    """The registry name of a warm start: a name as it is; a policy ``learned``, or
    ``residual`` when it reads the previous solution.

    Examples:
        >>> warm_start_name("zeros"), warm_start_name(len)
        ('zeros', 'learned')
    """
    if isinstance(warm_start, str):
        return check_warm_start(warm_start, WARM_STARTS, "warm_start")
    return RESIDUAL if reads_previous(warm_start) else LEARNED


# ----------------------------------------------------------------------------- the shift
def shift_plan(plan: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Drops the first step of ``plan[..., H, m]`` and repeats the last one (numpy face).

    The values are :func:`shift_solution`'s, bit for bit (a copy, no arithmetic).

    Args:
        plan: ``(..., H, m)``.
        out: where to write (same shape and dtype; not ``plan`` itself), else a new array.

    Examples:
        >>> shift_plan(np.arange(6.).reshape(3, 2)).tolist()
        [[2.0, 3.0], [4.0, 5.0], [4.0, 5.0]]
    """
    out = np.empty_like(plan) if out is None else out
    out[..., :-1, :] = plan[..., 1:, :]
    out[..., -1, :] = plan[..., -1, :]
    return out


def shift_solution(solution: torch.Tensor) -> torch.Tensor:
    """Drops the first step of ``solution[..., H, m]`` and repeats the last one (torch face;
    differentiable; the values are :func:`shift_plan`'s).

    Examples:
        >>> shift_solution(torch.arange(6.).view(3, 2)).tolist()
        [[2.0, 3.0], [4.0, 5.0], [4.0, 5.0]]
    """
    return torch.cat([solution[..., 1:, :], solution[..., -1:, :]], dim=-2)


# ----------------------------------------------------------------------------- TorchRL faces
class ZerosWarmStart(TensorDictModuleBase):
    """Initial guess of all zeros (the paper's "all zeros" baseline).

    Args:
        horizon: ``H``.
        control_dim: controls per step ``m``.
        out_key: where the guess is written.

    Examples:
        >>> from tensordict import TensorDict
        >>> ZerosWarmStart(25)(TensorDict({}, []))["action"].shape
        torch.Size([25, 2])
    """

    def __init__(self, horizon: int = 25, control_dim: int = 2, out_key: NestedKey = "action"):
        super().__init__()
        self.horizon = horizon
        self.control_dim = control_dim
        self.in_keys = []
        self.out_keys = [out_key]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        guess = torch.zeros(*tensordict.batch_size, self.horizon, self.control_dim,
                            device=tensordict.device)
        tensordict.set(self.out_keys[0], guess)
        return tensordict

    @staticmethod
    def controller_warm_start() -> str:
        """This warm start as a :class:`~torchrl_warmstart.mpc.controller.WarmStartedMPC` one."""
        return ZEROS


class PreviousSolutionWarmStart(TensorDictModuleBase):
    """Initial guess = the previous MPC solution shifted by one step, last step repeated
    (the TensorDict face of :func:`shift_solution`).

    On the first step of an episode the stored solution is all zeros, so this reduces
    to :class:`ZerosWarmStart` there.

    Args:
        in_key: the previous solution written by the MPC transform.
        out_key: where the guess is written.

    Examples:
        >>> from tensordict import TensorDict
        >>> td = TensorDict({("mpc", "solution"): torch.ones(25, 2)}, [])
        >>> PreviousSolutionWarmStart()(td)["action"].sum().item()
        50.0
    """

    def __init__(self, in_key: NestedKey = ("mpc", "solution"), out_key: NestedKey = "action"):
        super().__init__()
        self.in_keys = [in_key]
        self.out_keys = [out_key]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        tensordict.set(self.out_keys[0], shift_solution(tensordict.get(self.in_keys[0])))
        return tensordict

    @staticmethod
    def controller_warm_start() -> str:
        """This warm start as a :class:`~torchrl_warmstart.mpc.controller.WarmStartedMPC` one."""
        return PREVIOUS
