"""Pretrained warm-start policies that ship with the project (``assets/policies/``).

Each pretrained policy is a directory ``assets/policies/<name>/`` holding

- ``policy.pt``: a checkpoint of :mod:`torchrl_warmstart.learning.checkpoint`
  (sha256-checked on load), the seed-0 policy of one experiment (its default ablation);
- ``card.json``: its model card: the problem (``env.name``) it was trained for, the run's
  config hash and full config, seed, package versions, the expert data it was cloned
  from, the training wall time and the evaluation it was shipped with.

Anywhere a checkpoint path is accepted (``warmstart.checkpoint=``, ``checkpoint=`` of
``evaluate`` / ``frontier``, ``python -m torchrl_warmstart.export``), ``pretrained:<name>``
names one of them instead::

    python -m torchrl_warmstart.evaluate warmstart=learned warmstart.checkpoint=pretrained:f1_cobyla

``python -m torchrl_warmstart.learning.pretrained list`` lists them;
``python -m torchrl_warmstart.learning.pretrained publish RUN_DIR NAME`` writes one from a
finished training run (what the maintainers did to make the shipped ones), and
``python -m torchrl_warmstart.learning.pretrained recard NAME EVAL_DIR --command "..."``
replaces a card's ``evaluation`` with an ``evaluate`` run's (re-measured whenever a default
changes; the earlier one is kept under ``earlier_evaluations`` with the rule it was measured
under). A card's ``evaluation`` names the solver config and stop rule of its rows and the
CPU they were measured on (counts are exact only on the same CPU signature).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.scene_keys import SCENE_COLUMN, upgrade_row
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.learning.shipped import (CARD_FILE, POLICY_FILE, PRETRAINED_PREFIX,
                                                is_pretrained, list_pretrained, pretrained_dir,
                                                pretrained_name, resolve_checkpoint)

__all__ = ["PRETRAINED_PREFIX", "pretrained_dir", "list_pretrained", "is_pretrained",
           "resolve_checkpoint", "pretrained_card", "check_publish_name", "publish_pretrained",
           "reference_input", "NEUTRAL_SOLVER_ADDITIONS", "card_solver",
           "card_evaluation", "recard", "CARD_ROW_KEYS", "build_parser", "main"]

log = get_logger(__name__)

#: solver keys added after some cards were measured, each with the value that is the solver
#: as it was before the key existed (bit-identical, tested where the key was added): a card
#: that lacks such a key was measured under that value
NEUTRAL_SOLVER_ADDITIONS: dict[str, dict[str, Any]] = {
    # AR(1) time-correlated perturbations; 0 draws white noise, the same numbers as before
    # (tests/mpc/test_mppi.py::test_time_correlated_noise_colours_the_same_white_draws)
    "mppi": {"noise_beta": 0.0},
}


def card_solver(card: Mapping[str, Any]) -> dict[str, Any]:
    """The solver config a card's rows were measured under, with the keys added since at
    their neutral values (:data:`NEUTRAL_SOLVER_ADDITIONS`): what to compare with today's
    solver group to know whether the card still holds.

    Examples:
        >>> card_solver({"evaluation": {"solver": {"name": "mppi", "num_samples": 200}}})
        {'name': 'mppi', 'num_samples': 200, 'noise_beta': 0.0}
    """
    solver = dict(card["evaluation"]["solver"])
    for key, value in NEUTRAL_SOLVER_ADDITIONS.get(str(solver.get("name")), {}).items():
        solver.setdefault(key, value)
    return solver


def pretrained_card(spec: str, root: str | os.PathLike | None = None) -> dict[str, Any]:
    """The model card (``card.json``) of a shipped policy (``name`` or ``pretrained:name``).

    Examples:
        >>> pretrained_card("pretrained:f1_cobyla")["problem"]
        'path_tracking'
    """
    root = Path(root) if root is not None else pretrained_dir()
    spec = spec if is_pretrained(spec) else PRETRAINED_PREFIX + spec
    card = root / pretrained_name(spec, root) / CARD_FILE
    if not card.is_file():
        raise ConfigError(f"pretrained policy {spec!r} has no {CARD_FILE} in {card.parent}")
    return _upgraded_card(json.loads(card.read_text()))


def _upgraded_card(card: dict[str, Any]) -> dict[str, Any]:
    """A card's evaluation rows with the scene under ``"scene"`` (cards written before
    2026-12-19 name it ``"track"``)."""
    for ev in [card.get("evaluation"), *(card.get("earlier_evaluations") or [])]:
        if isinstance(ev, dict) and isinstance(ev.get("rows"), list):
            ev["rows"] = [upgrade_row(r) if isinstance(r, dict) else r for r in ev["rows"]]
    return card


def _expert_data_description(run_dir: Path) -> dict[str, Any] | None:
    data = run_dir / "expert_data"
    manifest = data / "manifest.json"
    if not manifest.is_file():
        return None
    m = json.loads(manifest.read_text())
    cfg = m.get("config") or {}
    out = {"directory": data.resolve().name, "config_hash": m.get("config_hash"),
           "seed": m.get("seed"), "num_pairs": m.get("collected_pairs", m.get("num_pairs")),
           "scenes": cfg.get("scenes"), "expert": cfg.get("expert"),
           "warm_start": cfg.get("warm_start"), "per_scene": m.get("expert_stats")}
    timing = data / "collection_time.json"
    if timing.is_file():
        out["collection_time_s"] = json.loads(timing.read_text()).get("collection_time_s")
    return out


def _training_time(run_dir: Path) -> dict[str, float] | None:
    """The run's phase times (the dashboard's ``time/*`` scalars, last value of each), in s."""
    from torchrl_warmstart.infra.dashboard import dashboard_names, read_dashboard

    out = {}
    for name in dashboard_names(run_dir / "logs", "time/"):
        data = read_dashboard(run_dir / "logs", name)
        if len(data):
            out[name.split("/", 1)[1]] = float(data[-1, 1])
    return out or None


def _reference_io(cfg: dict[str, Any], policy_file: Path) -> dict[str, Any] | None:
    """A fixed observation (the env's first one on the first training scene, seed 0) and
    the policy's guess for it: what a loaded copy must reproduce."""
    import torch
    from tensordict import TensorDict

    from torchrl_warmstart.learning.checkpoint import load_policy
    from torchrl_warmstart.problems import make_problem

    if not cfg.get("env") or not cfg.get("solver"):
        return None
    problem = make_problem(cfg["env"], cfg["solver"], cfg.get("expert"))
    scene = problem.scene_names("train")[0]
    env = problem.make_env(problem.load_scenes([scene]), seed=0)
    obs = env.reset()["observation"].to(torch.float32)
    policy = load_policy(policy_file)
    with torch.no_grad():
        guess = policy(reference_input(policy, obs))["action"]
    return {"scene": scene, "seed": 0, "observation": obs.tolist(), "guess": guess.tolist()}


def reference_input(policy, observation):
    """The tensordict a card's reference guess is computed from: the observation and, for a
    residual policy (``policy.residual=true``, it corrects the previous plan), the all-zero
    previous solution of an episode's first step."""
    import torch
    from tensordict import TensorDict

    from torchrl_warmstart.mpc.warmstart import reads_previous

    td = TensorDict({"observation": observation}, [])
    net = getattr(policy, "module", policy)
    if reads_previous(net):
        td.set(("mpc", "solution"), torch.zeros(net.horizon, net.control_dim))
    return td


def _run_config(run_dir: Path) -> dict[str, Any]:
    from omegaconf import OmegaConf

    f = run_dir / "config.yaml"
    return OmegaConf.to_container(OmegaConf.load(f), resolve=False) if f.is_file() else {}


def check_publish_name(name: str, root: str | os.PathLike | None = None,
                       force: bool = False) -> Path:
    """The directory ``<root>/<name>`` a policy would be published to, if that is allowed.

    Raises:
        ConfigError: ``name`` is not a plain identifier (letters, digits, ``_``, not
            starting with a digit: no path separators, no ``..``, not empty), or a policy of
            that name exists and ``force`` is false.

    Examples:
        >>> check_publish_name("../escaped")
        Traceback (most recent call last):
        ...
        torchrl_warmstart.infra.errors.ConfigError: policy name '../escaped' is not a plain identifier ...
    """
    if not isinstance(name, str) or not name.isidentifier() or not name.isascii():
        raise ConfigError(f"policy name {name!r} is not a plain identifier (letters, digits and "
                          "_, not starting with a digit, e.g. f1_cobyla_v2); it becomes the "
                          f"directory <root>/<name> and the spec {PRETRAINED_PREFIX}<name>")
    dest = (Path(root) if root is not None else pretrained_dir()) / name
    if (dest / POLICY_FILE).exists() and not force:
        raise ConfigError(f"a pretrained policy {PRETRAINED_PREFIX}{name} already exists "
                          f"({dest}); pass --force (force=True) to replace it, or choose "
                          "another name")
    return dest


def publish_pretrained(run_dir: str | os.PathLike, name: str,
                       root: str | os.PathLike | None = None,
                       evaluation: dict[str, Any] | None = None, force: bool = False) -> Path:
    """Copies a finished run's ``policy.pt`` to ``<root>/<name>/`` with its model card.

    The card records the run's problem, config (and its hash), seed, versions, expert
    data, training time and, when given, the evaluation it ships with. Both files are
    written atomically; an existing policy of that name is replaced only with ``force``.

    Args:
        run_dir: a finished ``torchrl_warmstart.train`` run directory.
        name: the name it is loaded by (``pretrained:<name>``).
        root: where to write (default :func:`pretrained_dir`).
        evaluation: free-form results to record in the card (e.g. laps per track).
        force: replace an existing policy of that name.

    Raises:
        FileNotFoundError: ``run_dir`` has no ``policy.pt`` or ``meta.json`` (not finished).
        ConfigError: a name that is not a plain identifier, or an existing one without
            ``force`` (:func:`check_publish_name`); checked before anything is written.
    """
    from torchrl_warmstart.learning.checkpoint import load_checkpoint  # torch

    check_publish_name(name, root, force)
    run_dir = Path(run_dir)
    src, meta_file = run_dir / POLICY_FILE, run_dir / "meta.json"
    for f in (src, meta_file):
        if not f.is_file():
            raise FileNotFoundError(f"{f} is missing: {run_dir} is not a finished training "
                                    "run (python -m torchrl_warmstart.train ... writes it)")
    ckpt = load_checkpoint(src)  # verifies the checksum before it ships
    meta = json.loads(meta_file.read_text())
    cfg = _run_config(run_dir)
    run_state = run_dir / "run_state.json"
    card = {
        "name": name,
        "problem": (cfg.get("env") or {}).get("name"),
        "exp_name": cfg.get("exp_name"),
        "ablation": (cfg.get("ablation") or {}).get("name"),
        "seed": cfg.get("seed", meta.get("seed")),
        "architecture": ckpt["architecture"],
        "sha256": ckpt.get("sha256"),
        "config_hash": meta.get("config_hash"),
        "run_key": json.loads(run_state.read_text()).get("run_key") if run_state.is_file() else None,
        "versions": meta.get("versions"),
        "machine": meta.get("machine"),
        "trained_utc": meta.get("time_utc"),
        "training_time_s": _training_time(run_dir),
        "expert_data": _expert_data_description(run_dir),
        "config": cfg,
        "evaluation": evaluation,
        "usage": f"warmstart=learned warmstart.checkpoint={PRETRAINED_PREFIX}{name}",
    }
    card["reference"] = _reference_io(cfg, src)
    dest = Path(root) if root is not None else pretrained_dir()
    (dest / name).mkdir(parents=True, exist_ok=True)
    atomic_write(dest / name / POLICY_FILE, lambda p: shutil.copyfile(src, p))
    atomic_write(dest / name / CARD_FILE,
                 lambda p: p.write_text(json.dumps(card, indent=2, default=str) + "\n"))
    log.info("published %s as %s%s (%s)", src, PRETRAINED_PREFIX, name, dest / name)
    return dest / name


#: the entries of an ``evaluate`` aggregate row that a card keeps (4 decimals)
CARD_ROW_KEYS = (SCENE_COLUMN, "method", "cap", "episodes", "laps_completed", "goal_reached",
                 "hit_steps_mean", "steer_std", "time_to_goal_s_mean", "solve_time_ms_mean",
                 "policy_time_ms_mean", "n_evals_mean", "xte_abs_mean")


def card_evaluation(eval_dir: str | os.PathLike, command: str, note: str = "") -> dict[str, Any]:
    """A card's ``evaluation`` from an ``evaluate`` output directory (its ``summary.json``).

    Records the command, the solver config and its stop rule, ``max_steps``, the seeds,
    the machine and CPU signature, the date and one row per (scene, method, cap) of the
    aggregate (:data:`CARD_ROW_KEYS`, floats to 4 decimals).

    Examples:
        >>> import json, tempfile, pathlib
        >>> d = pathlib.Path(tempfile.mkdtemp())
        >>> _ = (d / "summary.json").write_text(json.dumps({
        ...     "config": {"solver": {"name": "cobyla", "stop": {"rule": "converge"}},
        ...                "seeds": [0], "max_steps": None},
        ...     "meta": {"time_utc": "2026-12-18T00:00:00+00:00", "machine": {}},
        ...     "aggregate": [{"scene": "IMS", "method": "learned", "cap": 100,
        ...                    "n_evals_mean": 20.123456, "seeds": 1}]}))
        >>> e = card_evaluation(d, "evaluate scenes=[IMS]")
        >>> e["rule"], e["rows"]
        ('converge', [{'scene': 'IMS', 'method': 'learned', 'cap': 100, 'n_evals_mean': 20.1235}])
    """
    summary = json.loads((Path(eval_dir) / "summary.json").read_text())
    cfg, meta = summary.get("config") or {}, summary.get("meta") or {}
    solver = cfg.get("solver") or {}
    rows = []
    for a in summary.get("aggregate") or []:
        rows.append({k: (round(a[k], 4) if isinstance(a[k], float) else a[k])
                     for k in CARD_ROW_KEYS if k in a and a[k] is not None})
    machine = meta.get("machine") or {}
    return {"command": command,
            "rule": (solver.get("stop") or {}).get("rule") or (
                f"none ({str(solver.get('name', 'the solver')).upper()}: a fixed number of "
                "samples per solve, solver.num_samples)" if "num_samples" in solver else None),
            "solver": solver, "max_steps": cfg.get("max_steps"), "seeds": cfg.get("seeds"),
            "date": str(meta.get("time_utc", ""))[:10],
            "machine": machine,
            "cpu": {k: machine.get(k) for k in ("cpu_model", "cpu_features")},
            "note": note or ("evaluations, laps, |xte| and hits are deterministic on one CPU "
                             "signature; ms are indicative (shared machine)"),
            "rows": rows}


def recard(name: str, eval_dir: str | os.PathLike, command: str, note: str = "",
           root: str | os.PathLike | None = None) -> Path:
    """Replaces the ``evaluation`` of pretrained policy ``name``'s card with
    :func:`card_evaluation` of ``eval_dir``; the earlier one goes to ``earlier_evaluations``
    (with the stop rule it was measured under, where the card knew it). Returns the card."""
    card = pretrained_card(name, root)
    root = Path(root) if root is not None else pretrained_dir()
    spec = name if is_pretrained(name) else PRETRAINED_PREFIX + name
    path = root / pretrained_name(spec, root) / CARD_FILE
    old = card.get("evaluation")
    if old:
        card.setdefault("earlier_evaluations", []).insert(0, old)
    card["evaluation"] = card_evaluation(eval_dir, command, note)
    atomic_write(path, lambda p: p.write_text(json.dumps(card, indent=2, default=str) + "\n"))
    log.info("%s: evaluation replaced from %s (rule %s)", path, eval_dir, card["evaluation"]["rule"])
    return path


def build_parser() -> argparse.ArgumentParser:
    """The command's arguments (light imports only: ``--help`` and ``list`` import no torch)."""
    parser = argparse.ArgumentParser(prog="python -m torchrl_warmstart.learning.pretrained",
                                     description="Pretrained warm-start policies.")
    sub = parser.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="the shipped policies and what they were trained for")
    pub = sub.add_parser("publish", help="ship a finished run's policy.pt with its card")
    pub.add_argument("run_dir")
    pub.add_argument("name")
    pub.add_argument("--root", default=None, help="default: assets/policies")
    pub.add_argument("--evaluation", default=None,
                     help="a JSON file of results to record in the card")
    pub.add_argument("--force", action="store_true",
                     help="replace an existing policy of that name")
    rec = sub.add_parser("recard", help="replace a card's evaluation with an evaluate run's")
    rec.add_argument("name")
    rec.add_argument("eval_dir", help="the evaluate output directory (its summary.json)")
    rec.add_argument("--command", required=True, help="the evaluate command that made it")
    rec.add_argument("--note", default="")
    rec.add_argument("--root", default=None, help="default: assets/policies")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``list`` the shipped policies or ``publish`` a run as one; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        if args.cmd == "list":
            for name in list_pretrained():
                card = pretrained_card(name)
                sys.stdout.write(f"{PRETRAINED_PREFIX}{name}: problem {card.get('problem')}, "
                                 f"{card.get('ablation')} seed {card.get('seed')}, config "
                                 f"{card.get('config_hash')}\n")
            return 0
        if args.cmd == "recard":
            sys.stdout.write(f"{recard(args.name, args.eval_dir, args.command, args.note, args.root)}\n")
            return 0
        evaluation = json.loads(Path(args.evaluation).read_text()) if args.evaluation else None
        out = publish_pretrained(args.run_dir, args.name, args.root, evaluation,
                                 force=args.force)
        sys.stdout.write(f"{out}\n")
        return 0
    except (ConfigError, FileNotFoundError, ValueError) as err:
        sys.stderr.write(f"error: {err}\n")
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
