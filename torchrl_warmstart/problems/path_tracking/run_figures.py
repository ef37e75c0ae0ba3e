"""The path-tracking figures of finished run directories (what ``report`` draws for them).

:func:`~torchrl_warmstart.report.figures.make_figures` finds these two functions through the
problem's :meth:`~torchrl_warmstart.problems.path_tracking.problem.PathTrackingProblem.report_spec`
(``overview``, ``figures``); the report package imports no domain. A run directory holds
``config.yaml`` and ``eval/laps/<track>/<method>_cap<K>_seed<S>.csv``; the learned records
(``learned_*``) are named after the run's ablation.

Examples:
    >>> LAP_RE.fullmatch("learned_cap100_seed0.csv")["cap"]
    '100'
"""
from __future__ import annotations

import json
import re
from collections import defaultdict
from pathlib import Path
from typing import Any, Mapping, Sequence

from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.plotting import _records, first_per_method, run_method
from torchrl_warmstart.infra.scene_keys import SCENE_COLUMN, upgrade_row
from torchrl_warmstart.problems.path_tracking.figures import (evals_histograms, segment_paths,
                                                              track_overview)
from torchrl_warmstart.problems.path_tracking.tracks.track import Track

__all__ = ["LAP_RE", "tracking_overview", "tracking_figures"]

log = get_logger(__name__)

#: the file name of one lap's records
LAP_RE = re.compile(r"(?P<method>.+)_cap(?P<cap>\d+)_seed(?P<seed>\d+)\.csv")


def _lap_files(run: Any) -> list[tuple[str, str, int, int, Path]]:
    """``(track, method, cap, eval seed, file)`` of a run's lap records."""
    out = []
    for f in sorted((run.path / "eval" / "laps").glob("*/*.csv")):
        m = LAP_RE.fullmatch(f.name)
        if m:
            out.append((f.parent.name, run_method(run.ablation, m["method"]), int(m["cap"]),
                        int(m["seed"]), f))
    return out


def _failed_laps(run: Any) -> set[tuple[str, str, int, int]]:
    """``(track, method, cap, seed)`` of the laps ``eval/summary.json`` reports not completed."""
    f = run.path / "eval" / "summary.json"
    if not f.is_file():
        return set()
    try:
        rows = json.loads(f.read_text()).get("runs", [])
    except (OSError, ValueError) as err:
        log.warning("figures: %s unreadable (%s); failed laps not marked", f, err)
        return set()
    return {(r[SCENE_COLUMN], run_method(run.ablation, r["method"]), int(r["cap"]), int(r["seed"]))
            for r in map(upgrade_row, rows) if not r.get("completed", r.get("lap_completed", True))}


def _driven_arc(records: Mapping[str, Any], track: Track, half_size: float) -> float | None:
    """Arc length (m) the furthest method drove in segment evaluations (``eval.max_steps``),
    less ``half_size``; ``None`` when a lap was driven to its end (or nothing is known)."""
    furthest = 0.0
    for src in records.values():
        r = _records(src, f"progress {track.name}", ("progress",))
        if r is not None and len(r["progress"]):
            furthest = max(furthest, float(r["progress"][-1]))
    if furthest <= 0.0 or furthest >= 0.99:
        return None
    return max(furthest * track.length - half_size, half_size)


