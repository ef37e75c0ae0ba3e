"""Run discovery and :func:`make_figures`: every figure that a list of run directories
allows (file names in :mod:`torchrl_warmstart.report.figures`).

A run directory holds ``config.yaml`` (its ``env.name`` names the problem) and the
problem's evaluation records. What to draw from them is the problem's: its
``report_spec()`` names an ``overview`` and a ``figures`` function (``"module:function"``,
e.g. :mod:`torchrl_warmstart.problems.path_tracking.run_figures`), called with the runs of
that problem; this module imports no domain.

Examples:
    >>> _resolve("torchrl_warmstart.infra.plotting:run_method")("cost", "learned")
    'cost'
"""
from __future__ import annotations

import importlib
import os
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from torchrl_warmstart.infra.logging import get_logger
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


def _resolve(path: str):
    """The function a report spec names as ``"module:function"``."""
    module, _, fn = path.partition(":")
    return getattr(importlib.import_module(module), fn)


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
    from torchrl_warmstart.problems import available_problems, get_problem_class
    from torchrl_warmstart.problems.registry import DEFAULT_PROBLEM

    env = OmegaConf.select(cfg, "env.name", default=None) or DEFAULT_PROBLEM
    try:  # a registered name, or a plug-in's module:Class path (imported here)
        get_problem_class(env)
    except Exception as err:  # noqa: BLE001 - any failure to find the problem skips the run
        log.warning("figures: %s: env.name is %r, not a problem (%s; registered: %s); skipped",
                    d, env, err, available_problems())
        return None
    ablation, seed, exp = _run_label(d)
    return _Run(d, env, ablation, seed, exp or d.parent.parent.name, cfg)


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
