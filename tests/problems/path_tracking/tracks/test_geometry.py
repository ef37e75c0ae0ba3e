from __future__ import annotations

import numpy as np
import pytest

from torchrl_warmstart.problems.path_tracking.cost import PathTrackingCost
from torchrl_warmstart.problems.path_tracking.tracks import Track
from torchrl_warmstart.problems.vehicle.dynamics import BicycleParams, bicycle_rollout_np
from tests.conftest import circle_track


def test_xte_sign_and_magnitude_on_circle(circle):
    # counter-clockwise circle: the left of the driving direction is the inside
    inside = circle.frame(np.array([9.5, 0.0, np.pi / 2]))
    outside = circle.frame(np.array([10.7, 0.0, np.pi / 2]))
    assert inside.xte > 0 and outside.xte < 0
    # a polygon with 400 vertices is within 1e-3 m of the true circle
    assert inside.xte == pytest.approx(0.5, abs=2e-3)
    assert outside.xte == pytest.approx(-0.7, abs=2e-3)


def test_heading_error_wraps(circle):
    f = circle.frame(np.array([10.0, 0.0, np.pi / 2 + 0.3]))
    assert f.heading_error == pytest.approx(0.3, abs=0.01)
    g = circle.frame(np.array([10.0, 0.0, np.pi / 2 + 0.3 + 4 * np.pi]))
    assert g.heading_error == pytest.approx(0.3, abs=0.01)


def test_projection_not_vertex_distance():
    # on a straight segment between two far-apart vertices, xte must be 0, not the vertex gap
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    sq = Track("square", xy, np.ones(4), np.ones(4))
    f = sq.frame(np.array([5.0, 0.0, 0.0]))
    assert f.xte == pytest.approx(0.0, abs=1e-12)
    assert f.s == pytest.approx(5.0)
    assert sq.frame(np.array([5.0, 0.3, 0.0])).xte == pytest.approx(0.3)
    assert sq.frame(np.array([5.0, -0.3, 0.0])).xte == pytest.approx(-0.3)


def test_centerline_plan_has_tiny_accumulated_xte(zandvoort):
    # The paper's early stop (sum |xte| < 0.1 m over 25 steps) must be reachable on a
    # straight: a vertex-distance xte would sum to ~3 m here.
    s = 10.0  # Zandvoort starts on its main straight
    pose = zandvoort.pose_at(s)
    cost = PathTrackingCost(zandvoort)
    q = cost.query(np.r_[pose, 10.0], np.zeros(2))
    _, acc = cost.evaluate(q, np.zeros((25, 2)))
    assert acc < 0.1


def test_progress_wraps_at_finish(circle):
    L = circle.length
    assert circle.progress_delta(L - 0.1, 0.1) == pytest.approx(0.2)
    assert circle.progress_delta(0.1, L - 0.1) == pytest.approx(-0.2)


def test_off_track_uses_widths():
    t = circle_track(width=1.1)
    assert not t.frame(np.array([10.0 + 1.0, 0.0, np.pi / 2])).off_track
    assert t.frame(np.array([10.0 + 1.2, 0.0, np.pi / 2])).off_track
    assert t.frame(np.array([10.0 - 1.2, 0.0, np.pi / 2])).off_track


def test_local_window_search_matches_global(zandvoort):
    rng = np.random.default_rng(0)
    for s in rng.uniform(0, zandvoort.length, 50):
        p = zandvoort.pose_at(s) + np.r_[rng.normal(0, 0.3, 2), 0.0]
        g = zandvoort.frame(p)
        loc = zandvoort.frame(p, hint=(g.segment + 3) % zandvoort.num_points)
        assert loc.segment == g.segment
        assert loc.xte == pytest.approx(g.xte)


def test_arc_length_and_points_at(circle):
    assert circle.length == pytest.approx(2 * np.pi * 10, rel=1e-4)
    p = circle.points_at(np.array([circle.length / 4]))[0]
    assert np.allclose(p, [0.0, 10.0], atol=1e-3)


def test_bicycle_on_circle_matches_curvature():
    # steering atan(L / R) drives a circle of radius R: the plan stays within cm of it
    R = 10.0
    t = circle_track(R, n=800)
    p = BicycleParams()
    steer = np.arctan(p.wheelbase / R)
    traj = bicycle_rollout_np(np.array([R, 0.0, np.pi / 2, 5.0]), np.tile([steer, 0.0], (200, 1)))
    xte = [t.frame(np.r_[s[:3]]).xte for s in traj]
    # forward Euler drifts outward by O(dt): ~5 cm over 20 m of arc
    assert np.max(np.abs(xte)) < 0.08