def _segment_figures(seg: list, caps: list[int], out: Path, suffix: str, segment_track: str,
                     half_size: float, track_dir: Any) -> list[Path]:
    from torchrl_warmstart.problems.path_tracking.tracks.registry import get_track

    try:
        track = get_track(segment_track, track_dir)
    except (OSError, ValueError) as err:
        log.warning("figures: segment figure skipped, track %s not loaded (%s)", segment_track, err)
        return []
    written = []
    failed = set().union(*(_failed_laps(r) for r in {id(x[0]): x[0] for x in seg}.values()))
    for cap in caps:
        at = [x for x in seg if x[3] == cap]
        if not at:
            continue
        s0 = min(x[4] for x in at)
        chosen = first_per_method((x[2], x[5]) for x in at if x[4] == s0)
        fails = [m for m in chosen if (segment_track, m, cap, s0) in failed]
        name = f"{segment_track.lower()}_segment_cap{cap}{suffix}.png"
        s_max = _driven_arc(chosen, track, half_size)
        where = "tightest corner" if s_max is None else f"tightest corner of the first {s_max:.0f} m"
        written.append(segment_paths(chosen, track, out / name, half_size=half_size, failed=fails,
                                     s_max=s_max,
                                     title=f"{segment_track}: {where}, cap {cap}, seed {s0}"))
    return written


def _tracking_figures(runs: Sequence[Any], out: Path, suffix: str, segment_track: str,
                      segment_seed: int, half_size: float, track_dir: Any) -> list[Path]:
    written: list[Path] = []
    laps = [(r, *lap) for r in runs for lap in _lap_files(r)]
    if not laps:
        log.warning("figures: no lap records under %s",
                    ", ".join(f"{r.path}/eval/laps" for r in runs))
    caps = sorted({cap for _, _, _, cap, _, _ in laps})
    # segment: runs of training seed `segment_seed`, their lowest evaluation seed
    seg = [x for x in laps if x[1] == segment_track and x[0].seed == segment_seed]
    if not seg and laps:
        log.warning("figures: no %s lap records for training seed %d; segment figure skipped",
                    segment_track, segment_seed)
    if seg:
        written += _segment_figures(seg, caps, out, suffix, segment_track, half_size, track_dir)
    for cap in caps:
        pooled: dict[str, list[Path]] = defaultdict(list)
        seen: set[tuple[str, str, int]] = set()
        for run, track_name, method, c, s, f in laps:
            if c == cap and (track_name, method, s) not in seen:  # a baseline counted once
                seen.add((track_name, method, s))
                pooled[method].append(f)
        n_tracks = len({x[1] for x in laps if x[3] == cap})
        seeds = sorted({x[4] for x in laps if x[3] == cap})
        p = evals_histograms(pooled, out / f"evals_hist_cap{cap}{suffix}.png", cap=cap,
                             title=f"evaluations per solve, cap {cap} ({n_tracks} tracks, "
                                   f"seeds {', '.join(map(str, seeds))})")
        if p is not None:
            written.append(p)
    return written


def tracking_overview(runs: Sequence[Any], out: Path, opts: Mapping) -> list[Path]:
    """The training / zero-shot track overview of the path-tracking runs."""
    from omegaconf import OmegaConf

    from torchrl_warmstart.problems.path_tracking.tracks.catalog import (TRAIN_TRACKS,
                                                                         ZERO_SHOT_TRACKS)

    cfg = runs[0].cfg
    tdir = opts.get("track_dir") or OmegaConf.select(cfg, "env.track_dir", default=None)
    train = list(OmegaConf.select(cfg, "env.train_tracks", default=None) or TRAIN_TRACKS)
    test = list(OmegaConf.select(cfg, "env.test_tracks", default=None) or ZERO_SHOT_TRACKS)
    p = track_overview(train, test, out / "tracks_overview.png", track_dir=tdir)
    return [] if p is None else [p]


def tracking_figures(runs: Sequence[Any], out: Path, suffix: str, opts: Mapping) -> list[Path]:
    """Segment paths and evaluations-per-solve histograms of path-tracking runs (``opts``:
    ``segment_track``, ``segment_seed``, ``half_size``, ``track_dir``)."""
    from omegaconf import OmegaConf

    tdir = opts.get("track_dir") or OmegaConf.select(runs[0].cfg, "env.track_dir", default=None)
    return _tracking_figures(runs, out, suffix, opts["segment_track"], opts["segment_seed"],
                             opts["half_size"], tdir)
