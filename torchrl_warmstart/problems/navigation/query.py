"""The navigation MPC problem handed from an environment to the MPPI solver (plain data)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from torchrl_warmstart.problems.navigation.maps.navmap import NavMap

__all__ = ["NavigationQuery"]


@dataclass
class NavigationQuery:
    """One navigation MPC problem: the map, the measured state, the last control.

    Attributes:
        map_tensors: the map as :meth:`NavMap.to_tensors
            <torchrl_warmstart.problems.navigation.maps.navmap.NavMap.to_tensors>` returns it (any
            device;
            the solver moves it to its own).
        state: ``(x, y, yaw, v)`` float64.
        last_control: ``(steer, throttle)`` applied at the previous step (not part of
            the default cost; kept for warm starts and the interface shared with
            :class:`~torchrl_warmstart.problems.path_tracking.query.PathTrackingQuery`).

    Examples:
        >>> from torchrl_warmstart.problems.navigation.maps import generate_map
        >>> m = generate_map(0)
        >>> q = NavigationQuery.from_map(m, m.spawn_states(v0=5.0)[0])
        >>> q.state.shape, sorted(q.map_tensors)[:2]
        ((4,), ['centerline', 'goal_center'])
    """

    map_tensors: dict[str, torch.Tensor]
    state: np.ndarray
    last_control: np.ndarray

    def __post_init__(self) -> None:
        self.state = np.asarray(self.state, dtype=np.float64).reshape(4)
        self.last_control = np.asarray(self.last_control, dtype=np.float64).reshape(2)

    @classmethod
    def from_map(cls, nav_map: NavMap, state: np.ndarray, last_control: np.ndarray | None = None,
                 device: torch.device | str | None = None) -> NavigationQuery:
        """A query on ``nav_map`` (its cached float32 tensors on ``device``)."""
        return cls(nav_map.to_tensors(device), state,
                   np.zeros(2) if last_control is None else last_control)
