"""How a pendulum MPC query is stored in TensorDicts (its plan cost: the MPPI model's)."""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
import torch
from torchrl.data import Composite, Unbounded

from torchrl_warmstart.problems.pendulum.model import PendulumParams, PendulumQuery

__all__ = ["query_spec", "encode_query", "decode_query"]


def query_spec() -> Composite:
    """``state`` (2, float64: angle, rate) and ``scene`` (1, int64)."""
    return Composite(state=Unbounded(shape=(2,), dtype=torch.float64),
                     scene=Unbounded(shape=(1,), dtype=torch.int64), shape=())


def encode_query(query: PendulumQuery, scenes: Sequence[PendulumParams]) -> dict[str, torch.Tensor]:
    """Unbatched tensors of ``query``; its parameters as their index in ``scenes``.

    Examples:
        >>> p = PendulumParams("default")
        >>> encode_query(PendulumQuery(np.zeros(2), p), [p])["scene"].tolist()
        [0]
    """
    idx = next((i for i, s in enumerate(scenes) if s is query.params or s == query.params), None)
    if idx is None:
        raise ValueError(f"pendulum {query.params.name!r} is not among the plan cost's scenes "
                         f"{[s.name for s in scenes]}")
    return {"state": torch.as_tensor(np.asarray(query.state, dtype=np.float64)),
            "scene": torch.tensor([idx], dtype=torch.int64)}


def decode_query(row: Mapping[str, np.ndarray], scenes: Sequence[PendulumParams]) -> PendulumQuery:
    """The :class:`PendulumQuery` of one row of encoded entries."""
    return PendulumQuery(np.asarray(row["state"], dtype=np.float64),
                         scenes[int(np.asarray(row["scene"]).reshape(-1)[0])])
