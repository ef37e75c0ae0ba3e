"""A deployable warm-started MPC controller: numpy state in, control out, no TorchRL.

:class:`WarmStartedMPC` holds a warm start (a learned policy as a numpy or ONNX
function, the previous solution shifted, or zeros) and a solver
(:class:`~torchrl_warmstart.mpc.solver.Solver`). At each control step it assembles the
observation, runs the warm start, solves from its guess and returns the first control.
The problem supplies what is domain-specific through a small :class:`ControllerIO`
(observation assembly and the solver's query from a state); the controller knows
nothing of tracks or maps.

The TorchRL env's :class:`~torchrl_warmstart.envs.mpc_transform.MPCTransform` solves
through the same object (:meth:`WarmStartedMPC.solve`), and
``benchmarks/bench_controller.py`` times it, so what is measured is what a user deploys.
"""
from __future__ import annotations

import time
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from torchrl_warmstart.mpc.solver import SolveResult, Solver
from torchrl_warmstart.mpc.warmstart import CLASSICAL, PREVIOUS, ZEROS, reads_previous, shift_plan

__all__ = ["ControllerIO", "WarmStartedMPC", "GUESS_SOURCES", "shift_plan"]

#: the built-in warm starts (besides a policy function): the registry's classical starts
#: (:data:`~torchrl_warmstart.mpc.warmstart.CLASSICAL`; ``shift_plan`` is re-exported too)
GUESS_SOURCES = CLASSICAL


@runtime_checkable
class ControllerIO(Protocol):
    """What a problem gives the controller: its observation and its solver query.

    ``reset(scene)`` starts an episode on a scene (a track, a map); ``observe(state,
    last_control)`` is the policy's float32 observation; ``query(state, last_control)`` is
    the solver's problem instance at that state. Both are called once per step, observe
    first, with the same arguments (an implementation may share work between them).
    """

    def reset(self, scene: Any) -> None:
        ...

    def observe(self, state: np.ndarray, last_control: np.ndarray) -> np.ndarray:
        ...

    def query(self, state: np.ndarray, last_control: np.ndarray) -> Any:
        ...


