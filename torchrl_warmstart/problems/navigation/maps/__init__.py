"""Navigation maps for the sampling-based MPC domain: roads, polygon obstacles, spawns, goals."""
from __future__ import annotations

from torchrl_warmstart.problems.navigation.maps.generate import (TEST_MAPS, TRAIN_MAPS,
                                                                 generate_map, generate_map_sets,
                                                                 path_exists)
from torchrl_warmstart.problems.navigation.maps.geometry import (polygon_sdf, ray_ranges,
                                                                 road_borders, road_distance,
                                                                 road_offset, vehicle_hits)
from torchrl_warmstart.problems.navigation.maps.io import (MAP_SPLITS, MapFormatError,
                                                           MapNotFoundError, get_map, list_maps,
                                                           load_map, map_from_dict, map_to_dict,
                                                           maps_dir, polygon_problem, save_map,
                                                           validate_map)
from torchrl_warmstart.problems.navigation.maps.navmap import MAP_KINDS, NavMap

__all__ = [
    "MAP_KINDS",
    "MAP_SPLITS",
    "MapFormatError",
    "MapNotFoundError",
    "NavMap",
    "TEST_MAPS",
    "TRAIN_MAPS",
    "generate_map",
    "generate_map_sets",
    "get_map",
    "list_maps",
    "load_map",
    "map_from_dict",
    "map_to_dict",
    "maps_dir",
    "path_exists",
    "polygon_problem",
    "polygon_sdf",
    "ray_ranges",
    "road_borders",
    "road_distance",
    "road_offset",
    "save_map",
    "validate_map",
    "vehicle_hits",
]
