"""Race tracks: loading, validation, download, generation and centerline geometry."""
from __future__ import annotations

from torchrl_warmstart.infra.lazy import lazy_package

#: public name -> its module, imported on first use (the geometry's numba kernels are
#: not needed to list or download tracks)
_PUBLIC = {
    "F1TENTH_TRACKS": "torchrl_warmstart.problems.path_tracking.tracks.catalog",
    "TRACK_SHA256": "torchrl_warmstart.problems.path_tracking.tracks.catalog",
    "TRAIN_TRACKS": "torchrl_warmstart.problems.path_tracking.tracks.catalog",
    "UPSTREAM_COMMIT": "torchrl_warmstart.problems.path_tracking.tracks.catalog",
    "ZERO_SHOT_TRACKS": "torchrl_warmstart.problems.path_tracking.tracks.catalog",
    "TrackDownloadError": "torchrl_warmstart.problems.path_tracking.tracks.download",
    "download_tracks": "torchrl_warmstart.problems.path_tracking.tracks.download",
    "generate_hairpin_track": "torchrl_warmstart.problems.path_tracking.tracks.generate",
    "generate_track": "torchrl_warmstart.problems.path_tracking.tracks.generate",
    "TrackFormatError": "torchrl_warmstart.problems.path_tracking.tracks.io",
    "load_track": "torchrl_warmstart.problems.path_tracking.tracks.io",
    "save_track": "torchrl_warmstart.problems.path_tracking.tracks.io",
    "TRACKS_ENV_VAR": "torchrl_warmstart.problems.path_tracking.tracks.registry",
    "TrackNotFoundError": "torchrl_warmstart.problems.path_tracking.tracks.registry",
    "get_track": "torchrl_warmstart.problems.path_tracking.tracks.registry",
    "list_tracks": "torchrl_warmstart.problems.path_tracking.tracks.registry",
    "search_dirs": "torchrl_warmstart.problems.path_tracking.tracks.registry",
    "SpeedProfile": "torchrl_warmstart.problems.path_tracking.tracks.speed_profile",
    "speed_profile": "torchrl_warmstart.problems.path_tracking.tracks.speed_profile",
    "Track": "torchrl_warmstart.problems.path_tracking.tracks.track",
    "TrackFrame": "torchrl_warmstart.problems.path_tracking.tracks.track",
}

__all__ = [
    "F1TENTH_TRACKS",
    "TRACK_SHA256",
    "TRAIN_TRACKS",
    "UPSTREAM_COMMIT",
    "ZERO_SHOT_TRACKS",
    "TRACKS_ENV_VAR",
    "Track",
    "TrackFrame",
    "TrackFormatError",
    "TrackNotFoundError",
    "TrackDownloadError",
    "download_tracks",
    "generate_track",
    "generate_hairpin_track",
    "get_track",
    "list_tracks",
    "load_track",
    "save_track",
    "search_dirs",
    "speed_profile",
    "SpeedProfile",
]

lazy_package(__name__, _PUBLIC)
