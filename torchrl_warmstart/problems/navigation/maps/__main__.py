"""``python -m torchrl_warmstart.maps {generate,list,show NAME}``."""
from __future__ import annotations

import argparse
import logging
import sys

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The command's arguments (light imports only: ``--help`` imports no torch)."""
    parser = argparse.ArgumentParser(prog="python -m torchrl_warmstart.maps")
    sub = parser.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser("generate", help="write the train/test map sets (JSON + PNG)")
    g.add_argument("--dest", default=None, help="root directory (default: assets/maps)")
    g.add_argument("--no-plots", action="store_true", help="skip the PNG pictures")
    ls = sub.add_parser("list", help="list the shipped maps")
    ls.add_argument("--split", choices=("train", "test"), default=None)
    sh = sub.add_parser("show", help="summarize one map (and optionally draw it)")
    sh.add_argument("name", help="map name, e.g. straight_0 or test/curved_103, or the path "
                    "of a map file (.json)")
    sh.add_argument("--png", default=None, help="write a picture of the map to this file")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    args = build_parser().parse_args(argv)
    from torchrl_warmstart.problems.navigation.maps.generate import generate_map_sets
    from torchrl_warmstart.problems.navigation.maps.io import (MapFormatError, MapNotFoundError,
                                                               get_map, list_maps, maps_dir)

    logging.basicConfig(level=logging.INFO, format="%(message)s")
    out = sys.stdout
    if args.cmd == "generate":
        dest = args.dest or str(maps_dir())
        res = generate_map_sets(dest, plots=not args.no_plots)
        for split, paths in res.items():
            where = paths[0].parent if paths else dest
            out.write(f"{split}: {len(paths)} map(s) in {where}\n")
        return 0
    if args.cmd == "list":
        for split in ([args.split] if args.split else ["train", "test"]):
            for name in list_maps(split):
                out.write(f"{split:5s} {name}\n")
        return 0
    try:
        m = get_map(args.name)
    except (MapNotFoundError, MapFormatError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    out.write(f"{m.name}: {m.kind} road, {m.length:.1f} m long, half-width {m.half_width} m, "
              f"{m.num_obstacles} obstacles, {len(m.spawns)} spawns, goal at "
              f"{[round(v, 2) for v in m.goal_center.tolist()]} r={m.goal_radius} m, "
              f"source {m.source}\n")
    if args.png:
        from torchrl_warmstart.problems.navigation.maps.plot import plot_map

        out.write(f"picture -> {plot_map(m, args.png)}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
