from __future__ import annotations

import numpy as np
import pytest
import torch

from torchrl_warmstart.mpc.mppi import MPPIModel
from torchrl_warmstart.mpc.solver import SolverDivergedError
from torchrl_warmstart.problems.navigation.cost import (NavCostWeights, navigation_cost,
                                                        navigation_cost_terms)
from torchrl_warmstart.problems.navigation.maps import get_map
from torchrl_warmstart.problems.navigation.model import (COST_TERMS, NavigationContext,
                                                         NavigationMPPIModel, fast_bicycle_rollout)
from torchrl_warmstart.problems.navigation.query import NavigationQuery

pytestmark = pytest.mark.usefixtures("one_torch_thread")
CPU = torch.device("cpu")


@pytest.fixture(scope="module")
def query() -> NavigationQuery:
    m = get_map("curved_2")
    return NavigationQuery.from_map(m, m.spawn_states(v0=8.0)[0])


def test_assess_is_cost_quality_and_terms_in_one_pass(query):
    w = NavCostWeights(obstacle=2.0, border=3.0)
    model = NavigationMPPIModel(weights=w, v_ref=6.0)
    assert isinstance(model, MPPIModel)
    ctx = model.prepare(query, 25, CPU, torch.float32)
    assert isinstance(ctx, NavigationContext)
    g = torch.Generator().manual_seed(0)
    u = torch.stack([torch.rand(50, 25, generator=g) - 0.5,
                     torch.rand(50, 25, generator=g) * 6 - 3], -1)
    states = model.rollout(ctx, u)
    assert torch.equal(states, fast_bicycle_rollout(ctx.state, u, model.params))
    cost, quality, terms = model.assess(ctx, states, u)
    assert tuple(terms) == COST_TERMS
    assert torch.allclose(cost, model.cost(ctx, states, u), rtol=1e-5)
    assert torch.allclose(cost, navigation_cost(states, u, ctx.local, w, 6.0), rtol=1e-5)
    raw = navigation_cost_terms(states, u, ctx.local, w, 6.0)
    assert torch.allclose(quality, raw["obstacle"].sum(-1) + raw["border"].sum(-1))
    assert torch.allclose(terms["border"], 3.0 * raw["border"].sum(-1))
    assert torch.equal(model.quality(ctx, states, u), quality)


def test_prepare_moves_the_map_once_per_device_and_dtype(query):
    model = NavigationMPPIModel()
    a = model.prepare(query, 25, CPU, torch.float32)
    moved = model._map_cache[3]
    assert a.local["centerline"].dtype == torch.float32
    model.prepare(query, 25, CPU, torch.float32)
    assert model._map_cache[3] is moved  # the same map: no second copy
    c = model.prepare(query, 25, CPU, torch.float64)
    assert c.state.dtype == c.local["centerline"].dtype == torch.float64
    assert model.describe(c) == {"num_obstacles_local": int(c.local["obstacles"].shape[0])}
    bad = NavigationQuery(query.map_tensors, np.array([0.0, np.inf, 0.0, 1.0]), np.zeros(2))
    with pytest.raises(SolverDivergedError, match="non-finite"):
        model.prepare(bad, 25, CPU, torch.float32)
