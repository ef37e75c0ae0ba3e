"""Run discovery and :func:`make_figures`: every figure that a list of run directories
allows (file names in :mod:`torchrl_warmstart.report.figures`).

A run directory holds ``config.yaml`` and ``eval/laps/<track>/<method>_cap<K>_seed<S>.csv``
(path tracking) or ``eval/episodes/<map>/<method>_cap<K>_spawn<P>_seed<S>.csv``
(navigation); the learned records (``learned_*``) are named after the run's ablation.
The figure functions are looked up in this module's namespace when called.

Examples:
    >>> _LAP_RE.fullmatch("learned_cap100_seed0.csv")["cap"]
    '100'
"""
from __future__ import annotations

import os
import re
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.plotting import _records
from torchrl_warmstart.problems.navigation.figures import nav_overview, nav_paths
from torchrl_warmstart.problems.path_tracking.figures import (evals_histograms, segment_paths,
                                                              track_overview)
from torchrl_warmstart.problems.path_tracking.tracks.track import Track
from torchrl_warmstart.report.figures.training import _run_label, training_curves

__all__ = ["make_figures"]

log = get_logger(__name__)


@dataclass
class _Run:
    path: Path
    env: str
    ablation: str
    seed: int | None
    exp: str
    cfg: Any


_LAP_RE = re.compile(r"(?P<method>.+)_cap(?P<cap>\d+)_seed(?P<seed>\d+)\.csv")
_EP_RE = re.compile(r"(?P<method>.+)_cap(?P<cap>\d+)_spawn(?P<spawn>\d+)_seed(?P<seed>\d+)\.csv")


def _load_run(d: Path) -> _Run | None:
    cfg_file = d / "config.yaml"
    if not cfg_file.is_file():
        log.warning("figures: %s has no config.yaml (missing or unfinished run); skipped", d)
        return None
    try:
        from omegaconf import OmegaConf

        cfg = OmegaConf.load(cfg_file)
    except Exception as err:  # an invalid YAML file: report and skip the run
        log.warning("figures: %s unreadable (%s); skipped", cfg_file, err)
        return None
    from torchrl_warmstart.problems import available_problems
    from torchrl_warmstart.problems.registry import DEFAULT_PROBLEM

    env = OmegaConf.select(cfg, "env.name", default=None) or DEFAULT_PROBLEM
    if env not in available_problems():
        log.warning("figures: %s: env.name is %r, not a registered problem %s; skipped", d, env,
                    available_problems())
        return None
    ablation, seed, exp = _run_label(d)
    return _Run(d, env, ablation, seed, exp or d.parent.parent.name, cfg)


def _method(run: _Run, raw: str) -> str:
    return run.ablation if raw == "learned" else raw


def _lap_files(run: _Run) -> list[tuple[str, str, int, int, Path]]:
    """``(track, method, cap, eval seed, file)`` of a path-tracking run's lap records."""
    out = []
    for f in sorted((run.path / "eval" / "laps").glob("*/*.csv")):
        m = _LAP_RE.fullmatch(f.name)
        if m:
            out.append((f.parent.name, _method(run, m["method"]), int(m["cap"]), int(m["seed"]), f))
    return out


def _failed_laps(run: _Run) -> set[tuple[str, str, int, int]]:
    """``(track, method, cap, seed)`` of the laps ``eval/summary.json`` reports not completed."""
    import json

    f = run.path / "eval" / "summary.json"
    if not f.is_file():
        return set()
    try:
        rows = json.loads(f.read_text()).get("runs", [])
    except (OSError, ValueError) as err:
        log.warning("figures: %s unreadable (%s); failed laps not marked", f, err)
        return set()
    return {(r["track"], _method(run, r["method"]), int(r["cap"]), int(r["seed"])) for r in rows
            if not r.get("completed", r.get("lap_completed", True))}


