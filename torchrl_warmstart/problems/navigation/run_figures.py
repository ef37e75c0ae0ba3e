"""The navigation figures of finished run directories (what ``report`` draws for them).

:func:`~torchrl_warmstart.report.figures.make_figures` finds :func:`navigation_figures`
through the problem's ``report_spec().figures``; the report package imports no domain. A run
directory holds ``config.yaml`` and ``eval/episodes/<map>/<method>_cap<K>_spawn<P>_seed<S>.csv``;
the learned records (``learned_*``) are named after the run's ablation.

Examples:
    >>> EPISODE_RE.fullmatch("learned_cap200_spawn1_seed0.csv")["spawn"]
    '1'
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Mapping, Sequence

from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.plotting import first_per_method, run_method
from torchrl_warmstart.problems.navigation.figures import nav_overview, nav_paths

__all__ = ["EPISODE_RE", "navigation_figures"]

log = get_logger(__name__)

#: the file name of one episode's records
EPISODE_RE = re.compile(r"(?P<method>.+)_cap(?P<cap>\d+)_spawn(?P<spawn>\d+)_seed(?P<seed>\d+)\.csv")


def _episodes(runs: Sequence[Any]) -> list[tuple]:
    eps = []
    for r in runs:
        for f in sorted((r.path / "eval" / "episodes").glob("*/*.csv")):
            m = EPISODE_RE.fullmatch(f.name)
            if m:
                eps.append((r, f.parent.name, run_method(r.ablation, m["method"]), int(m["cap"]),
                            int(m["spawn"]), int(m["seed"]), f))
    return eps


def navigation_figures(runs: Sequence[Any], out: Path, suffix: str, opts: Mapping) -> list[Path]:
    """Map figures with every method's path (``opts``: ``nav_spawn``, ``nav_seed``), and the
    maps overview, of navigation runs."""
    from omegaconf import OmegaConf

    spawn, seed = opts["nav_spawn"], opts["nav_seed"]
    written: list[Path] = []
    eps = _episodes(runs)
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
            chosen = first_per_method((x[2], x[6]) for x in sel if x[1] == name and x[3] == cap)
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
