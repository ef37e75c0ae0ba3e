"""A point mass tracking a moving reference: a problem of your own, in a few callables.

Found from its config (``env.name: point_mass:PointMassProblem``, this directory on
``PYTHONPATH``); the same callables run under COBYLA (``solver=point_mass``, compiled by
numba) and MPPI (``solver=point_mass_mppi``, torch). Nothing of the library is edited.

- state ``(x, y, vx, vy, t)``: a 2-D double integrator ``p'' = u`` (``|u_i| <= u_max``),
  Euler steps of ``dt``, noise on the velocity; the clock ``t`` drives the reference;
- reference (the scenes): a point on a circle (``kind`` 0) or a figure eight (1);
- cost ``w_position |p - r|^2 + w_control |u|^2`` per step; the plan quality is the mean
  position error (m); an episode fails when the mass falls ``lost_distance`` behind and
  succeeds by lasting ``max_steps``.
"""
from __future__ import annotations

import math

from torchrl_warmstart.problems.state_space import StateSpaceProblem, ops

__all__ = ["PointMassProblem", "reference"]


@ops.helper
def reference(t, p):
    """``(rx, ry)`` of the reference at time ``t`` (circle and eight blended by ``p.kind``)."""
    a = p.omega * t
    rx = (1.0 - p.kind) * p.radius * ops.cos(a) + p.kind * p.radius * ops.sin(a)
    ry = (1.0 - p.kind) * p.radius * ops.sin(a) + p.kind * 0.5 * p.radius * ops.sin(2.0 * a)
    return rx, ry


class PointMassProblem(StateSpaceProblem):
    """Tracking of a moving reference by a point mass."""

    name = "point_mass"
    solver_groups = ("point_mass", "point_mass_mppi")  # the first: what env=point_mass brings
    scene_word = "reference"
    quality_unit = "m of mean plan position error"
    state_names, control_names = ("x", "y", "vx", "vy", "t"), ("ax", "ay")
    params = ("kind", "radius", "omega", "dt", "lost_distance")  # values: conf/env/point_mass.yaml
    cost_terms, noise_on, signal_names = ("position", "control"), ("vx", "vy"), ("error",)
    success_name, failure_name, success_at_timeout = "tracked", "lost", True  # tracks "error"

    @staticmethod
    def step(x, u, p):
        vx, vy = x[..., 2] + u[..., 0] * p.dt, x[..., 3] + u[..., 1] * p.dt
        return ops.stack((x[..., 0] + vx * p.dt, x[..., 1] + vy * p.dt, vx, vy, x[..., 4] + p.dt))

    @staticmethod
    def running_cost(x, u, p):
        rx, ry = reference(x[..., 4], p)
        return (x[..., 0] - rx) ** 2 + (x[..., 1] - ry) ** 2, u[..., 0] ** 2 + u[..., 1] ** 2

    @staticmethod
    def quality(x, u, p):
        rx, ry = reference(x[..., 4], p)
        return ops.sqrt((x[..., 0] - rx) ** 2 + (x[..., 1] - ry) ** 2)

    @staticmethod
    def reference_state(t, p):
        """``(rx, ry, vx, vy)`` of the reference at time ``t`` (the plant's, in numpy)."""
        a, k, r = p.omega * t, p.kind, p.radius
        return (*reference(t, p), p.omega * r * ((k - 1.0) * math.sin(a) + k * math.cos(a)),
                p.omega * r * ((1.0 - k) * math.cos(a) + k * math.cos(2.0 * a)))

    def initial_state(self, rng, p, random):
        t = rng.uniform(0, 2 * math.pi / p.omega) if random else 0.0
        offset = rng.normal(0, 0.3, 4) if random else [0.0] * 4
        return [r + o for r, o in zip(self.reference_state(t, p), offset)] + [t]

    def failed(self, x, p):
        return self.signals(x, p)[0] > p.lost_distance

    def observe(self, x, u_last, p):
        r, (ax, ay) = self.reference_state(x[4], p), reference(x[4] + 10 * p.dt, p)
        return [*(x[i] - r[i] for i in range(4)), r[2], r[3], ax - r[0], ay - r[1]]

    def signals(self, x, p):
        rx, ry = reference(x[4], p)
        return (math.hypot(x[0] - rx, x[1] - ry),)