def _first_per_method(items: Iterable[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for method, v in items:
        out.setdefault(method, v)
    return out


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


def _tracking_figures(runs: list[_Run], out: Path, suffix: str, segment_track: str,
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
        from torchrl_warmstart.problems.path_tracking.tracks.registry import get_track

        try:
            track = get_track(segment_track, track_dir)
        except (OSError, ValueError) as err:
            log.warning("figures: segment figure skipped, track %s not loaded (%s)",
                        segment_track, err)
            track = None
        failed = set().union(*(_failed_laps(r) for r in {id(x[0]): x[0] for x in seg}.values()))
        for cap in caps if track is not None else ():
            at = [x for x in seg if x[3] == cap]
            if not at:
                continue
            s0 = min(x[4] for x in at)
            chosen = _first_per_method((x[2], x[5]) for x in at if x[4] == s0)
            fails = [m for m in chosen if (segment_track, m, cap, s0) in failed]
            name = f"{segment_track.lower()}_segment_cap{cap}{suffix}.png"
            s_max = _driven_arc(chosen, track, half_size)
            where = "tightest corner" if s_max is None else f"tightest corner of the first {s_max:.0f} m"
            p = segment_paths(chosen, track, out / name,
                              half_size=half_size, failed=fails, s_max=s_max,
                              title=f"{segment_track}: {where}, cap {cap}, seed {s0}")
            written.append(p)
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


def _resolve(path: str):
    module, _, fn = path.partition(":")
    import importlib

    return getattr(importlib.import_module(module), fn)


def tracking_overview(runs: list[_Run], out: Path, opts: Mapping) -> list[Path]:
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


def tracking_figures(runs: list[_Run], out: Path, suffix: str, opts: Mapping) -> list[Path]:
    """Segment paths and evaluations-per-solve histograms of path-tracking runs."""
    from omegaconf import OmegaConf

    tdir = opts.get("track_dir") or OmegaConf.select(runs[0].cfg, "env.track_dir", default=None)
    return _tracking_figures(runs, out, suffix, opts["segment_track"], opts["segment_seed"],
                             opts["half_size"], tdir)


def navigation_figures(runs: list[_Run], out: Path, suffix: str, opts: Mapping) -> list[Path]:
    """Map figures with every method's path, and the maps overview, of navigation runs."""
    return _nav_figures(runs, out, suffix, opts["nav_spawn"], opts["nav_seed"])


def _nav_figures(runs: list[_Run], out: Path, suffix: str, spawn: int, seed: int) -> list[Path]:
    from omegaconf import OmegaConf

    written: list[Path] = []
    eps = []
    for r in runs:
        for f in sorted((r.path / "eval" / "episodes").glob("*/*.csv")):
            m = _EP_RE.fullmatch(f.name)
            if m:
                eps.append((r, f.parent.name, _method(r, m["method"]), int(m["cap"]),
                            int(m["spawn"]), int(m["seed"]), f))
    if not eps:
        log.warning("figures: no episode records under %s",
                    ", ".join(f"{r.path}/eval/episodes" for r in runs))
    root = next((OmegaConf.select(r.cfg, "env.map_dir", default=None) for r in runs), None)
    sel = [x for x in eps if x[0].seed == seed and x[4] == spawn and x[5] == seed]
    if eps and not sel:
        log.warning("figures: no navigation episodes for seed %d spawn %d; map figures skipped",
                    seed, spawn)
    caps = sorted({x[3] for x in sel})
    for name in sorted({x[1] for x in sel}):
        for cap in caps:
            chosen = _first_per_method((x[2], x[6]) for x in sel if x[1] == name and x[3] == cap)
            if not chosen:
                continue
            fname = f"nav_{name}{'' if len(caps) == 1 else f'_cap{cap}'}{suffix}.png"
            try:
                written.append(nav_paths(name, chosen, out / fname, map_root=root,
                                         title=f"{name}: spawn {spawn}, seed {seed}, cap {cap}"))
            except (OSError, ValueError) as err:
                log.warning("figures: %s skipped (%s)", fname, err)
    names, splits = [], {}
    for r in runs:
        for split, key in (("train", "env.train_maps"), ("test", "env.test_maps")):
            for n in OmegaConf.select(r.cfg, key, default=None) or []:
                if n not in splits:
                    names.append(n)
                    splits[n] = split
    if names:
        p = nav_overview(names, out / f"nav_maps_overview{suffix}.png", map_root=root,
                         splits=splits)
        if p is not None:
            written.append(p)
    return written


def make_figures(run_dirs: Sequence[str | os.PathLike], out_dir: str | os.PathLike, *,
                 segment_track: str = "Nuerburgring", segment_seed: int = 0,
                 half_size: float = 10.0, nav_spawn: int = 0, nav_seed: int = 0,
                 track_dir: str | os.PathLike | None = None) -> list[Path]:
    """Writes every figure the given run directories allow into ``out_dir``.

    Each run directory holds ``config.yaml`` (``env.name`` ``path_tracking`` or
    ``navigation``, ``ablation.name``, ``seed``, ``exp_name``) and ``eval/laps/<track>/``
    or ``eval/episodes/<map>/`` records; see the module docstring for the file names.
    Records named ``learned_*`` are named after the run's ablation. Anything missing is
    logged as a warning and skipped; nothing raises for a missing run or record.

    Args:
        run_dirs: training (or evaluation) run directories.
        out_dir: directory for the PNGs (created).
        segment_track: track of the segment figure.
        segment_seed: training seed of the runs whose laps the segment figure shows.
        half_size: half-size (m) of the segment box around the tightest corner.
        nav_spawn: spawn of the navigation path figures.
        nav_seed: training and evaluation seed of the navigation path figures.
        track_dir: extra directory searched for track files (default: the runs'
            ``env.track_dir``, then the usual search path).

    Returns:
        The written PNG paths.

    Examples:
        >>> from glob import glob
        >>> make_figures(sorted(glob("runs/f1_cobyla/*/seed*")), "/tmp/figs")  # doctest: +SKIP
        [PosixPath('/tmp/figs/tracks_overview.png'), ...]
    """
    out = Path(out_dir)
    runs = [r for r in (_load_run(Path(d)) for d in run_dirs) if r is not None]
    if not runs:
        log.warning("figures: no usable run among %d director(ies); nothing written", len(run_dirs))
        return []
    written: list[Path] = []
    opts = {"segment_track": segment_track, "segment_seed": segment_seed, "half_size": half_size,
            "nav_spawn": nav_spawn, "nav_seed": nav_seed, "track_dir": track_dir}
    from torchrl_warmstart.problems import get_problem_class

    specs = {env: get_problem_class(env).report_spec() for env in {r.env for r in runs}}
    for env, spec in sorted(specs.items()):
        if spec is not None and spec.overview is not None:
            written += _resolve(spec.overview)([r for r in runs if r.env == env], out, opts)
    by_exp: dict[tuple[str, str], list[_Run]] = defaultdict(list)
    for r in runs:
        by_exp[(r.env, r.exp)].append(r)
    multi = {env: len({e for v, e in by_exp if v == env}) > 1 for env, _ in by_exp}
    for (env, exp), group in by_exp.items():
        suffix = f"_{exp}" if multi[env] else ""
        spec = specs[env]
        if spec is not None and spec.figures is not None:
            written += _resolve(spec.figures)(group, out, suffix, opts)
        p = training_curves([r.path for r in group], out / f"training_curves_{exp}.png",
                            title=f"training curves: {exp}")
        if p is not None:
            written.append(p)
    log.info("figures: wrote %d file(s) into %s", len(written), out)
    return written
