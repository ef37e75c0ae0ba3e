from __future__ import annotations

import numpy as np
import pytest

from torchrl_warmstart.problems.path_tracking.cost import (PathTrackingCost,
                                                           path_tracking_cost_reference)


@pytest.mark.parametrize("seed", range(5))
def test_numba_kernel_matches_numpy_reference(zandvoort, seed):
    rng = np.random.default_rng(seed)
    cost = PathTrackingCost(zandvoort)
    s = rng.uniform(0, zandvoort.length)
    pose = zandvoort.pose_at(s)
    state = np.r_[pose[:2] + rng.normal(0, 0.2, 2), pose[2] + rng.normal(0, 0.1), rng.uniform(2, 10)]
    last = np.r_[rng.uniform(-0.3, 0.3), rng.uniform(-2, 2)]
    controls = np.c_[rng.uniform(-0.3, 0.3, 25), rng.uniform(-5, 5, 25)]
    q = cost.query(state, last)
    got = cost.evaluate(q, controls)
    ref = path_tracking_cost_reference(controls, state, last, zandvoort)
    assert got == pytest.approx(ref, rel=1e-9, abs=1e-12)


def test_controls_are_clipped_inside_the_cost(gen_track):
    cost = PathTrackingCost(gen_track)
    q = cost.query(np.r_[gen_track.pose_at(5.0), 5.0], np.zeros(2))
    inside = np.tile([1.2, 5.0], (25, 1))
    beyond = np.tile([3.0, 40.0], (25, 1))
    assert cost.evaluate(q, inside) == cost.evaluate(q, beyond)
