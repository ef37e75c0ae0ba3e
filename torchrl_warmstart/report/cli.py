"""``python -m torchrl_warmstart.report RUN_DIR...``: tables (and figures) from finished runs.

Each argument is a run directory (training or evaluation run) or a folder above some
(every ``*/eval/summary.json`` under it is taken). Writes, into ``--out``:
``report.md`` (every table), ``report.json`` (tables, comparisons, notes and the runs'
config hashes, versions, seeds and machines), ``<domain>_cap<K>.csv`` per table, and the
figures of :mod:`torchrl_warmstart.report.figures` (``--no-figures`` to skip them). A
failed or partial run becomes a note in the report, never a crash; a path that does not
exist, or paths without any finished run, are refused before anything is written, and
``--out`` must be new, empty or an earlier report's (``--force`` to write elsewhere).

Example:
    python -m torchrl_warmstart.report runs/reproduce/default --out runs/reproduce/default/report
"""
from __future__ import annotations

import argparse
import csv
import io
import json
import logging
import sys
from pathlib import Path
from typing import Sequence

from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.run_info import run_metadata
from torchrl_warmstart.infra.scene_keys import SCENE_COLUMN

__all__ = ["main", "build_parser", "find_run_dirs", "build_report"]

log = get_logger(__name__)


def find_run_dirs(paths: Sequence[str | Path]) -> list[Path]:
    """Run directories named by ``paths``: each path itself when it holds an evaluation
    summary, else every run below it; a path with none is kept as it is (and becomes a
    note in :func:`~torchrl_warmstart.report.rows.collect_rows`)."""
    dirs = []
    for p in map(Path, paths):
        if (p / "eval" / "summary.json").is_file() or (p / "summary.json").is_file():
            dirs.append(p)
            continue
        found = sorted({f.parent.parent for f in p.rglob("eval/summary.json")}) if p.is_dir() else []
        if found:
            dirs.extend(found)
        else:
            dirs.append(p)  # collect_rows turns it into a note
    return dirs


def _run_meta(run_dirs: Sequence[Path]) -> list[dict]:
    out = []
    for d in run_dirs:
        f = d / "meta.json"
        if f.is_file():
            try:
                m = json.loads(f.read_text())
            except json.JSONDecodeError:
                continue
            out.append({"run_dir": str(d), **{k: m.get(k) for k in
                                               ("config_hash", "seed", "versions", "machine",
                                                "time_utc")}})
    return out


def _csv_text(table: list[dict], cols: Sequence[str]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(cols), extrasaction="ignore")
    w.writeheader()
    w.writerows(table)
    return buf.getvalue()


