"""Pendulum swing-up solved by MPPI: a problem in a few callables (``StateSpaceProblem``).

``theta'' = -g/l sin(theta) - b theta' + u / (m l^2)`` (``theta = 0`` hanging down, ``pi``
upright), one semi-implicit Euler step of ``dt`` per control; the running cost
``angle e^2 + velocity theta'^2 + torque u^2`` (``e``: the angle error to the upright,
weights in ``solver.weights``); an episode starts hanging at rest and succeeds once held
upright (``|e| < upright_tol``) for ``hold_steps`` steps. Scenes are mass / length /
damping presets (``conf/env/pendulum.yaml``).
"""
from __future__ import annotations

import math

from torchrl_warmstart.problems.state_space import StateSpaceProblem, ops

__all__ = ["PendulumProblem", "upright_error"]


@ops.helper
def upright_error(theta):
    """Signed angle error to the upright, in ``[-pi, pi)``.

    Examples:
        >>> round(float(upright_error(math.pi + 0.2)), 6), round(float(upright_error(0.0)), 6)
        (0.2, -3.141593)
    """
    return ops.remainder(theta, 2.0 * math.pi) - math.pi


class PendulumProblem(StateSpaceProblem):
    """Torque-limited pendulum swing-up.

    Examples:
        >>> from torchrl_warmstart.config import load_group
        >>> p = PendulumProblem(load_group("env", "pendulum"), load_group("solver", "pendulum_mppi"))
        >>> p.scene_names("train"), p.make_env(p.load_scenes(["default"])).action_spec.shape
        (['default', 'heavy'], torch.Size([25, 1]))
    """

    name = "pendulum"
    default_solver_group = "pendulum_mppi"
    scene_word = "pendulum"
    quality_unit = "rad of mean plan angle error to the upright"
    state_names, control_names = ("theta", "theta_dot"), ("torque",)
    params = {"mass": 1.0, "length": 1.0, "damping": 0.1, "gravity": 9.81, "dt": 0.05,
              "upright_tol": 0.1, "random_speed": 2.0}
    cost_terms = ("angle", "velocity", "torque")
    noise_on, signal_names = ("theta_dot",), ("angle_error",)
    goal_name, success_name = "upright", "swung_up"
    report = {"title": "MPPI pendulum swing-up", "cap_word": "samples", "effort": "steps",
              "quality_label": "mean |angle error| (rad)"}

    @staticmethod
    def step(x, u, p):
        theta, omega = x[..., 0], x[..., 1]
        omega = omega + p.dt * (u[..., 0] * (1.0 / (p.mass * p.length ** 2))
                                - p.gravity / p.length * ops.sin(theta) - p.damping * omega)
        return ops.stack((theta + p.dt * omega, omega))

    @staticmethod
    def running_cost(x, u, p):
        e = upright_error(x[..., 0])
        return e * e, x[..., 1] ** 2, u[..., 0] ** 2

    @staticmethod
    def quality(x, u, p):
        return ops.abs(upright_error(x[..., 0]))

    def initial_state(self, rng, p, random):
        if not random:
            return [0.0, 0.0]
        return [rng.uniform(-math.pi, math.pi), rng.uniform(-p.random_speed, p.random_speed)]

    def succeeded(self, x, p):
        return abs(float(upright_error(x[0]))) < p.upright_tol

    def observe(self, x, u_last, p):
        return [math.cos(x[0]), math.sin(x[0]), x[1], u_last[0]]

    def signals(self, x, p):
        return (float(upright_error(x[0])),)
