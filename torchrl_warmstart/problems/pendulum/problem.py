"""Pendulum swing-up solved by MPPI: a problem in a few callables (``StateSpaceProblem``).

``theta'' = -g/l sin(theta) - b theta' + u / (m l^2)`` (``theta = 0`` hanging down, ``pi``
upright), one semi-implicit Euler step of ``dt`` per control; the running cost
``angle e^2 + velocity theta'^2 + torque u^2`` (``e = ops.angle_error(theta, pi)``, the
angle error to the upright; weights in ``solver.weights``); an episode starts hanging at
rest and succeeds once held upright (``|e| < upright_tol``) for ``hold_steps`` steps.
Scenes are mass / length / damping presets; every parameter's value is in
``conf/env/pendulum.yaml``.
"""
from __future__ import annotations

import math

from torchrl_warmstart.problems.state_space import StateSpaceProblem, ops

__all__ = ["PendulumProblem"]


class PendulumProblem(StateSpaceProblem):
    """Torque-limited pendulum swing-up.

    Examples:
        >>> from torchrl_warmstart.infra.config_files import load_group
        >>> p = PendulumProblem(load_group("env", "pendulum"), load_group("solver", "pendulum_mppi"))
        >>> p.scene_names("train"), p.make_env(p.load_scenes(["default"])).action_spec.shape
        (['default', 'heavy'], torch.Size([25, 1]))
    """

    name = "pendulum"
    default_solver_group = "pendulum_mppi"
    scene_word = "pendulum"
    quality_unit = "rad of mean plan angle error to the upright"
    state_names, control_names = ("theta", "theta_dot"), ("torque",)
    params = ("mass", "length", "damping", "gravity", "dt", "upright_tol", "random_speed")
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
        e = ops.angle_error(x[..., 0], math.pi)
        return e * e, x[..., 1] ** 2, u[..., 0] ** 2

    @staticmethod
    def quality(x, u, p):
        return ops.abs(ops.angle_error(x[..., 0], math.pi))

    def initial_state(self, rng, p, random):
        if not random:
            return [0.0, 0.0]
        return [rng.uniform(-math.pi, math.pi), rng.uniform(-p.random_speed, p.random_speed)]

    def succeeded(self, x, p):
        return abs(float(ops.angle_error(x[0], math.pi))) < p.upright_tol

    def observe(self, x, u_last, p):
        return [math.cos(x[0]), math.sin(x[0]), x[1], u_last[0]]

    def signals(self, x, p):
        return (float(ops.angle_error(x[0], math.pi)),)
