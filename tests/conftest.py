"""Shared fixtures: the real F1TENTH tracks from ../shared when present, generated tracks."""
from __future__ import annotations

import os
from pathlib import Path

import torchrl_warmstart  # noqa: F401  (first: it pins numpy's vector dispatch, see infra.simd)

import numpy as np  # noqa: E402
import pytest
import torch

from torchrl_warmstart.problems.path_tracking.tracks import Track, generate_track, get_track

REPO = Path(__file__).resolve().parents[1]
SHARED_TRACKS = REPO.parent / "shared" / "tracks" / "f1tenth"


@pytest.fixture(scope="session")
def f1tenth_dir() -> Path:
    """The reference copy of the ten tracks; tests that need it skip (saying why) without it."""
    env = os.environ.get("TORCHRL_WARMSTART_TRACKS")
    for cand in ([Path(env)] if env else []) + [SHARED_TRACKS]:
        if (cand / "Zandvoort_centerline.csv").is_file():
            return cand
    pytest.skip(f"real F1TENTH tracks not found at {SHARED_TRACKS} or $TORCHRL_WARMSTART_TRACKS; "
                "run `python -m torchrl_warmstart.tracks download` and set the variable")


@pytest.fixture(scope="session")
def zandvoort(f1tenth_dir) -> Track:
    return get_track("Zandvoort", f1tenth_dir)


@pytest.fixture(scope="session")
def gen_track() -> Track:
    return generate_track(0)


def circle_track(radius: float = 10.0, n: int = 400, width: float = 1.1) -> Track:
    """A counter-clockwise circle of the given radius."""
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return Track("circle", np.c_[radius * np.cos(th), radius * np.sin(th)], np.full(n, width),
                 np.full(n, width))


@pytest.fixture
def circle() -> Track:
    return circle_track()


@pytest.fixture
def one_torch_thread():
    """Small tensors: one intra-op thread is fastest, and much faster on a busy machine."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
