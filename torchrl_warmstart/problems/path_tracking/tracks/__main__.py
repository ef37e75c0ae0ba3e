"""``python -m torchrl_warmstart.tracks {download,list,generate}``."""
from __future__ import annotations

import argparse
import logging
import sys

from torchrl_warmstart.problems.path_tracking.tracks.catalog import (F1TENTH_TRACKS,
                                                                     UPSTREAM_COMMIT, UPSTREAM_URL)

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The command's arguments (light imports only: ``--help`` loads no numba kernel)."""
    parser = argparse.ArgumentParser(prog="python -m torchrl_warmstart.tracks")
    sub = parser.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("download", help="fetch the F1TENTH tracks at the pinned commit")
    d.add_argument("names", nargs="*", help=f"tracks (default: all of {', '.join(F1TENTH_TRACKS)})")
    d.add_argument("--dest", default=None, help="target directory (default: user cache)")
    d.add_argument("--url", default=UPSTREAM_URL, help="URL template with {commit} and {track}")
    d.add_argument("--commit", default=UPSTREAM_COMMIT)
    d.add_argument("--force", action="store_true")
    ls = sub.add_parser("list", help="show the tracks that resolve, and from where")
    ls.add_argument("--track-dir", default=None)
    g = sub.add_parser("generate", help="write seeded generated tracks")
    g.add_argument("seeds", nargs="+", type=int)
    g.add_argument("--dest", default=None, help="target directory (default: assets/tracks)")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    args = build_parser().parse_args(argv)
    from torchrl_warmstart.problems.path_tracking.tracks.download import (TrackDownloadError,
                                                                          download_tracks)
    from torchrl_warmstart.problems.path_tracking.tracks.generate import generate_track
    from torchrl_warmstart.problems.path_tracking.tracks.io import save_track
    from torchrl_warmstart.problems.path_tracking.tracks.registry import (assets_track_dir,
                                                                          list_tracks,
                                                                          search_dirs)

    logging.basicConfig(level=logging.INFO, format="%(message)s")
    out = sys.stdout
    if args.cmd == "download":
        try:
            paths = download_tracks(args.names or None, dest=args.dest, url_template=args.url,
                                    commit=args.commit, force=args.force)
        except TrackDownloadError as err:
            print(f"error: {err}", file=sys.stderr)
            return 1
        out.write(f"{len(paths)} track(s) verified in {paths[0].parent if paths else args.dest}\n")
        return 0
    if args.cmd == "list":
        out.write("search order: " + " -> ".join(f"{p} ({o})" for p, o in search_dirs(args.track_dir)) + "\n")
        for loc in list_tracks(args.track_dir):
            where = f"{loc.path} [{loc.origin}]" if loc.path else "MISSING (run `python -m torchrl_warmstart.tracks download`)"
            out.write(f"{loc.name:16s} {where}\n")
        return 0
    dest = args.dest or str(assets_track_dir())
    for seed in args.seeds:
        t = generate_track(seed)
        p = save_track(t, f"{dest}/{t.name}_centerline.csv")
        out.write(f"{t.name}: {t.num_points} points, {t.length:.1f} m, min radius "
                  f"{t.curvature_radius().min():.2f} m -> {p}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
