"""Training curves: the logged training scalars of several runs, one subplot per metric
(:func:`training_curves`), and the readers of scalar files and run labels behind them.

Examples:
    >>> from glob import glob
    >>> training_curves(sorted(glob("runs/f1_cobyla/*/seed*")), "/tmp/c.png")  # doctest: +SKIP
    PosixPath('/tmp/c.png')
"""
from __future__ import annotations

import math
import os
import re
from collections import defaultdict
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.plotting import _grid_figure, _rank, _save, method_color

__all__ = ["DEFAULT_TRAIN_METRICS", "training_curves"]

log = get_logger(__name__)

#: Training scalars plotted by :func:`training_curves` (those present in some run).
DEFAULT_TRAIN_METRICS = ("bc_val_loss", "reward", "n_evals", "solve_time_ms", "xte_abs",
                         "hit_rate", "goals_reached", "dagger_query_rate",
                         "imitation_fraction", "loss_actor", "loss_value")
_SEED_STYLES = ("-", "--", ":", "-.")


def _run_label(run_dir: Path) -> tuple[str, int | None, str]:
    """``(ablation, seed, exp_name)`` from ``config.yaml``, falling back to the directory names."""
    ablation, seed, exp = None, None, None
    cfg_file = run_dir / "config.yaml"
    if cfg_file.is_file():
        try:
            from omegaconf import OmegaConf

            cfg = OmegaConf.load(cfg_file)
            ablation = OmegaConf.select(cfg, "ablation.name", default=None)
            seed = OmegaConf.select(cfg, "seed", default=None)
            exp = OmegaConf.select(cfg, "exp_name", default=None)
        except Exception as err:  # a torn or invalid YAML file: fall back to the names
            log.warning("%s: unreadable (%s); labelling the run by its directory", cfg_file, err)
    if seed is None:
        found = re.fullmatch(r"seed(\d+)", run_dir.name)
        seed = int(found.group(1)) if found else None
    return (str(ablation) if ablation is not None else run_dir.name,
            int(seed) if seed is not None else None, str(exp) if exp is not None else "")


def training_curves(run_dirs: Sequence[str | os.PathLike], path: str | os.PathLike,
                    metrics: Sequence[str] | None = None, title: str = "",
                    max_cols: int = 3) -> Path | None:
    """Saves the training scalars of several runs: one subplot per metric, one line per run.

    Reads the ``train/<metric>`` columns of ``RUN/logs/<name>/dashboard.csv`` (or, for
    older runs, ``RUN/logs/<name>/scalars/train/<metric>.csv``); the step is the epoch for
    ``bc_*`` metrics and the collected frames otherwise. Lines are
    labelled ``<ablation> s<seed>`` from ``RUN/config.yaml``; the colour is the ablation's,
    the line style the seed's. A run without logs or a metric absent from every run is
    skipped (with a warning for the run).

    Args:
        run_dirs: training run directories.
        path: PNG to write.
        metrics: metric names, default :data:`DEFAULT_TRAIN_METRICS`.
        title: figure title.
        max_cols: subplots per row.

    Returns:
        The written path, or ``None`` when no run has any of the metrics.

    Examples:
        >>> from glob import glob
        >>> runs = sorted(glob("runs/f1_cobyla/*/seed*"))
        >>> training_curves(runs, "/tmp/curves.png")  # doctest: +SKIP
        PosixPath('/tmp/curves.png')
    """
    metrics = list(metrics or DEFAULT_TRAIN_METRICS)
    series: dict[str, list[tuple[str, int | None, np.ndarray]]] = defaultdict(list)
    from torchrl_warmstart.infra.dashboard import dashboard_names, read_dashboard

    for d in map(Path, run_dirs):
        names = set(dashboard_names(d / "logs", "train/"))
        if not names:
            log.warning("training curves: %s has no training scalars in logs/; skipped", d)
            continue
        ablation, seed, _ = _run_label(d)
        for m in metrics:
            if f"train/{m}" not in names:
                continue
            data = read_dashboard(d / "logs", f"train/{m}")  # last value of each step
            if len(data) == 0:
                continue
            series[m].append((ablation, seed, data))
    present = [m for m in metrics if series.get(m)]
    if not present:
        log.warning("training curves: none of %s found in %d run(s); %s not written",
                    metrics, len(run_dirs), path)
        return None
    fig, axes = _grid_figure(len(present), max_cols, (4.6, 3.3), extra_h=0.8)
    seeds = sorted({s for m in present for _, s, _ in series[m] if s is not None})
    style = {s: _SEED_STYLES[i % len(_SEED_STYLES)] for i, s in enumerate(seeds)}
    legend: dict[str, Any] = {}
    for ax, m in zip(axes, present):
        for ablation, seed, data in sorted(series[m], key=lambda x: (_rank(x[0]), x[1] or 0)):
            label = f"{ablation} s{seed}" if seed is not None else ablation
            (line,) = ax.plot(data[:, 0], data[:, 1], style.get(seed, "-"), lw=1.1, alpha=0.9,
                              color=method_color(ablation), label=label)
            legend.setdefault(label, line)
        ax.set_title(m, fontsize=10)
        ax.set_xlabel("epoch" if m.startswith("bc_") else "frames", fontsize=8)
        if m.endswith("loss") or m.startswith("bc_"):
            vals = np.concatenate([d[:, 1] for _, _, d in series[m]])
            if np.all(vals > 0):
                ax.set_yscale("log")
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    order = sorted(legend, key=lambda lab: (_rank(lab.split(" ")[0]), lab))
    # one legend column per ablation (matplotlib fills columns first), at most 8 columns
    n_abl = len({lab.split(" ")[0] for lab in order})
    ncol = n_abl if n_abl <= 8 and len(order) <= 8 * 4 else min(len(order), 8)
    leg_rows = math.ceil(len(order) / ncol)
    fig.legend([legend[k] for k in order], order, loc="lower center", fontsize=8, ncol=ncol,
               frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, min(0.4, (0.2 + 0.16 * leg_rows) / fig.get_figheight()), 1, 1))
    return _save(fig, path)
