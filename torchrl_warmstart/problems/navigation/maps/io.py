"""Reading, validating and writing navigation maps (JSON), and resolving them by name.

File format (``assets/maps/{train,test}/<name>.json``)::

    {
      "format": "torchrl_warmstart.navmap", "version": 1,
      "name": "straight_0", "kind": "straight" | "curved",
      "road": {"centerline": [[x, y], ...], "half_width": 4.0},
      "obstacles": [[[x, y], ..., [x0, y0]], ...],
      "spawns": [[x, y, yaw], ...],
      "goal": {"center": [x, y], "radius": 2.5},
      "seed": 0 | null, "source": "generated:0"
    }

Each obstacle ring is closed GeoJSON-style: its last vertex repeats the first. Lengths
are metres, angles radians. The centerline runs from the start end to the goal end.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.problems.navigation.maps.geometry import polygon_sdf, road_offset
from torchrl_warmstart.problems.navigation.maps.navmap import MAP_KINDS, NavMap
from torchrl_warmstart.problems.navigation.maps.reachability import path_exists

__all__ = [
    "MAP_FORMAT",
    "MAP_VERSION",
    "MAP_SPLITS",
    "MapFormatError",
    "MapNotFoundError",
    "maps_dir",
    "map_to_dict",
    "map_from_dict",
    "polygon_problem",
    "validate_map",
    "check_map_for_vehicle",
    "DEFAULT_VEHICLE_RADIUS",
    "save_map",
    "load_map",
    "list_maps",
    "get_map",
]

log = get_logger(__name__)

MAP_FORMAT = "torchrl_warmstart.navmap"
MAP_VERSION = 1
#: The shipped splits: ``train`` maps are used for training, ``test`` maps never are.
MAP_SPLITS = ("train", "test")

_REQUIRED = ("name", "kind", "road", "obstacles", "spawns", "goal")
#: the vehicle disc maps are checked with at load time (``env.vehicle_radius`` of
#: conf/env/nav.yaml; the navigation problem re-checks with its own radius when it differs)
DEFAULT_VEHICLE_RADIUS = 1.0
_FIX_REGEN = "regenerate the shipped maps with `python -m torchrl_warmstart.maps generate`"


class MapFormatError(ValueError):
    """A map file is malformed or describes an unusable map; the message names the file and fix."""


class MapNotFoundError(FileNotFoundError):
    """No map of that name in the searched directories; the message lists the fix."""


def maps_dir() -> Path:
    """The maps that ship with the project (``<repo>/assets/maps``)."""
    return Path(__file__).resolve().parents[4] / "assets" / "maps"


def map_to_dict(nav_map: NavMap) -> dict[str, Any]:
    """The JSON-ready dict of a map (rings closed, see the module docstring)."""
    return {
        "format": MAP_FORMAT,
        "version": MAP_VERSION,
        "name": nav_map.name,
        "kind": nav_map.kind,
        "road": {"centerline": nav_map.centerline.tolist(), "half_width": nav_map.half_width},
        "obstacles": [np.vstack([p, p[:1]]).tolist() for p in nav_map.obstacles],
        "spawns": [list(s) for s in nav_map.spawns],
        "goal": {"center": nav_map.goal_center.tolist(), "radius": nav_map.goal_radius},
        "seed": nav_map.seed,
        "source": nav_map.source,
    }


def _array(value: Any, shape_tail: tuple[int, ...], what: str, where: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise MapFormatError(f"{where}: {what} must be a (nested) list of numbers, got "
                             f"{str(value)[:80]!r}") from None
    if arr.ndim != len(shape_tail) + 1 or arr.shape[1:] != shape_tail:
        want = "(n, " + ", ".join(map(str, shape_tail)) + ")" if shape_tail else "(n,)"
        raise MapFormatError(f"{where}: {what} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise MapFormatError(f"{where}: {what} contains NaN or inf; every coordinate must be a "
                             "finite number in metres (radians for yaw)")
    return arr


def _number(value: Any, what: str, where: str, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MapFormatError(f"{where}: {what} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise MapFormatError(f"{where}: {what} is {v}; it must be a finite number")
    if positive and v <= 0:
        raise MapFormatError(f"{where}: {what} must be positive, got {v}")
    return v


def _segments_intersect(p1, p2, q1, q2, eps: float) -> np.ndarray:
    """Whether segments ``p1p2`` and ``q1q2`` (arrays ``[..., 2]``) touch or cross."""

    def orient(a, b, c):
        return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - \
            (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])

    def on_seg(a, b, c):  # c on segment ab, given collinear
        return ((np.minimum(a[..., 0], b[..., 0]) - eps <= c[..., 0])
                & (c[..., 0] <= np.maximum(a[..., 0], b[..., 0]) + eps)
                & (np.minimum(a[..., 1], b[..., 1]) - eps <= c[..., 1])
                & (c[..., 1] <= np.maximum(a[..., 1], b[..., 1]) + eps))

    o1, o2 = orient(p1, p2, q1), orient(p1, p2, q2)
    o3, o4 = orient(q1, q2, p1), orient(q1, q2, p2)
    proper = (((o1 > eps) & (o2 < -eps)) | ((o1 < -eps) & (o2 > eps))) & \
        (((o3 > eps) & (o4 < -eps)) | ((o3 < -eps) & (o4 > eps)))
    touch = (((np.abs(o1) <= eps) & on_seg(p1, p2, q1)) | ((np.abs(o2) <= eps) & on_seg(p1, p2, q2))
             | ((np.abs(o3) <= eps) & on_seg(q1, q2, p1))
             | ((np.abs(o4) <= eps) & on_seg(q1, q2, p2)))
    return proper | touch


def polygon_problem(poly: np.ndarray, min_area: float = 1e-6) -> str | None:
    """Why ``poly`` (``(V, 2)``, open ring) is not a usable simple polygon, or ``None``.

    Checks: at least 3 distinct vertices, no repeated consecutive vertex, non-zero area,
    no two non-adjacent edges touching or crossing (self-intersection).

    Examples:
        >>> polygon_problem(np.array([[0., 0.], [1., 0.], [1., 1.], [0., 1.]])) is None
        True
        >>> polygon_problem(np.array([[0., 0.], [1., 1.], [1., 0.], [0., 1.]]))
        'self-intersecting (edges 0 and 2 cross)'
    """
    poly = np.asarray(poly, dtype=np.float64)
    n_distinct = len(np.unique(np.round(poly, 9), axis=0))
    if n_distinct < 3:
        return f"degenerate: {n_distinct} distinct vertices, a polygon needs at least 3"
    nxt = np.roll(poly, -1, axis=0)
    seg = np.hypot(*(nxt - poly).T)
    if np.any(seg <= 1e-9):
        i = int(np.flatnonzero(seg <= 1e-9)[0])
        return f"vertices {i} and {(i + 1) % len(poly)} coincide (zero-length edge)"
    rel = poly - poly[0]
    scale = max(float(np.abs(rel).max()), 1e-12)
    if float(np.abs(rel[:, 0, None] * rel[None, :, 1] - rel[:, 1, None] * rel[None, :, 0]).max()) \
            <= 1e-12 * scale * scale:
        return "zero area: all vertices are collinear"
    v = len(poly)
    i, j = np.triu_indices(v, k=2)
    keep = ~((i == 0) & (j == v - 1))  # the closing edge is adjacent to edge 0
    i, j = i[keep], j[keep]
    if len(i):
        eps = 1e-9 * max(1.0, float(np.abs(poly).max()))
        hit = _segments_intersect(poly[i], nxt[i], poly[j], nxt[j], eps)
        if hit.any():
            k = int(np.flatnonzero(hit)[0])
            return f"self-intersecting (edges {int(i[k])} and {int(j[k])} cross)"
    area = 0.5 * float(np.sum(poly[:, 0] * nxt[:, 1] - nxt[:, 0] * poly[:, 1]))
    if abs(area) < min_area:
        return f"zero area ({abs(area):.3g} m^2)"
    return None


def validate_map(nav_map: NavMap, where: str = "<map>",
                 vehicle_radius: float | None = DEFAULT_VEHICLE_RADIUS) -> None:
    """Checks a map's geometry; raises :class:`MapFormatError` naming ``where`` and the fix.

    Checks: known kind, a centerline of at least 2 distinct points without repeats,
    positive half-width and goal radius, finite values, simple non-degenerate polygons,
    at least one spawn, every spawn and the goal centre on the road and outside every
    obstacle; then, unless ``vehicle_radius`` is None, the discs
    (:func:`check_map_for_vehicle`: the vehicle at each spawn, the goal vs the spawns, a
    path from every spawn to the goal).
    """
    if nav_map.kind not in MAP_KINDS:
        raise MapFormatError(f"{where}: unknown kind {nav_map.kind!r}; use one of {MAP_KINDS}")
    cl = nav_map.centerline
    if len(cl) < 2:
        raise MapFormatError(f"{where}: the road centerline needs at least 2 points, got {len(cl)}")
    if not np.all(np.isfinite(cl)):
        raise MapFormatError(f"{where}: the road centerline contains NaN or inf")
    seg = np.hypot(*np.diff(cl, axis=0).T)
    if np.any(seg <= 1e-9):
        i = int(np.flatnonzero(seg <= 1e-9)[0])
        raise MapFormatError(f"{where}: centerline points {i} and {i + 1} coincide; remove the "
                             "duplicate point")
    for what, v in (("road.half_width", nav_map.half_width), ("goal.radius", nav_map.goal_radius)):
        if not (math.isfinite(v) and v > 0):
            raise MapFormatError(f"{where}: {what} must be a positive finite number, got {v}")
    for k, poly in enumerate(nav_map.obstacles):
        if not np.all(np.isfinite(poly)):
            raise MapFormatError(f"{where}: obstacle {k} contains NaN or inf")
        problem = polygon_problem(poly)
        if problem:
            raise MapFormatError(f"{where}: obstacle {k} is not a simple polygon: {problem}. "
                                 "Fix or delete that polygon (vertices in order around it)")
    if not nav_map.spawns:
        raise MapFormatError(f"{where}: the map has no spawns; add at least one [x, y, yaw]")
    spawns = np.asarray(nav_map.spawns, dtype=np.float64).reshape(-1, 3)
    if not np.all(np.isfinite(spawns)) or not np.all(np.isfinite(nav_map.goal_center)):
        raise MapFormatError(f"{where}: a spawn or the goal centre contains NaN or inf")
    t = nav_map.to_tensors(dtype=torch.float64)
    pts = torch.as_tensor(np.vstack([spawns[:, :2], nav_map.goal_center[None]]))
    lat, _ = road_offset(pts, t["centerline"], extend_ends=(False, False))
    labels = [f"spawn {i} {spawns[i].tolist()}" for i in range(len(spawns))] + \
        [f"goal centre {nav_map.goal_center.tolist()}"]
    for i in np.flatnonzero(lat.abs().numpy() >= nav_map.half_width):
        raise MapFormatError(
            f"{where}: {labels[i]} is off the road ({abs(float(lat[i])):.2f} m from the "
            f"centerline, half-width {nav_map.half_width} m); move it onto the road")
    if nav_map.obstacles:
        sdf = polygon_sdf(pts, t["obstacles"]).amin(-1)
        for i in np.flatnonzero(sdf.numpy() <= 0):
            raise MapFormatError(f"{where}: {labels[i]} is inside an obstacle; move it or the "
                                 "obstacle")
    if vehicle_radius is not None:
        check_map_for_vehicle(nav_map, vehicle_radius, where)


def check_map_for_vehicle(nav_map: NavMap, vehicle_radius: float = DEFAULT_VEHICLE_RADIUS,
                          where: str = "<map>") -> None:
    """Checks the discs, not only the centres: the vehicle fits where it starts, the goal
    does not already cover a start, and a path exists from every spawn to the goal.

    - every spawn's vehicle disc (``vehicle_radius``) lies on the road and clear of every
      obstacle (a spawn in contact is a collision at step 0);
    - no spawn lies inside the goal disc (the episode would succeed before it starts);
    - a disc of ``vehicle_radius`` can drive from every spawn to the goal disc: a flood
      fill on a 0.5 m grid of the road shrunk by the radius, minus the obstacles inflated
      by it (:func:`~torchrl_warmstart.problems.navigation.maps.generate.path_exists`, no extra clearance).

    Raises:
        MapFormatError: naming ``where``, the spawn / obstacle / goal and the fix.

    Examples:
        >>> from torchrl_warmstart.problems.navigation.maps.generate import generate_map
        >>> check_map_for_vehicle(generate_map(0), 1.0, "straight_0")
    """

    r = float(vehicle_radius)
    spawns = np.asarray(nav_map.spawns, dtype=np.float64).reshape(-1, 3)
    t = nav_map.to_tensors(dtype=torch.float64)
    pts = torch.as_tensor(spawns[:, :2])
    lat, _ = road_offset(pts, t["centerline"], extend_ends=(False, False))
    for i in np.flatnonzero(lat.abs().numpy() + r > nav_map.half_width):
        raise MapFormatError(
            f"{where}: the vehicle disc (radius {r} m) at spawn {i} {spawns[i].tolist()} sticks "
            f"out of the road ({abs(float(lat[i])):.2f} m from the centerline, half-width "
            f"{nav_map.half_width} m); move the spawn towards the centerline")
    if nav_map.obstacles:
        sdf = polygon_sdf(pts, t["obstacles"])  # (spawns, obstacles)
        for i, k in zip(*np.nonzero(sdf.numpy() <= r)):
            raise MapFormatError(
                f"{where}: the vehicle disc (radius {r} m) at spawn {i} {spawns[i].tolist()} "
                f"overlaps obstacle {k} (its centre is {float(sdf[i, k]):.2f} m from it); move "
                "the spawn or the obstacle")
    d_goal = np.hypot(*(spawns[:, :2] - nav_map.goal_center[None]).T)
    for i in np.flatnonzero(d_goal <= nav_map.goal_radius):
        raise MapFormatError(
            f"{where}: spawn {i} {spawns[i].tolist()} lies inside the goal disc (centre "
            f"{nav_map.goal_center.tolist()}, radius {nav_map.goal_radius} m): the episode would "
            "end before it starts; move the goal or shrink its radius")
    if not path_exists(nav_map, vehicle_radius=r, clearance=0.0):
        raise MapFormatError(
            f"{where}: no path for the vehicle disc (radius {r} m) from every spawn to the goal: "
            "obstacles (or the road's width) close the road; move or shrink an obstacle, or "
            f"{_FIX_REGEN}")


def map_from_dict(data: Any, where: str = "<map>", name: str | None = None) -> NavMap:
    """Builds and validates a map from its JSON dict (see the module docstring).

    Raises:
        MapFormatError: on a missing key, a wrong type or shape, NaN/inf, an open or
            degenerate polygon, or a spawn/goal off the road or inside an obstacle.
    """
    if not isinstance(data, dict):
        raise MapFormatError(f"{where}: the top level must be a JSON object, got "
                             f"{type(data).__name__}")
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise MapFormatError(f"{where}: missing key(s) {missing}; a map needs {list(_REQUIRED)} "
                             f"(see torchrl_warmstart/problems/navigation/maps/io.py for the schema), "
                             "or "
                             f"{_FIX_REGEN}")
    if data.get("format", MAP_FORMAT) != MAP_FORMAT:
        raise MapFormatError(f"{where}: format is {data.get('format')!r}, expected {MAP_FORMAT!r}")
    if data.get("version", MAP_VERSION) != MAP_VERSION:
        raise MapFormatError(f"{where}: map version {data.get('version')!r} is not supported "
                             f"(this code reads version {MAP_VERSION}); {_FIX_REGEN}")
    road, goal = data["road"], data["goal"]
    for key, obj, keys in (("road", road, ("centerline", "half_width")),
                           ("goal", goal, ("center", "radius"))):
        if not isinstance(obj, dict) or any(k not in obj for k in keys):
            raise MapFormatError(f"{where}: {key!r} must be an object with keys {list(keys)}")
    centerline = _array(road["centerline"], (2,), "road.centerline", where)
    half_width = _number(road["half_width"], "road.half_width", where)
    if not isinstance(data["obstacles"], list):
        raise MapFormatError(f"{where}: 'obstacles' must be a list of polygons")
    obstacles = []
    for k, ring in enumerate(data["obstacles"]):
        arr = _array(ring, (2,), f"obstacle {k}", where)
        if len(arr) < 2 or not np.allclose(arr[0], arr[-1], atol=1e-9):
            first, last = (arr[0].tolist(), arr[-1].tolist()) if len(arr) else ([], [])
            raise MapFormatError(
                f"{where}: obstacle {k} is not closed: its last vertex {last} must repeat the "
                f"first {first} (rings are stored closed, GeoJSON-style); append the first vertex")
        obstacles.append(arr[:-1])
    if not isinstance(data["spawns"], list):
        raise MapFormatError(f"{where}: 'spawns' must be a list of [x, y, yaw]")
    spawns = _array(data["spawns"], (3,), "spawns", where) if data["spawns"] else np.zeros((0, 3))
    center = _array([goal["center"]], (2,), "goal.center", where)[0]
    radius = _number(goal["radius"], "goal.radius", where)
    kind = data["kind"]
    if kind not in MAP_KINDS:
        raise MapFormatError(f"{where}: unknown kind {kind!r}; use one of {MAP_KINDS}")
    seed = data.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise MapFormatError(f"{where}: seed must be an integer or null, got {seed!r}")
    nav_map = NavMap(name=name or str(data["name"]), kind=kind, centerline=centerline,
                     half_width=half_width, obstacles=obstacles,
                     spawns=[tuple(s) for s in spawns], goal_center=center, goal_radius=radius,
                     seed=seed, source=str(data.get("source", where)))
    validate_map(nav_map, where)
    return nav_map


def save_map(nav_map: NavMap, path: str | os.PathLike, validate: bool = True) -> Path:
    """Writes a map as JSON, atomically (validated first unless ``validate=False``).

    Examples:
        >>> import tempfile, pathlib
        >>> from torchrl_warmstart.problems.navigation.maps.generate import generate_map
        >>> p = save_map(generate_map(0), pathlib.Path(tempfile.mkdtemp()) / "m.json")
        >>> load_map(p).name
        'straight_0'
    """
    if validate:
        validate_map(nav_map, f"map {nav_map.name!r} (before writing {path})")
    text = json.dumps(map_to_dict(nav_map), indent=1)
    return atomic_write(path, lambda p: p.write_text(text + "\n", encoding="utf-8"))


def load_map(path: str | os.PathLike) -> NavMap:
    """Loads and validates a map JSON file.

    Raises:
        MapFormatError: missing file, malformed JSON, or any problem of
            :func:`map_from_dict`; the message names the file and the fix.
    """
    path = Path(path)
    if not path.is_file():
        raise MapFormatError(f"map file {str(path)!r} does not exist; {_FIX_REGEN} or check "
                             "the path")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise MapFormatError(f"{path}: malformed JSON at line {err.lineno}, column {err.colno}: "
                             f"{err.msg}; fix the file or {_FIX_REGEN}") from None
    except UnicodeDecodeError:
        raise MapFormatError(f"{path}: not a UTF-8 text file; is this a map JSON?") from None
    nav_map = map_from_dict(data, where=str(path))
    nav_map.source = str(path)
    return nav_map


def _split_dirs(split: str | None, root: str | os.PathLike | None) -> list[Path]:
    base = Path(root) if root is not None else maps_dir()
    if split is None:
        return [base / s for s in MAP_SPLITS]
    if split not in MAP_SPLITS:
        raise ValueError(f"unknown map split {split!r}; use one of {MAP_SPLITS} (or None for all)")
    return [base / split]


def list_maps(split: str | None = None, root: str | os.PathLike | None = None) -> list[str]:
    """Names of the maps of a split (``"train"``, ``"test"``, or ``None`` for all), sorted.

    Examples:
        >>> len(list_maps("train")), len(list_maps("test"))
        (4, 6)
    """
    names: list[str] = []
    for d in _split_dirs(split, root):
        if d.is_dir():
            names.extend(sorted(p.stem for p in d.glob("*.json")))
    return names


def get_map(name: str, split: str | None = None, root: str | os.PathLike | None = None) -> NavMap:
    """Loads a shipped map by name (``"straight_0"``, or ``"test/curved_103"``), or a map
    file by its path (a name ending in ``.json``, e.g. ``"/data/maps/my_map.json"``).

    Raises:
        MapNotFoundError: listing the searched files and the maps that exist.
        MapFormatError: a map file given by path is missing or malformed.

    Examples:
        >>> get_map("straight_0").kind
        'straight'
    """
    if name.endswith(".json"):
        return load_map(Path(name).expanduser())
    if "/" in name and split is None:
        split, name = name.split("/", 1)
        if split not in MAP_SPLITS:
            raise MapNotFoundError(
                f"map {name!r}: {split!r} is not a map split ({', '.join(MAP_SPLITS)}); name a "
                "shipped map as 'straight_0' or 'test/curved_103', or a map file by its path "
                "ending in .json")
    searched = []
    for d in _split_dirs(split, root):
        cand = d / f"{name}.json"
        searched.append(str(cand))
        if cand.is_file():
            return load_map(cand)
    have = list_maps(split, root)
    from torchrl_warmstart.infra.errors import did_you_mean

    raise MapNotFoundError(
        f"map {name!r} not found{did_you_mean(name, have)} (searched {', '.join(searched)}). Available: "
        f"{', '.join(have) if have else 'none'}. To fix: {_FIX_REGEN}, or pass the path to "
        "load_map().")
