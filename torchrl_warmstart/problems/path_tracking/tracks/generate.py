"""A seeded generator of closed race tracks with sharp turns (for tests and examples)."""
from __future__ import annotations

import numpy as np

from torchrl_warmstart.problems.path_tracking.tracks.track import Track

__all__ = ["generate_track", "generate_hairpin_track"]


def _resample_closed(pts: np.ndarray, spacing: float) -> np.ndarray:
    closed = np.vstack([pts, pts[:1]])
    seg = np.hypot(*np.diff(closed, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(round(s[-1] / spacing)), 10)
    q = np.linspace(0.0, s[-1], n, endpoint=False)
    return np.c_[np.interp(q, s, closed[:, 0]), np.interp(q, s, closed[:, 1])]


def generate_track(
    seed: int,
    num_corners: int = 9,
    mean_radius: float = 25.0,
    radius_jitter: float = 0.45,
    spacing: float = 0.4,
    half_width: float = 1.1,
    min_corner_radius: float = 2.5,
    name: str | None = None,
) -> Track:
    """Generates a simple closed track: a star-shaped polygon with smoothed, sharp corners.

    Corners come from a random polygon in polar coordinates (angles sorted, so the
    loop never crosses itself); a periodic Gaussian smoothing (as light as possible) rounds them to a radius of
    at least ``min_corner_radius`` (the generator retries with more smoothing if not).

    Args:
        seed: RNG seed; the same seed gives the same track.
        num_corners: polygon vertices.
        mean_radius: mean distance of the vertices from the origin (m).
        radius_jitter: relative spread of those distances.
        spacing: waypoint spacing (m), like the F1TENTH files (~0.4 m).
        half_width: track half-width (m).
        min_corner_radius: smallest allowed radius of curvature (m).
        name: track name (default ``generated_<seed>``).

    Examples:
        >>> t = generate_track(0)
        >>> t.num_points > 100, float(t.curvature_radius().min()) >= 2.5
        (True, True)
    """
    rng = np.random.default_rng(seed)
    ang = np.sort(rng.uniform(0, 2 * np.pi, num_corners))
    # keep vertices apart so that corners stay distinct
    ang = np.sort((ang + np.linspace(0, 2 * np.pi, num_corners, endpoint=False)) / 2)
    rad = mean_radius * (1 + radius_jitter * rng.uniform(-1, 1, num_corners))
    poly = np.c_[rad * np.cos(ang), rad * np.sin(ang)]
    dense = _resample_closed(poly, spacing / 2)
    freqs = np.fft.rfftfreq(len(dense), d=spacing / 2)
    spectrum = np.fft.rfft(dense, axis=0)
    for sigma in np.arange(0.5, 20.0, 0.25):  # Gaussian smoothing length along the loop (m)
        gain = np.exp(-0.5 * (2 * np.pi * freqs * sigma) ** 2)[:, None]
        pts = np.fft.irfft(spectrum * gain, n=len(dense), axis=0)
        xy = _resample_closed(pts, spacing)
        width = np.full(len(xy), half_width)
        track = Track(name or f"generated_{seed}", xy, width, width.copy(), f"generated:{seed}")
        if track.curvature_radius().min() >= min_corner_radius:
            return track
    raise RuntimeError(f"could not smooth generated track {seed} to radius {min_corner_radius}")


def _turtle(pieces: list[tuple[float, float]], step: float) -> np.ndarray:
    """Points along a chain of ``(length, curvature)`` pieces from the origin, heading +x."""
    pts = [np.zeros(2)]
    x = y = yaw = 0.0
    for length, kappa in pieces:
        n = max(int(np.ceil(length / step)), 1)
        h = length / n
        for _ in range(n):  # exact arc (or straight) increments
            if abs(kappa) < 1e-12:
                x += h * np.cos(yaw)
                y += h * np.sin(yaw)
            else:
                nyaw = yaw + kappa * h
                x += (np.sin(nyaw) - np.sin(yaw)) / kappa
                y -= (np.cos(nyaw) - np.cos(yaw)) / kappa
                yaw = nyaw
            pts.append(np.array([x, y]))
    return np.asarray(pts)


def generate_hairpin_track(
    seed: int,
    hairpin_radius: float = 1.2,
    num_hairpins: int = 3,
    spacing: float = 0.4,
    half_width: float = 1.1,
    name: str | None = None,
    max_radius: float = 3.0,
) -> Track:
    """Generates a closed track with true 180-degree hairpins of a given radius.

    The loop is a rounded rectangle (random size and corner radii, driven counter-
    clockwise) with ``num_hairpins`` fingers pointing outward from its sides: a right
    quarter turn, a straight, a left hairpin of radius ``hairpin_radius`` .. ``max_radius``
    (the first one exactly ``hairpin_radius``), the straight back and a right quarter turn.
    The hairpin's legs are ``2 * radius`` apart, as in Hockenheim's 1.39 m hairpin (the
    tightest of the ten F1TENTH tracks), and a finger never meets another part of the loop.
    Use it to check that an MPC setting holds on corners tighter than the repo's tracks.

    Args:
        seed: RNG seed; the same seed gives the same track.
        hairpin_radius: radius of the tightest hairpin (m).
        num_hairpins: fingers (1 to 8), spread over the four sides.
        spacing: waypoint spacing (m).
        half_width: track half-width (m).
        name: track name (default ``hairpin_<seed>``, or ``hairpin_<seed>_r<lo>-<hi>`` when
            ``max_radius`` is not the default 3 m: the name :func:`~torchrl_warmstart.problems.path_tracking.tracks.get_track`
            regenerates it from).
        max_radius: the other hairpins' largest radius (m, >= ``hairpin_radius``).

    Examples:
        >>> t = generate_hairpin_track(0, hairpin_radius=1.2)
        >>> 1.2 < float(t.curvature_radius().min()) < 1.4  # the +-2 m estimate of a 1.2 m arc
        True
        >>> t = generate_hairpin_track(0, hairpin_radius=0.8, max_radius=1.0)
        >>> t.name, round(float(t.curvature_radius(1).min()), 1)
        ('hairpin_0_r0.8-1.0', 0.8)
    """
    if not 1 <= num_hairpins <= 8:
        raise ValueError(f"num_hairpins must be in 1..8, got {num_hairpins}")
    if hairpin_radius <= 0:
        raise ValueError(f"hairpin_radius must be positive, got {hairpin_radius}")
    if max_radius < hairpin_radius:
        raise ValueError(f"max_radius ({max_radius}) must be >= hairpin_radius ({hairpin_radius})")
    rng = np.random.default_rng(seed)
    corner = rng.uniform(3.0, 8.0, 4)
    radii = np.r_[hairpin_radius, rng.uniform(hairpin_radius, max_radius, num_hairpins - 1)]
    sides = np.sort(rng.choice(np.repeat(np.arange(4), 2), size=num_hairpins, replace=False))
    fingers: list[list[tuple[float, float, float]]] = [[] for _ in range(4)]
    for r_h, side in zip(radii, sides):
        fingers[side].append((r_h, rng.uniform(2.5, 5.0), rng.uniform(6.0, 14.0)))
    # each side's straight must hold its fingers (2 r_c + 2 r_h each) plus gaps around them
    need = [sum(2 * rc + 2 * rh + 4.0 for rh, rc, _ in f) + 4.0 for f in fingers]
    width = max(need[0], need[2]) + rng.uniform(10.0, 40.0)
    height = max(need[1], need[3]) + rng.uniform(10.0, 30.0)
    pieces: list[tuple[float, float]] = []
    for side in range(4):
        along = (width if side % 2 == 0 else height) - corner[side] - corner[(side - 1) % 4]
        used = sum(2 * rc + 2 * rh for rh, rc, _ in fingers[side])
        gap = (along - used) / (len(fingers[side]) + 1)
        for r_h, r_c, depth in fingers[side]:
            pieces += [(gap, 0.0), (0.5 * np.pi * r_c, -1.0 / r_c), (depth, 0.0),
                       (np.pi * r_h, 1.0 / r_h), (depth, 0.0), (0.5 * np.pi * r_c, -1.0 / r_c)]
        pieces += [(gap, 0.0), (0.5 * np.pi * corner[side], 1.0 / corner[side])]
    pts = _turtle(pieces, spacing / 4)
    closing = float(np.hypot(*(pts[-1] - pts[0])))
    if closing > 1e-6:  # the construction closes exactly; anything else is a bug
        raise RuntimeError(f"generated hairpin track {seed} does not close ({closing:.3g} m)")
    xy = _resample_closed(pts[:-1], spacing)
    w = np.full(len(xy), half_width)
    default = (f"hairpin_{seed}" if max_radius == 3.0
               else f"hairpin_{seed}_r{hairpin_radius:.1f}-{max_radius:.1f}")
    return Track(name or default, xy, w, w.copy(),
                 f"generated_hairpin:{seed}:r={hairpin_radius:g}"
                 + ("" if max_radius == 3.0 else f"-{max_radius:g}"))
