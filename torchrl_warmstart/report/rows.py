"""Per-episode rows of finished runs, tagged with their domain and split."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Iterable

from torchrl_warmstart.infra.config_files import config_dirs, load_group
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.scene_keys import upgrade_row
from torchrl_warmstart.problems.registry import DEFAULT_PROBLEM, get_problem_class

__all__ = ["collect_rows", "run_splits", "domain_of", "default_ablation", "learned_methods"]

log = get_logger(__name__)


def domain_of(row: dict, config: dict | None = None) -> str:
    """The problem an episode row belongs to: its run's ``env.name`` (what the registry
    resolves, a ``module:Class`` path included), else the row's ``problem`` entry, else the
    registry's default.

    Examples:
        >>> domain_of({"problem": "navigation"}), domain_of({}, {"env": {"name": "navigation"}})
        ('navigation', 'navigation')
    """
    return str(((config or {}).get("env") or {}).get("name") or row.get("problem")
               or DEFAULT_PROBLEM)


def _load_yaml(path: Path) -> dict:
    from omegaconf import OmegaConf

    try:
        return OmegaConf.to_container(OmegaConf.load(path), resolve=False) or {}
    except Exception as err:  # a corrupt config must not stop the report
        log.warning("cannot read %s: %s", path, err)
        return {}


def run_splits(domain: str, configs: Iterable[dict] = ()) -> tuple[list[str], list[str]]:
    """Training and zero-shot track / map names: from the runs' ``eval`` configs when they
    name them, else the domain's defaults in ``conf/env``."""
    for c in configs:
        ev = c.get("eval") or {}
        tr = ev.get("scenes") or ev.get("tracks")  # "tracks": runs before scenes=
        te = ev.get("zero_shot_scenes") or ev.get("zero_shot_tracks")
        if isinstance(tr, list) and isinstance(te, list):
            return [str(t) for t in tr], [str(t) for t in te]
    cls = get_problem_class(domain)
    try:
        env = load_group("env", cls.default_env_group)
        p = cls(env, load_group("solver", cls.default_solver_group))
        return p.scene_names("train"), p.scene_names("test")
    except Exception as err:  # noqa: BLE001 - a report must not fail on the defaults
        log.warning("default splits of %s unavailable: %s", domain, err)
        return [], []


def _defaults_choice(path: Path, group: str) -> str | None:
    """The option a config file's ``defaults`` list picks for ``group`` (plain or override)."""
    for item in _load_yaml(path).get("defaults") or []:
        if isinstance(item, dict):
            for k, v in item.items():
                if str(k).split()[-1].lstrip("/") == group:
                    return str(v)
    return None


def default_ablation(exp_name: str | None = None) -> str:
    """The ablation ``train`` runs by default for ``+exp=<exp_name>`` (its ``override
    /ablation``), else ``train.yaml``'s.

    Examples:
        >>> default_ablation("f1_cobyla"), default_ablation("smoke"), default_ablation()
        ('cost', 'full', 'full')
    """
    for d in config_dirs():
        f = d / "exp" / f"{exp_name}.yaml"
        if exp_name and f.is_file():
            choice = _defaults_choice(f, "ablation")
            if choice:
                return choice
            break
    for d in config_dirs():
        if (d / "train.yaml").is_file():
            return _defaults_choice(d / "train.yaml", "ablation") or "full"
    return "full"


def learned_methods(rows: Iterable[dict]) -> list[str]:
    """The methods of ``rows`` that are learned starts: a training run's (named after its
    ablation by :func:`collect_rows`), else ``learned`` (an ``evaluate`` run); the exps'
    default ablation first.

    Examples:
        >>> learned_methods([{"method": "zeros"}, {"method": "no_rl", "ablation": "no_rl"},
        ...                  {"method": "cost", "ablation": "cost", "exp": "f1_cobyla"}])
        ['cost', 'no_rl']
    """
    rows = list(rows)
    found = list(dict.fromkeys(r["method"] for r in rows if r.get("ablation")))
    if not found:
        return ["learned"] if any(r["method"] == "learned" for r in rows) else []
    defaults = {default_ablation(e) for e in {r.get("exp") for r in rows if r.get("ablation")}}
    return sorted(found, key=lambda m: (m not in defaults, found.index(m)))


def collect_rows(run_dirs: Iterable[str | Path]) -> tuple[list[dict], list[str]]:
    """Per-lap / per-episode rows from run directories (or their ``eval`` folders).

    A training run's learned warm start is renamed after its ablation (``full``,
    ``no_bc``, ...); baselines keep their names. Every row gets ``run_dir``, ``domain``
    and, where the run's config has them, ``exp`` and the run's ``config`` (under
    ``_config``, for the splits). Missing, unfinished or unreadable runs become notes.

    Examples:
        >>> rows, notes = collect_rows(["/nonexistent"])
        >>> rows, "no evaluation summary" in notes[0]
        ([], True)
    """
    rows, notes = [], []
    for d in map(Path, run_dirs):
        f = d / "eval" / "summary.json" if (d / "eval" / "summary.json").is_file() else d / "summary.json"
        if not f.is_file():
            notes.append(f"{d}: no evaluation summary (missing or unfinished run)")
            continue
        try:
            s = json.loads(f.read_text())
        except json.JSONDecodeError as err:
            notes.append(f"{f}: unreadable ({err})")
            continue
        if "runs" not in s:
            notes.append(f"{d}: summary without per-episode rows")
            continue
        cfg = _load_yaml(d / "config.yaml") if (d / "config.yaml").is_file() else {}
        ablation = (cfg.get("ablation") or {}).get("name")
        for r in s["runs"]:
            r = dict(upgrade_row(r))
            if r["method"] == "learned" and ablation:
                r["method"] = ablation
                r["ablation"] = ablation
            r["run_dir"] = str(d)
            r["domain"] = domain_of(r, cfg)
            r["exp"] = cfg.get("exp_name")
            r["_config"] = cfg
            rows.append(r)
    return rows, notes
