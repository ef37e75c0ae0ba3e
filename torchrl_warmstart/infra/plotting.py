"""What every figure shares: the resolution, one colour, line style and order per warm
start (the palette: every figure of the package draws a method with :func:`method_color`
/ :func:`method_style`), tidy log-axis ticks, reading per-step record CSVs, and writing
a figure atomically.

matplotlib is imported lazily (Agg backend) by :func:`_plt`; :func:`_save` writes a PNG
atomically at :data:`DPI` and closes the figure.

Examples:
    >>> method_color("zeros"), _order(["full", "zeros", "zzz"])
    ('0.45', ['zeros', 'full', 'zzz'])
"""
from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence, Union

import numpy as np

from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger

__all__ = ["DPI", "METHOD_ORDER", "Records", "RecordSource", "method_color", "method_style",
           "log_ticks", "read_records", "run_method", "first_per_method"]

log = get_logger(__name__)

#: Resolution of every figure.
DPI = 130
#: Order (and legend order) of the warm starts; others follow alphabetically.
METHOD_ORDER = ("zeros", "previous", "no_bc", "no_rl", "no_dagger", "self_supervised", "full",
                "cost", "learned")
#: the palette: one colour per warm start (the learned start is blue whatever it is called
#: in an evaluation, ``learned``; a report names it by its ablation)
_COLORS = {"zeros": "0.45", "previous": "tab:orange", "no_bc": "tab:purple",
           "no_rl": "tab:green", "no_dagger": "tab:red", "self_supervised": "tab:olive",
           "full": "tab:blue", "cost": "tab:cyan", "learned": "tab:blue"}
#: line styles, so that overlapping paths stay apart in print and for colour-blind readers
_STYLES = {"zeros": ":", "previous": "--", "learned": "-", "full": "-", "cost": "-."}
_EXTRA_COLORS = ("tab:brown", "tab:pink", "gold", "navy", "teal", "darkred")

Records = Mapping[str, np.ndarray]
RecordSource = Union[str, os.PathLike, Records]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | os.PathLike) -> Path:
    plt = _plt()
    try:
        out = atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=DPI))
    finally:
        plt.close(fig)
    log.info("wrote %s", out)
    return out


def _rank(method: str) -> tuple[int, str]:
    order = {m: i for i, m in enumerate(METHOD_ORDER)}
    return order.get(method, len(order)), method


def _order(names: Iterable[str]) -> list[str]:
    return sorted(dict.fromkeys(names), key=_rank)


def method_color(method: str) -> str:
    """A fixed colour per warm start, so every figure uses the same one.

    Examples:
        >>> method_color("full"), method_color("zeros")
        ('tab:blue', '0.45')
    """
    if method in _COLORS:
        return _COLORS[method]
    return _EXTRA_COLORS[sum(map(ord, method)) % len(_EXTRA_COLORS)]


def method_style(method: str) -> dict:
    """Colour, line style and draw order of a method's line (:data:`METHOD_ORDER` on top).

    Examples:
        >>> method_style("previous")["color"], method_style("previous")["linestyle"]
        ('tab:orange', '--')
    """
    return {"color": method_color(method), "linestyle": _STYLES.get(method, "-"),
            "zorder": 3 + _rank(method)[0] * 0.01}


def log_ticks(ax, axis: str = "x") -> None:
    """Log-axis ticks at 1, 2, 5 x 10^k written as plain numbers, minor labels off: no
    overlapping ``3x10^-1 4x10^-1`` labels on an axis spanning less than a decade."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    target = ax.xaxis if axis == "x" else ax.yaxis
    target.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    target.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    target.set_minor_formatter(NullFormatter())


def run_method(ablation: str, raw: str) -> str:
    """The name a report gives the method of a record file: a training run's learned records
    (``learned_*``) are named after its ablation; baselines keep their names.

    Examples:
        >>> run_method("no_bc", "learned"), run_method("no_bc", "zeros")
        ('no_bc', 'zeros')
    """
    return ablation if raw == "learned" else raw


def first_per_method(items: Iterable[tuple[str, Any]]) -> dict[str, Any]:
    """``{method: value}`` of the first value seen for each method (a baseline that several
    runs evaluated counts once).

    Examples:
        >>> first_per_method([("zeros", 1), ("full", 2), ("zeros", 3)])
        {'zeros': 1, 'full': 2}
    """
    out: dict[str, Any] = {}
    for method, v in items:
        out.setdefault(method, v)
    return out


def read_records(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Reads a per-step record CSV (lap or episode) into ``{column: float array}``: the
    columns of a problem's :attr:`~torchrl_warmstart.problems.ProblemReporting.record_fields`
    (its reporting half's ``records``, as the evaluation writes them).

    Cells that are not numbers read as NaN.

    Raises:
        OSError: the file is missing or unreadable.
        ValueError: the file has no header row.

    Examples:
        >>> import tempfile, pathlib
        >>> p = pathlib.Path(tempfile.mkdtemp()) / "r.csv"
        >>> _ = p.write_text("step,x\\n0,1.5\\n1,2\\n")
        >>> read_records(p)["x"].tolist()
        [1.5, 2.0]
    """
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows or not rows[0]:
        raise ValueError(f"{path}: empty record file (no header row)")
    header = [h.strip() for h in rows[0]]

    def num(s: str) -> float:
        try:
            return float(s)
        except ValueError:
            return math.nan

    body = [r for r in rows[1:] if len(r) == len(header)]
    data = np.array([[num(c) for c in r] for r in body], dtype=np.float64).reshape(-1, len(header))
    return {h: data[:, i] for i, h in enumerate(header)}


def _records(src: RecordSource, what: str, need: Sequence[str] = ()) -> Records | None:
    """Records from a path or a mapping; ``None`` (with a warning) when unusable."""
    if isinstance(src, Mapping):
        rec = {k: np.asarray(v, dtype=np.float64) for k, v in src.items()}
    else:
        try:
            rec = read_records(src)
        except (OSError, ValueError) as err:
            log.warning("%s: skipped, records unreadable (%s)", what, err)
            return None
    missing = [k for k in need if k not in rec]
    if missing:
        log.warning("%s: skipped, records lack column(s) %s", what, missing)
        return None
    if need and len(rec[need[0]]) == 0:
        log.warning("%s: skipped, records are empty", what)
        return None
    return rec


def _grid(n: int, max_cols: int) -> tuple[int, int]:
    cols = max(1, min(max_cols, n))
    return int(math.ceil(n / cols)), cols


def _grid_figure(n: int, max_cols: int, cell: tuple[float, float], extra_h: float = 0.0):
    """A figure of ``n`` subplots in rows of at most ``max_cols``, each ``cell`` inches;
    returns ``(fig, axes)`` with the ``n`` used axes (the spare ones are switched off)."""
    rows, cols = _grid(n, max_cols)
    fig, axes = _plt().subplots(rows, cols, figsize=(cell[0] * cols, cell[1] * rows + extra_h),
                                squeeze=False)
    flat = list(axes.flat)
    for ax in flat[n:]:
        ax.axis("off")
    return fig, flat[:n]


def _save_xy_grid(fig, path: str | os.PathLike) -> Path:
    """Labels a grid of map-like subplots in metres, lays it out and saves it."""
    fig.supxlabel("x (m)", fontsize=9)
    fig.supylabel("y (m)", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)
