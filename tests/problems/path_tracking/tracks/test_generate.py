from __future__ import annotations

import numpy as np
import pytest

from torchrl_warmstart.problems.path_tracking.tracks import generate_track


@pytest.mark.parametrize("seed", [0, 1, 2, 7, 11])
def test_generated_track_is_closed_simple_and_smooth_enough(seed):
    t = generate_track(seed)
    assert t.curvature_radius().min() >= 2.5
    # sharp turns: some corner below 6 m radius
    assert t.curvature_radius().min() < 6.0
    # closed loop: the closing segment is as long as the others
    assert t.seg_len[-1] < 2 * t.mean_spacing
    # simple polygon: star-shaped around the origin -> polar angle strictly monotone
    ang = np.unwrap(np.arctan2(t.xy[:, 1], t.xy[:, 0]))
    assert np.all(np.diff(ang) > 0)


def test_generator_is_seeded():
    assert np.array_equal(generate_track(3).xy, generate_track(3).xy)
    assert not np.array_equal(generate_track(3).xy[:10], generate_track(4).xy[:10])


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("radius", [1.2, 2.0])
def test_hairpin_track_has_true_hairpins_of_the_given_radius(seed, radius):
    from torchrl_warmstart.problems.path_tracking.tracks import generate_hairpin_track

    t = generate_hairpin_track(seed, hairpin_radius=radius)
    # the tightest arc is the hairpin: +-1 waypoint sees its true radius ...
    r1 = t.curvature_radius(1)
    assert abs(r1.min() - radius) < 0.05 * radius
    # ... and it turns by pi within a few metres of its apex
    i = int(np.argmin(r1))
    turn = (np.roll(t.seg_heading, -1) - t.seg_heading + np.pi) % (2 * np.pi) - np.pi
    reach = int(np.pi * radius / t.mean_spacing) + 3  # a whole hairpin arc either side
    near = (i + np.arange(-reach, reach)) % t.num_points
    assert abs(abs(turn[near].sum()) - np.pi) < 0.1
    # a closed, evenly spaced loop that turns once around
    assert np.allclose(t.seg_len, t.mean_spacing, rtol=0.02)
    assert abs(turn.sum() - 2 * np.pi) < 1e-6
    # simple: no two waypoints far apart along the loop come closer than the legs' gap
    d = np.hypot(*(t.xy[:, None, :] - t.xy[None, :, :]).T)
    along = np.abs(t.s_start[:, None] - t.s_start[None, :])
    along = np.minimum(along, t.length - along)
    assert d[along > np.pi * radius + 1.0].min() >= 2 * radius - 0.05
    assert np.array_equal(t.xy, generate_hairpin_track(seed, hairpin_radius=radius).xy)


def test_hairpin_track_rejects_bad_arguments():
    from torchrl_warmstart.problems.path_tracking.tracks import generate_hairpin_track

    with pytest.raises(ValueError, match="num_hairpins"):
        generate_hairpin_track(0, num_hairpins=0)
    with pytest.raises(ValueError, match="hairpin_radius"):
        generate_hairpin_track(0, hairpin_radius=-1.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("radius", [0.8, 0.9, 1.0])
def test_tight_hairpins_down_to_0_8_m_have_the_requested_radius(seed, radius):
    # issue 19 item 5: every hairpin of the track in [radius, 1.0] m, the tightest exactly radius
    from torchrl_warmstart.problems.path_tracking.tracks import generate_hairpin_track

    t = generate_hairpin_track(seed, hairpin_radius=radius, max_radius=1.0)
    r1 = t.curvature_radius(1)
    assert abs(r1.min() - radius) < 0.05 * radius
    # three hairpins (the loop's own corners are >= 3 m): three runs of sharp waypoints, each
    # with its radius in [radius, 1.0] m and turning by pi
    turn = (np.roll(t.seg_heading, -1) - t.seg_heading + np.pi) % (2 * np.pi) - np.pi
    is_sharp = r1 < 2.0
    starts = np.flatnonzero(is_sharp & ~np.roll(is_sharp, 1))
    ends = np.flatnonzero(is_sharp & ~np.roll(is_sharp, -1))
    assert len(starts) == 3 and len(ends) == 3
    for s0 in starts:
        e0 = ends[(ends - s0) % t.num_points == ((ends - s0) % t.num_points).min()][0]
        run = (s0 + np.arange((e0 - s0) % t.num_points + 1)) % t.num_points
        assert 0.95 * radius < r1[run].min() < 1.05
        wide = (s0 - 3 + np.arange(len(run) + 6)) % t.num_points
        assert abs(abs(turn[wide].sum()) - np.pi) < 0.15
    assert abs(turn.sum() - 2 * np.pi) < 1e-6
    assert t.name == f"hairpin_{seed}_r{radius:.1f}-1.0"


def test_tight_hairpin_radius_bounds_are_checked():
    from torchrl_warmstart.problems.path_tracking.tracks import generate_hairpin_track

    with pytest.raises(ValueError, match="max_radius"):
        generate_hairpin_track(0, hairpin_radius=1.0, max_radius=0.8)
