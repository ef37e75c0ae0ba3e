"""A path-tracking episode driven by the deployed controller, without TorchRL per step.

:func:`controller_episode` runs one lap (or segment) of a
:class:`~torchrl_warmstart.problems.path_tracking.env.PathTrackingEnv` with the object a
user deploys, :class:`~torchrl_warmstart.mpc.controller.WarmStartedMPC` on a
:class:`~torchrl_warmstart.problems.path_tracking.io.PathTrackingIO`: the plant is the
env's own numpy core (:meth:`~torchrl_warmstart.problems.vehicle.plant.BicyclePlant.advance`
and :meth:`~torchrl_warmstart.problems.path_tracking.env.PathTrackingEnv.track_step`, the
same seeded noise), the controller sees the state and the control applied last, and each
step's wall time is the controller's whole step (observation, warm start, query, solve).
Its records are those of the TorchRL rollout bit for bit (every column but the timings;
``ProblemConformance.test_lean_loop_matches_torchrl``), at the controller's cost per step.
"""
from __future__ import annotations

import time
from typing import Any, Callable

import numpy as np

from torchrl_warmstart.mpc.controller import WarmStartedMPC
from torchrl_warmstart.problems.base import Episode
from torchrl_warmstart.problems.path_tracking.io import PathTrackingIO

__all__ = ["controller_episode"]


def controller_episode(env, warm_start: Any, max_steps: int | None = None,
                       progress: Callable[[float], None] | None = None,
                       meta: dict | None = None) -> Episode:
    """One episode of ``env`` (a ``Problem.make_env`` path-tracking env, already seeded)
    driven by a :class:`WarmStartedMPC` with ``warm_start``.

    Args:
        env: the MPC env (plant + :class:`~torchrl_warmstart.envs.mpc_transform.MPCTransform`):
            its plant steps the world, its transform's solver solves.
        warm_start: ``"zeros"``, ``"previous"`` or a policy function (see
            :class:`WarmStartedMPC`).
        max_steps: hard stop (``None``: until the lap ends, the car leaves the track or the
            plant's time limit).
        progress: called with the lap fraction after every step (progress bars).
        meta: copied into ``Episode.meta``.

    Returns:
        The :class:`~torchrl_warmstart.problems.base.Episode`, with the extra column
        ``step_time`` (s): the controller's whole step.

    Examples:
        >>> from torchrl_warmstart.infra.config_files import load_group
        >>> from torchrl_warmstart.problems import make_problem
        >>> problem = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"))
        >>> env = problem.make_env(problem.load_scenes(["generated_0"]), seed=0,
        ...                        solver=problem.make_solver(budget=10))
        >>> _ = env.set_seed(0)
        >>> ep = controller_episode(env, "previous", max_steps=5)
        >>> ep.steps, bool(ep.records["n_evals"].max() <= 10), ep.truncated
        (5, True, True)
    """
    plant = env.base_env
    env.reset()  # the TorchRL reset (seeded start, the transform's and solver's resets)
    io = PathTrackingIO(plant.lookahead_points, plant.lookahead_spacing)
    ctrl = WarmStartedMPC(env.transform.solver, warm_start, io=io)
    ctrl.reset(plant.track)
    limit = np.iinfo(np.int64).max if max_steps is None else int(max_steps)
    cols: dict[str, list] = {k: [] for k in (
        "x", "y", "yaw", "v", "xte", "steer", "throttle", "n_evals", "solve_time",
        "policy_time", "step_time", "early_stop", "plan_xte", "progress")}
    lap = off = truncated = False
    clock = time.perf_counter
    n = 0
    while n < limit:
        state = plant._state
        t0 = clock()
        ctrl(state, plant._last_u)
        wall = clock() - t0
        res = ctrl.last_result
        # what the TorchRL env applies: the solution as float32, back to float64
        u = res.solution[0].astype(np.float32)
        plant.advance(u.astype(np.float64))
        lap, off, truncated = plant.track_step(observe=False)
        s32 = plant._state.astype(np.float32)
        cols["x"].append(s32[0])
        cols["y"].append(s32[1])
        cols["yaw"].append(s32[2])
        cols["v"].append(s32[3])
        cols["xte"].append(np.float32(plant._frame.xte))
        cols["steer"].append(u[0])
        cols["throttle"].append(u[1])
        cols["n_evals"].append(res.n_evals)
        cols["solve_time"].append(np.float32(res.solve_time))
        cols["policy_time"].append(ctrl.policy_time)
        cols["step_time"].append(wall)
        cols["early_stop"].append(res.early_stop)
        cols["plan_xte"].append(np.float32(res.quality))
        cols["progress"].append(np.float32(plant.progress))
        n += 1
        if progress is not None:
            progress(plant.progress)
        if lap or off or truncated:
            break
    records = {"step": np.arange(n, dtype=np.float64)}
    records.update({k: np.asarray(v, dtype=np.float64) for k, v in cols.items()})
    done = lap or off or truncated
    return Episode(records, success=lap, failure=off and not lap, truncated=not done,
                   meta=dict(meta or {}))
