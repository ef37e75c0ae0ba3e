"""The navigation map: a road (centerline + half-width), polygon obstacles, spawns and a goal."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

__all__ = ["NavMap", "MAP_KINDS"]

#: Road shapes the generator makes: along +y ("straight") or smoothly curved.
MAP_KINDS = ("straight", "curved")


@dataclass(eq=False)
class NavMap:
    """A road with obstacles to navigate from a spawn point to a goal region.

    Attributes:
        name: map name (also its file name without ``.json``).
        kind: one of :data:`MAP_KINDS`.
        centerline: ``(N, 2)`` float64 open polyline from the start end to the goal end.
        half_width: road half-width (m); the road is every point within it of the centerline.
        obstacles: simple polygons, each ``(V, 2)`` float64, open (the first vertex is
            not repeated at the end), ``V >= 3``.
        spawns: start poses ``(x, y, yaw)`` near the start (the generator makes a left
            and a right one).
        goal_center: ``(2,)`` centre of the goal disc.
        goal_radius: its radius (m).
        seed: generator seed, or ``None`` for a hand-made map.
        source: where the map came from (``"generated:<seed>"`` or a file path).

    Examples:
        >>> m = NavMap("demo", "straight", np.array([[0., 0.], [0., 60.]]), 4.0,
        ...            [np.array([[-1., 30.], [1., 30.], [0., 32.]])],
        ...            [(-2.0, 5.0, np.pi / 2), (2.0, 5.0, np.pi / 2)], np.array([0., 55.]), 2.5)
        >>> t = m.to_tensors()
        >>> tuple(t["obstacles"].shape), t["obstacle_nverts"].tolist()
        ((1, 3, 2), [3])
    """

    name: str
    kind: str
    centerline: np.ndarray
    half_width: float
    obstacles: list[np.ndarray]
    spawns: list[tuple[float, float, float]]
    goal_center: np.ndarray
    goal_radius: float
    seed: int | None = None
    source: str = ""
    _tensor_cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.centerline = np.asarray(self.centerline, dtype=np.float64).reshape(-1, 2)
        self.obstacles = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in self.obstacles]
        self.spawns = [tuple(float(v) for v in s) for s in self.spawns]
        self.goal_center = np.asarray(self.goal_center, dtype=np.float64).reshape(2)
        self.half_width = float(self.half_width)
        self.goal_radius = float(self.goal_radius)

    @property
    def num_obstacles(self) -> int:
        """Number of polygons ``M``."""
        return len(self.obstacles)

    @property
    def length(self) -> float:
        """Road length along the centerline (m)."""
        return float(np.hypot(*np.diff(self.centerline, axis=0).T).sum())

    def spawn_states(self, v0: float = 0.0) -> np.ndarray:
        """Spawn poses as bicycle states ``(S, 4)`` ``(x, y, yaw, v0)``."""
        sp = np.asarray(self.spawns, dtype=np.float64).reshape(-1, 3)
        return np.c_[sp, np.full(len(sp), float(v0))]

    def to_tensors(self, device: torch.device | str | None = None,
                   dtype: torch.dtype = torch.float32) -> dict[str, torch.Tensor]:
        """The map as tensors for the batched geometry of
        :mod:`torchrl_warmstart.problems.navigation.maps.geometry`.

        Returns (cached per device and dtype; treat as read-only):
            ``obstacles`` ``(M, Vmax, 2)`` (a polygon with fewer vertices repeats its last
            one; ``Vmax >= 3``, ``M`` may be 0), ``obstacle_nverts`` ``(M,)`` int64,
            ``centerline`` ``(N, 2)``, ``half_width`` scalar, ``goal_center`` ``(2,)``,
            ``goal_radius`` scalar, ``spawns`` ``(S, 3)``.
        """
        key = (str(torch.device(device) if device is not None else "cpu"), dtype)
        cached = self._tensor_cache.get(key)
        if cached is not None:
            return cached
        vmax = max([3] + [len(p) for p in self.obstacles])
        padded = np.zeros((len(self.obstacles), vmax, 2), dtype=np.float64)
        for i, p in enumerate(self.obstacles):
            padded[i, : len(p)] = p
            padded[i, len(p):] = p[-1]
        kw = dict(device=device, dtype=dtype)
        out = {
            "obstacles": torch.as_tensor(padded, **kw),
            "obstacle_nverts": torch.as_tensor([len(p) for p in self.obstacles],
                                               dtype=torch.int64, device=device),
            "centerline": torch.as_tensor(self.centerline, **kw),
            "half_width": torch.tensor(self.half_width, **kw),
            "goal_center": torch.as_tensor(self.goal_center, **kw),
            "goal_radius": torch.tensor(self.goal_radius, **kw),
            "spawns": torch.as_tensor(np.asarray(self.spawns, dtype=np.float64).reshape(-1, 3),
                                      **kw),
        }
        self._tensor_cache[key] = out
        return out