class WarmStartedMPC:
    """A warm-started MPC controller: ``control = controller(state)``.

    Args:
        solver: the MPC solver (COBYLA, MPPI, a portfolio, ...).
        warm_start: ``"zeros"``, ``"previous"`` (the previous solution shifted by one step,
            last step repeated; zeros at the start of an episode) or a policy function
            ``obs[obs_dim] -> guess[H, m]`` (e.g.
            :meth:`NumpyWarmStart.forward_numpy
            <torchrl_warmstart.learning.fast_policy.NumpyWarmStart.forward_numpy>` or an
            :class:`~torchrl_warmstart.learning.fast_policy.OnnxWarmStart`).
        io: the problem's :class:`ControllerIO` (needed by :meth:`__call__`; :meth:`solve`
            and :meth:`step` take a ready query).
        previous_dtype: the dtype the previous solution is kept in for ``"previous"``
            (float32: what the TorchRL env stores and shifts, so that both give the same
            guesses).

    Attributes:
        last_result: the last :class:`~torchrl_warmstart.mpc.solver.SolveResult`.
        last_guess: the last initial guess ``(H, m)``.
        policy_time: wall time (s) of the last warm start (observation assembly excluded).
        last_control: the control returned last (``zeros`` after :meth:`reset`).

    Examples:
        >>> from torchrl_warmstart.mpc import CobylaSolver
        >>> from torchrl_warmstart.problems.path_tracking.cost import PathTrackingObjective
        >>> from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> track = generate_track(0)
        >>> ctrl = WarmStartedMPC(CobylaSolver(PathTrackingObjective(), max_evals=50, blocking=5),
        ...                       "previous")
        >>> q = PathTrackingQuery(track, np.r_[track.pose_at(0.0), 8.0], np.zeros(2), 0)
        >>> u = ctrl.step(q)
        >>> u.shape, ctrl.last_result.n_evals <= 50
        ((2,), True)
    """

    def __init__(self, solver: Solver, warm_start: str | Callable[[np.ndarray], np.ndarray] = PREVIOUS,
                 io: ControllerIO | None = None, previous_dtype=np.float32) -> None:
        if isinstance(warm_start, str) and warm_start not in CLASSICAL:
            raise ValueError(f"warm_start={warm_start!r}; use one of {CLASSICAL} or a policy "
                             "function obs -> guess[H, m]")
        if not isinstance(warm_start, str) and not callable(warm_start):
            raise TypeError(f"warm_start must be {CLASSICAL} or callable, got "
                            f"{type(warm_start).__name__}")
        self.solver = solver
        self.warm_start = warm_start
        self.io = io
        self.horizon = int(solver.horizon)
        self.control_dim = int(np.asarray(solver.u_scale).reshape(-1).shape[0])
        self._prev = np.zeros((self.horizon, self.control_dim), dtype=previous_dtype)
        self._shifted = np.zeros_like(self._prev)
        self._zeros = np.zeros((self.horizon, self.control_dim))
        #: the warm start reads the previous solution too (a residual policy)
        self.needs_previous = not isinstance(warm_start, str) and reads_previous(warm_start)
        self._mode = warm_start if isinstance(warm_start, str) else "policy"
        self.last_result: SolveResult | None = None
        self.last_guess: np.ndarray | None = None
        self.policy_time = 0.0
        self.last_control = np.zeros(self.control_dim)
        self._state_dim = getattr(io, "state_dim", None)

    @property
    def needs_observation(self) -> bool:
        """Whether the warm start reads the observation (a policy)."""
        return self._mode == "policy"

    def reset(self, scene: Any = None) -> None:
        """Starts an episode (on ``scene``, passed to the io): forgets the previous solution."""
        self._prev[:] = 0.0
        self.last_control = np.zeros(self.control_dim)
        self.last_result = None
        reset = getattr(self.solver, "reset", None)  # Solver protocol: optional episode reset
        if reset is not None:
            reset()
        if self.io is not None and scene is not None:
            self.io.reset(scene)

    def guess(self, obs: np.ndarray | None = None) -> np.ndarray:
        """The warm start's initial guess ``(H, m)`` (timed into :attr:`policy_time`)."""
        t0 = time.perf_counter()
        mode = self._mode
        if mode == PREVIOUS:
            g = shift_plan(self._prev, self._shifted)
        elif mode == ZEROS:
            g = self._zeros
        else:
            if obs is None:
                raise ValueError("a policy warm start needs the observation")
            g = self.warm_start(obs, self._prev) if self.needs_previous else self.warm_start(obs)
        self.policy_time = time.perf_counter() - t0
        return g

    def solve(self, query: Any, guess: np.ndarray) -> SolveResult:
        """Solves ``query`` from ``guess`` and remembers the solution (for ``"previous"``)."""
        result = self.solver.solve(query, guess)
        self._prev[:] = result.solution
        self.last_result = result
        self.last_guess = guess
        return result

    def step(self, query: Any, obs: np.ndarray | None = None) -> np.ndarray:
        """One control step on a ready query: warm start, solve, first control."""
        result = self.solve(query, self.guess(obs))
        self.last_control = result.solution[0]
        return self.last_control

    def _checked_state(self, state: Any) -> np.ndarray:
        """``state`` as a float64 ``(n,)`` array, or a clear error."""
        if isinstance(state, (str, bytes)):
            raise TypeError(f"WarmStartedMPC(state): got the string {state!r}; pass the state "
                            "as numbers (a float array)")
        try:
            arr = np.asarray(state, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise TypeError(f"WarmStartedMPC(state): {type(state).__name__} is not a numeric "
                            f"state ({err}); pass a float array") from err
        n = self._state_dim
        if arr.ndim != 1 or (n is not None and arr.shape[0] != n):
            raise ValueError(f"WarmStartedMPC(state): shape {arr.shape}, expected "
                             f"({n if n is not None else 'n'},) (one state, e.g. x, y, yaw, v)")
        if not np.isfinite(arr).all():
            raise ValueError(f"WarmStartedMPC(state): non-finite entries in {arr.tolist()}; the "
                             "state estimate diverged (check the sensors / estimator)")
        return arr

    def __call__(self, state: np.ndarray, last_control: np.ndarray | None = None) -> np.ndarray:
        """The control for ``state`` (the problem's io assembles observation and query).

        ``last_control`` defaults to the control this controller returned last.

        Raises:
            ValueError: no io, a state of the wrong shape or with NaN/inf entries, a residual
                warm start before any solve, or what the io refuses (a state far from the
                scene, a step before ``reset(scene)``).
            TypeError: a state that is not numbers.
        """
        io = self.io
        if io is None:
            raise ValueError("WarmStartedMPC(...) needs io= (the problem's ControllerIO) to be "
                             "called on a state; use step(query) with a ready query")
        if type(state) is not np.ndarray or state.dtype != np.float64 or state.ndim != 1 \
                or (self._state_dim is not None and state.shape[0] != self._state_dim):
            state = self._checked_state(state)
        u_prev = self.last_control if last_control is None else last_control
        obs = io.observe(state, u_prev) if self._mode == "policy" else None
        result = self.solve(io.query(state, u_prev), self.guess(obs))
        self.last_control = result.solution[0]
        return self.last_control
