"""The catalogue of known race tracks: upstream source, pinned commit, checksums, roles."""
from __future__ import annotations

__all__ = [
    "UPSTREAM_REPO",
    "UPSTREAM_COMMIT",
    "UPSTREAM_URL",
    "TRACK_SHA256",
    "TRAIN_TRACKS",
    "ZERO_SHOT_TRACKS",
    "F1TENTH_TRACKS",
]

UPSTREAM_REPO = "f1tenth/f1tenth_racetracks"
UPSTREAM_COMMIT = "b95c4eff766f6367d66b310ea20cd2c9563712c0"
#: ``{commit}`` and ``{track}`` are filled in; the file is ``<Track>/<Track>_centerline.csv``.
UPSTREAM_URL = "https://raw.githubusercontent.com/" + UPSTREAM_REPO + "/{commit}/{track}/{track}_centerline.csv"

#: SHA-256 of each ``<Track>_centerline.csv`` at :data:`UPSTREAM_COMMIT`.
TRACK_SHA256 = {
    "BrandsHatch": "1d6246e6e6db1e065d22c19e102292c70dca71e34ded44968a1d5a4c2a8649c4",
    "Catalunya": "f1276de8d59c63f0285cdb79d8626b4ccddad5e97bd69b9bf0b6b1cc13a98365",
    "Hockenheim": "47c888fe26a5ffa01758b613c57e5eaf8d165b3507c2e9b277b0715031cc9ce9",
    "IMS": "ca9c4f2926650592f9041b40e323684cb1f8b985c483d24aef5cf9a42ac6ef3d",
    "Melbourne": "7445a6921dbd468ecc687bd5d00d8520178fc248bfa45b09544aa349c5232197",
    "Nuerburgring": "7b7c2f1d122d92e66fecb1d7510f70901b27cee9ad093bd946e5432590f5eeb2",
    "Oschersleben": "6d906ee0fde07fd3f80ef4339abe289b596385aa7ff6f5318836b0b9c4012d44",
    "Shanghai": "24bf4e88656937e84d11b66c8f06e6a0bb4a8de04674cc843fbfbcf316b61a9f",
    "Sochi": "af6af0333e42d60e7c033d772b028149da36fa2f760767fccd458b5b0d57b8e8",
    "Zandvoort": "7065587bea9f4e53502f6add44b5b5b9da141c4dbedb31eaf6027c2ab7d6fffa",
}

TRAIN_TRACKS = ("Zandvoort", "Sochi", "Hockenheim")
ZERO_SHOT_TRACKS = ("Nuerburgring", "BrandsHatch", "Oschersleben", "Shanghai", "Melbourne",
                    "Catalunya", "IMS")
F1TENTH_TRACKS = TRAIN_TRACKS + ZERO_SHOT_TRACKS
