"""Navigation maps for the sampling-based MPC domain: roads, polygon obstacles, spawns, goals."""
from __future__ import annotations

from torchrl_warmstart.infra.lazy import lazy_package

#: public name -> its module, imported on first use (the geometry imports torch, which
#: the maps' ``--help`` never needs)
_PUBLIC = {
    "TEST_MAPS": "torchrl_warmstart.problems.navigation.maps.generate",
    "TRAIN_MAPS": "torchrl_warmstart.problems.navigation.maps.generate",
    "generate_map": "torchrl_warmstart.problems.navigation.maps.generate",
    "generate_map_sets": "torchrl_warmstart.problems.navigation.maps.generate",
    "path_exists": "torchrl_warmstart.problems.navigation.maps.generate",
    "polygon_sdf": "torchrl_warmstart.problems.navigation.maps.geometry",
    "ray_ranges": "torchrl_warmstart.problems.navigation.maps.geometry",
    "road_borders": "torchrl_warmstart.problems.navigation.maps.geometry",
    "road_distance": "torchrl_warmstart.problems.navigation.maps.geometry",
    "road_offset": "torchrl_warmstart.problems.navigation.maps.geometry",
    "vehicle_hits": "torchrl_warmstart.problems.navigation.maps.geometry",
    "MAP_SPLITS": "torchrl_warmstart.problems.navigation.maps.io",
    "MapFormatError": "torchrl_warmstart.problems.navigation.maps.io",
    "MapNotFoundError": "torchrl_warmstart.problems.navigation.maps.io",
    "get_map": "torchrl_warmstart.problems.navigation.maps.io",
    "list_maps": "torchrl_warmstart.problems.navigation.maps.io",
    "load_map": "torchrl_warmstart.problems.navigation.maps.io",
    "map_from_dict": "torchrl_warmstart.problems.navigation.maps.io",
    "map_to_dict": "torchrl_warmstart.problems.navigation.maps.io",
    "maps_dir": "torchrl_warmstart.problems.navigation.maps.io",
    "polygon_problem": "torchrl_warmstart.problems.navigation.maps.io",
    "save_map": "torchrl_warmstart.problems.navigation.maps.io",
    "validate_map": "torchrl_warmstart.problems.navigation.maps.io",
    "MAP_KINDS": "torchrl_warmstart.problems.navigation.maps.navmap",
    "NavMap": "torchrl_warmstart.problems.navigation.maps.navmap",
}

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

lazy_package(__name__, _PUBLIC)
