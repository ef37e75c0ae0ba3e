"""Fits the value head of the ``near_target`` stop rule on the TRAINING tracks.

Collects expert costs at states of closed-loop laps (a cap-100 MPC with the previous-solution
start under the ``cost`` rule), fits the quantile value head
(:mod:`torchrl_warmstart.problems.path_tracking.value`) and saves it.

Examples:
    python -m torchrl_warmstart.fit_value_head --out assets/value_heads/f1_cobyla.pt
    python -m torchrl_warmstart.fit_value_head --out head.pt --quantile 0.8 --data data.npz
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np
from omegaconf import OmegaConf

from torchrl_warmstart.config import load_group
from torchrl_warmstart.infra.config_checks import positive_int, probability
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.ownership import check_out_file
from torchrl_warmstart.problems.path_tracking.tracks.catalog import ZERO_SHOT_TRACKS

__all__ = ["build_parser", "main", "open_quantile"]


def _is_value_head(path: str | Path) -> bool:
    """Whether ``path`` holds a value head this command wrote (it may be replaced)."""
    if not Path(path).is_file():
        return False
    from torchrl_warmstart.problems.path_tracking.value import load_value_head

    try:
        load_value_head(path)
    except Exception:  # noqa: BLE001 - anything else is not ours
        return False
    return True


def build_parser() -> argparse.ArgumentParser:
    """The command's arguments (light imports only: ``--help`` imports no torch)."""
    ap = argparse.ArgumentParser(prog="python -m torchrl_warmstart.fit_value_head",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="where to write the value head (.pt)")
    ap.add_argument("--tracks", nargs="+", default=None,
                    help="TRAINING tracks only (never zero-shot ones; default: the value "
                         "head's training tracks)")
    ap.add_argument("--states", type=positive_int, default=500,
                    help="expert labels per track (>= 1)")
    ap.add_argument("--quantile", type=open_quantile, default=0.5,
                    help="the pinball loss's quantile, in (0, 1)")
    ap.add_argument("--hidden", type=positive_int, nargs="+", default=[64, 64])
    ap.add_argument("--epochs", type=positive_int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", default=None, help="reuse (or write) the collected data here (.npz)")
    ap.add_argument("--env-override", nargs="*", default=[], help="env key=value pairs")
    ap.add_argument("--force", action="store_true",
                    help="replace an existing --out file that is not a value head")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Collects expert costs on the training tracks, fits a value head, saves it.

    Every argument is checked before the first label is collected: a bad number is
    argparse's error (exit 2), a zero-shot or unknown track, an unreadable ``--data`` or a
    bad ``--env-override`` one ``error:`` line (exit 2).
    """
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.tracks is None:
        from torchrl_warmstart.problems.path_tracking.value import VALUE_TRACKS

        args.tracks = list(VALUE_TRACKS)
    try:  # never replace someone's file (a checkpoint, a config) with a value head
        check_out_file(args.out, "--out", args.force, "fit_value_head",
                       is_ours=_is_value_head(args.out))
    except ConfigError as err:
        ap.exit(2, f"error: {err}\n")
    try:
        return _run(args)
    except (ConfigError, FileNotFoundError) as err:  # a bad track, a missing track file
        print(f"error: {err}", file=sys.stderr)
        return 2


def open_quantile(text: str) -> float:
    """argparse ``type=``: a quantile strictly inside (0, 1) (the pinball loss's).

    Examples:
        >>> open_quantile("0.8")
        0.8
    """
    v = probability(text)
    if not 0.0 < v < 1.0:
        raise argparse.ArgumentTypeError(f"{text} must lie in (0, 1) (a quantile; 0 and 1 fit "
                                         "the smallest / largest cost, not a quantile)")
    return v


def _load_data(path: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        d = np.load(path)
        return np.asarray(d["obs"]), np.asarray(d["cost"])
    except Exception as err:  # noqa: BLE001 - truncated / foreign files fail in many ways
        raise ConfigError(f"--data {path} is unreadable ({type(err).__name__}: {err}); delete "
                          "it to collect the labels again, or pass another --data") from err


def _run(args: argparse.Namespace) -> int:
    from torchrl_warmstart.problems import make_problem  # torch, TorchRL: not for --help
    from torchrl_warmstart.problems.path_tracking.value import (collect_value_data,
                                                                fit_value_head, save_value_head)

    zero_shot = {t.lower() for t in ZERO_SHOT_TRACKS}
    bad = [t for t in args.tracks if t.lower() in zero_shot]
    if bad:
        raise ConfigError(f"--tracks {bad} are zero-shot tracks; fit the value head on training "
                          "tracks only (Zandvoort, Sochi, Hockenheim, generated_*)")
    t0 = time.perf_counter()
    if args.data and Path(args.data).is_file():
        obs, cost = _load_data(args.data)
    else:
        env_cfg = load_group("env", "f1tenth")
        for kv in args.env_override:
            k, sep, v = kv.partition("=")
            if not sep or k not in env_cfg:
                raise ConfigError(f"--env-override {kv!r} must be KEY=VALUE with an env key, one "
                                  f"of {sorted(env_cfg)}")
            try:
                env_cfg[k] = type(env_cfg[k])(v) if env_cfg.get(k) is not None else v
            except (TypeError, ValueError) as err:
                raise ConfigError(f"--env-override {kv!r}: {err}") from err
        problem = make_problem(env_cfg, load_group("solver", "cobyla"), load_group("expert", "cobyla"))
        problem.load_scenes(list(args.tracks))  # an unknown track: refused before any label
        cost_rule = OmegaConf.to_container(load_group("solver/stop", "cost"), resolve=True)
        obs, cost, names = collect_value_data(problem, args.tracks, args.states, seed=args.seed,
                                              stop_rule=cost_rule)
        if args.data:
            def w(tmp):
                with open(tmp, "wb") as fh:
                    np.savez(fh, obs=obs, cost=cost, tracks=np.asarray(names))
            atomic_write(args.data, w)
    try:
        head, report = fit_value_head(obs, cost, quantile=args.quantile, hidden=args.hidden,
                                      epochs=args.epochs, seed=args.seed)
    except ValueError as err:  # too few finite labels
        raise ConfigError(f"cannot fit the value head: {err} (more --states?)") from err
    report.update(tracks=list(args.tracks), n_labels=int(len(cost)),
                  cost_quantiles={str(q): float(np.quantile(cost, q)) for q in (0.25, 0.5, 0.75, 0.9)})
    save_value_head(head, args.out, report)
    print(report)
    print(f"({time.perf_counter() - t0:.0f} s) -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
