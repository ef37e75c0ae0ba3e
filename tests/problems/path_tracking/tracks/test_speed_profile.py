from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import circle_track
from torchrl_warmstart.problems.path_tracking.tracks import (SpeedProfile, generate_hairpin_track,
                                                             speed_profile)


def test_circle_gets_the_corner_speed():
    t = circle_track(10.0, n=400)
    v = speed_profile(t, v_max=20.0, a_lat_max=4.0, a_brake=3.0)
    assert np.allclose(v, np.sqrt(4.0 * 10.0), rtol=1e-3)
    assert np.allclose(speed_profile(t, v_max=5.0, a_lat_max=4.0, a_brake=3.0), 5.0)


def test_reference_brakes_ahead_of_a_hairpin_within_the_limits():
    t = generate_hairpin_track(0, hairpin_radius=1.2)
    a_lat, a_brake = 5.0, 4.0
    v = speed_profile(t, 10.0, a_lat, a_brake, half_window=1)
    radius = t.curvature_radius(1)
    assert np.all(v <= np.sqrt(a_lat * radius) + 1e-9) and v.max() == pytest.approx(10.0)
    # never asks for more than a_brake of deceleration (nor accel limit when given)
    nxt = np.roll(v, -1)
    assert np.all(v**2 - nxt**2 <= 2 * a_brake * t.seg_len + 1e-9)
    va = speed_profile(t, 10.0, a_lat, a_brake, a_accel=2.0, half_window=1)
    assert np.all(np.roll(va, -1) ** 2 - va**2 <= 2 * 2.0 * t.seg_len + 1e-9)
    # the slowdown starts before the corner: metres ahead of the apex it is already slower
    apex = int(np.argmin(radius))
    ahead = (apex - int(3.0 / t.mean_spacing)) % t.num_points
    assert radius[ahead] > 5.0 and v[ahead] < 10.0
    assert v[apex] == pytest.approx(np.sqrt(a_lat * radius[apex]), rel=1e-6)


def test_speed_profile_config_object_and_errors():
    t = generate_hairpin_track(1)
    assert np.array_equal(SpeedProfile(5.0, 4.0)(t, 10.0), speed_profile(t, 10.0, 5.0, 4.0))
    with pytest.raises(ValueError, match="positive"):
        speed_profile(t, 10.0, 0.0, 4.0)