def build_report(run_dirs: Sequence[str | Path], out: str | Path, caps: Sequence[int] | None = None,
                 ours: str | None = None, figures: bool = True, force: bool = False,
                 require_runs: bool = False) -> dict:
    """Writes the report of ``run_dirs`` into ``out``; returns its JSON content.

    ``out`` must be new, empty or an earlier report's (``force``: any directory, written
    into but never emptied); it is locked against a second writer.

    Args:
        run_dirs: run directories, or folders above some.
        out: the report's directory.
        caps: the caps to tabulate (default: every one found).
        ours: the method the "compared with" rows are about; default: what the runs used,
            per domain (a training run's ablation, e.g. ``cost``; the experiment's default
            ablation first when the runs hold several; ``learned`` for ``evaluate`` runs).
        figures: also draw the figures.
        force: write into an ``out`` that is not a report's.
        require_runs: refuse (before writing) when no run has an evaluation summary,
            instead of a report of notes only.

    Raises:
        ConfigError: ``out`` is not a report's directory (without ``force``) or is in use;
            with ``require_runs``, no run was found.
    """
    from torchrl_warmstart.infra.errors import ConfigError
    from torchrl_warmstart.infra.ownership import take_output_dir
    from torchrl_warmstart.problems import get_problem_class  # torch: not for --help
    from torchrl_warmstart.report.rows import collect_rows, learned_methods, run_splits
    from torchrl_warmstart.report.tables import comparisons, markdown, spec_table

    dirs = find_run_dirs(run_dirs)
    rows, notes = collect_rows(dirs)
    if require_runs and not rows:
        why = notes[0] if notes else "no rows"
        raise ConfigError(f"no finished run in {', '.join(map(str, run_dirs))} ({why}); nothing "
                          "was written: name run directories (or folders above them) that hold "
                          "eval/summary.json")
    out = Path(out)
    take_output_dir(out, "report", "--out", force=force,
                    fix="choose another --out, or pass --force to write into it")
    md = io.StringIO()
    md.write("# Results\n")
    result: dict = {"notes": notes, "tables": {}, "comparisons": {},
                    "report_meta": run_metadata({"runs": [str(d) for d in dirs]}),
                    "runs": _run_meta(dirs)}
    for domain in sorted({r["domain"] for r in rows}):
        spec = get_problem_class(domain).report_spec()
        drows = [r for r in rows if r["domain"] == domain]
        title = spec.title
        spec_rows = spec_table(spec)
        train, test = run_splits(domain, [r["_config"] for r in drows])
        splits = tuple(zip(spec.split_names, (train, test)))
        for cap in (caps or sorted({r["cap"] for r in drows})):
            table = spec_rows(drows, cap, train, test)
            name = f"{spec.table_prefix}_cap{cap}"
            if not table:
                notes.append(f"{title}, cap {cap}: no episodes")
                continue
            cols = ["split", SCENE_COLUMN, "method", spec.done_column, "status", *spec.metrics]
            md.write(f"\n## {title}, {spec.cap_word} {cap}\n\n" + markdown(table, cols))
            me = ours or next(iter(learned_methods(r for r in drows if r["cap"] == cap)), None)
            comps = comparisons(drows, cap, me, splits, spec.compare_metrics) if me else []
            if comps:
                md.write(f"\nCompared with (ours = {me}; ratio = ours / baseline, lower is "
                         f"better; paired Wilcoxon over {spec.pair_word}):\n\n")
                md.write(markdown(comps, ["split", "baseline", "metric", "n", "ours_mean",
                                          "baseline_mean", "ratio", "improvement", "p", "stars"]))
            elif me is None:
                notes.append(f"{title}, cap {cap}: no learned start to compare")
            else:
                notes.append(f"{title}, cap {cap}: no '{me}' rows to compare")
            result["tables"][name] = table
            result["comparisons"][name] = comps
            atomic_write(out / f"{name}.csv", lambda p, t=_csv_text(table, cols): p.write_text(t))
    if figures:
        try:
            from torchrl_warmstart.report.figures import make_figures

            written = make_figures([Path(d) for d in dirs if Path(d).is_dir()], out / "figures")
            result["figures"] = [str(p) for p in written]
            if written:
                md.write("\n## Figures\n\n" + "".join(
                    f"![{Path(p).stem}](figures/{Path(p).name})\n" for p in written))
        except Exception as err:  # figures are a bonus: never lose the tables to them
            log.warning("figures failed: %s", err)
            notes.append(f"figures failed: {err}")
    if notes:
        md.write("\nNotes:\n\n" + "".join(f"- {n}\n" for n in notes))
    atomic_write(out / "report.md", lambda p: p.write_text(md.getvalue()))
    atomic_write(out / "report.json",
                 lambda p: p.write_text(json.dumps(result, indent=2, default=str)))
    result["markdown"] = md.getvalue()
    return result


def build_parser() -> argparse.ArgumentParser:
    """The command's arguments (light imports only: ``--help`` imports no torch)."""
    ap = argparse.ArgumentParser(prog="python -m torchrl_warmstart.report",
                                 description="Tables and figures from finished runs.")
    ap.add_argument("runs", nargs="+", help="run directories, or folders above them")
    ap.add_argument("--out", default="report", help="output directory (default: ./report)")
    ap.add_argument("--caps", type=int, nargs="+", default=None,
                    help="evaluation caps / MPPI sample counts (default: every one found)")
    ap.add_argument("--ours", default=None,
                    help="the method the comparison rows are about (default: the runs' own "
                         "ablation, e.g. cost; the experiment's default first)")
    ap.add_argument("--no-figures", action="store_true", help="tables only")
    ap.add_argument("--force", action="store_true",
                    help="write into an --out directory that is not an earlier report's")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    from torchrl_warmstart.infra.errors import ConfigError

    try:
        missing = [p for p in args.runs if not Path(p).exists()]
        if missing:
            raise ConfigError(f"{missing[0]} does not exist; nothing was written: name run "
                              "directories (or folders above them)")
        result = build_report(args.runs, args.out, caps=args.caps, ours=args.ours,
                              figures=not args.no_figures, force=args.force, require_runs=True)
    except ConfigError as err:
        sys.stderr.write(f"error: {err}\n")
        return 2
    sys.stdout.write(result["markdown"])
    return 0
