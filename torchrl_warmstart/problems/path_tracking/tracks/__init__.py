"""Race tracks: loading, validation, download, generation and centerline geometry."""
from __future__ import annotations

from torchrl_warmstart.problems.path_tracking.tracks.catalog import (F1TENTH_TRACKS, TRACK_SHA256,
                                                                     TRAIN_TRACKS, UPSTREAM_COMMIT,
                                                                     ZERO_SHOT_TRACKS)
from torchrl_warmstart.problems.path_tracking.tracks.download import (TrackDownloadError,
                                                                      download_tracks)
from torchrl_warmstart.problems.path_tracking.tracks.generate import (generate_hairpin_track,
                                                                      generate_track)
from torchrl_warmstart.problems.path_tracking.tracks.io import (TrackFormatError, load_track,
                                                                save_track)
from torchrl_warmstart.problems.path_tracking.tracks.registry import (TRACKS_ENV_VAR,
                                                                      TrackNotFoundError,
                                                                      get_track, list_tracks,
                                                                      search_dirs)
from torchrl_warmstart.problems.path_tracking.tracks.speed_profile import (SpeedProfile,
                                                                           speed_profile)
from torchrl_warmstart.problems.path_tracking.tracks.track import Track, TrackFrame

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
