"""How a path-tracking MPC query is stored in TensorDicts (replay and expert data).

A :class:`~torchrl_warmstart.problems.path_tracking.query.PathTrackingQuery` is the track, the measured
state, the last applied control and the state's segment; stored, the track becomes an
index into a scene list (the training tracks, in order), so a replay batch can be scored
by :class:`~torchrl_warmstart.problems.path_tracking.plan_cost.PathTrackingPlanCost` without
the env.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded

from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery
from torchrl_warmstart.problems.path_tracking.tracks.track import Track

__all__ = ["query_spec", "encode_query", "decode_query", "queries_from_expert_data",
           "scene_index"]


def query_spec() -> Composite:
    """The spec of the encoded query entries: ``state`` (4, float64), ``last_control`` (2,
    float64), ``segment`` and ``scene`` (1, int64)."""
    return Composite(
        state=Unbounded(shape=(4,), dtype=torch.float64),
        last_control=Unbounded(shape=(2,), dtype=torch.float64),
        segment=Unbounded(shape=(1,), dtype=torch.int64),
        scene=Unbounded(shape=(1,), dtype=torch.int64),
        shape=())


def scene_index(scene, scenes: Sequence) -> int:
    """The index of ``scene`` (by identity, else by name) in ``scenes``.

    Raises:
        ValueError: it is not there.
    """
    for i, s in enumerate(scenes):
        if s is scene:
            return i
    name = getattr(scene, "name", None)
    for i, s in enumerate(scenes):
        if name is not None and getattr(s, "name", None) == name:
            return i
    raise ValueError(f"scene {name!r} is not among the plan cost's scenes "
                     f"{[getattr(s, 'name', s) for s in scenes]}")


def encode_query(query: PathTrackingQuery, scenes: Sequence[Track]) -> dict[str, torch.Tensor]:
    """Unbatched tensors of ``query``; the track as its index in ``scenes``.

    Examples:
        >>> from torchrl_warmstart.problems.path_tracking.tracks import generate_track
        >>> t = generate_track(0)
        >>> e = encode_query(PathTrackingQuery(t, np.r_[t.pose_at(0.0), 1.0], np.zeros(2)), [t])
        >>> e["scene"].tolist(), e["state"].dtype
        ([0], torch.float64)
    """
    seg = query.segment if query.segment is not None else query.track.frame(query.state).segment
    return {"state": torch.as_tensor(np.asarray(query.state, dtype=np.float64)[:4]),
            "last_control": torch.as_tensor(np.asarray(query.last_control, dtype=np.float64)),
            "segment": torch.tensor([int(seg)], dtype=torch.int64),
            "scene": torch.tensor([scene_index(query.track, scenes)], dtype=torch.int64)}


def decode_query(row: Mapping[str, np.ndarray], scenes: Sequence[Track]) -> PathTrackingQuery:
    """The :class:`PathTrackingQuery` of one row of encoded entries."""
    return PathTrackingQuery(scenes[int(np.asarray(row["scene"]).reshape(-1)[0])],
                             np.asarray(row["state"], dtype=np.float64),
                             np.asarray(row["last_control"], dtype=np.float64),
                             int(np.asarray(row["segment"]).reshape(-1)[0]))


def queries_from_expert_data(data: TensorDictBase, scenes: Sequence[Track]) -> TensorDictBase:
    """Adds ``"query"`` entries to expert data (:mod:`~torchrl_warmstart.learning.expert`):
    ``"state"``, the last control (observation entries 3 and 4), the segment by projection
    and the scene ``("episode", "track")`` (an index into the data's training tracks)."""
    state = data.get("state").double()
    last = data.get("observation")[..., 3:5].double()
    scene = data.get(("episode", "track")).long().reshape(-1, 1)
    segs = torch.tensor([[scenes[int(k)].frame(s.numpy()).segment]
                         for s, k in zip(state, scene[:, 0])], dtype=torch.int64)
    data.set(("query", "state"), state)
    data.set(("query", "last_control"), last)
    data.set(("query", "segment"), segs)
    data.set(("query", "scene"), scene)
    return data
