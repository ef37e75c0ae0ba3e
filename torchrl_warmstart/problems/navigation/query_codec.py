"""How a navigation MPC query is stored in TensorDicts, and its plan cost.

A :class:`~torchrl_warmstart.problems.navigation.query.NavigationQuery` is the map, the measured
state and the last control; stored, the map becomes an index into a scene list (the
training maps, in order). The plan cost is the MPPI solver's own torch model (the
bicycle rollout and the cost with obstacles, borders and goal):
:class:`~torchrl_warmstart.mpc.plan_cost.MPPIPlanCost`.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
import torch
from torchrl.data import Composite, Unbounded

from torchrl_warmstart.problems.navigation.maps.navmap import NavMap
from torchrl_warmstart.problems.navigation.query import NavigationQuery

__all__ = ["query_spec", "encode_query", "decode_query"]


def query_spec() -> Composite:
    """``state`` (4, float64), ``last_control`` (2, float64), ``scene`` (1, int64)."""
    return Composite(state=Unbounded(shape=(4,), dtype=torch.float64),
                     last_control=Unbounded(shape=(2,), dtype=torch.float64),
                     scene=Unbounded(shape=(1,), dtype=torch.int64), shape=())


def _scene(query: NavigationQuery, scenes: Sequence[NavMap]) -> int:
    for i, m in enumerate(scenes):
        if m.to_tensors() is query.map_tensors:  # the map's cached tensors
            return i
    raise ValueError("the navigation query's map is not among the plan cost's maps "
                     f"{[getattr(m, 'name', '?') for m in scenes]}")


def encode_query(query: NavigationQuery, scenes: Sequence[NavMap]) -> dict[str, torch.Tensor]:
    """Unbatched tensors of ``query``; the map as its index in ``scenes``.

    Examples:
        >>> from torchrl_warmstart.problems.navigation.maps import generate_map
        >>> m = generate_map(0)
        >>> e = encode_query(NavigationQuery.from_map(m, m.spawn_states(v0=5.0)[0]), [m])
        >>> e["scene"].tolist()
        [0]
    """
    return {"state": torch.as_tensor(query.state, dtype=torch.float64),
            "last_control": torch.as_tensor(query.last_control, dtype=torch.float64),
            "scene": torch.tensor([_scene(query, scenes)], dtype=torch.int64)}


def decode_query(row: Mapping[str, np.ndarray], scenes: Sequence[NavMap]) -> NavigationQuery:
    """The :class:`NavigationQuery` of one row of encoded entries."""
    m = scenes[int(np.asarray(row["scene"]).reshape(-1)[0])]
    return NavigationQuery.from_map(m, np.asarray(row["state"], dtype=np.float64),
                                    np.asarray(row["last_control"], dtype=np.float64))
