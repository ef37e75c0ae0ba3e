"""``python -m torchrl_warmstart.evaluate``: episodes of warm starts on any problem's scenes.

For every (scene, method, cap, seed) and each of the scene's starts (one lap of a track;
every spawn of a map) one episode is driven by the one runner
(:func:`torchrl_warmstart.problems.runner.run_episode`). A cap is the solver's budget: COBYLA's
evaluation cap, MPPI's sample count. Everything is validated before the first episode
(scene names, method names, caps, seeds, the checkpoint and its fit to the env), each
episode's result is written as soon as it finishes, and re-running the same command in
the same output directory skips the finished episodes (``resume``): an episode is keyed
by the config, the checkpoint's bytes and the scene's *content*
(:func:`~torchrl_warmstart.infra.scene_keys.scene_digest`), never by its name alone.

Writes into the output directory:

- ``<records_dir>/<scene id>/<method>_cap<cap>[_spawn<i>]_seed<seed>.csv``: per-step records
  (``laps/`` for path tracking, ``episodes/`` for navigation), and next to it a ``.json``
  with the episode's summary row; the scene id is the scene's name, or for a scene named
  by a path its stem and a hash (:func:`~torchrl_warmstart.infra.scene_keys.scene_id`:
  nothing is written outside the output directory);
- ``summary.json``: every row, aggregates per (scene, method, cap), the config, package
  versions and machine;
- the problem's figures (path tracking: driven paths and evaluations per solve).
"""
from __future__ import annotations

if __name__ == "__main__":  # --help answers before the heavy imports (no torch for the help)
    from torchrl_warmstart.cli import exit_if_help

    exit_if_help("evaluate")

import json
import logging
from pathlib import Path
from typing import Any, Mapping

import hydra
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.learning.pretrained import (is_pretrained, pretrained_card,
                                                   resolve_checkpoint)
from torchrl_warmstart.problems import (Episode, Problem, ProblemDefinition, ProblemReporting,
                                        make_problem)
from torchrl_warmstart.infra.run_info import config_hash, run_metadata
from torchrl_warmstart.problems.runner import run_episode
from torchrl_warmstart.infra.scene_keys import SCENE_COLUMN, scene_digest, scene_id, upgrade_row
from torchrl_warmstart.config.warmstarts import (WARMSTARTS, load_learned, make_warmstart,
                                                start_overrides)
from torchrl_warmstart.mpc.warmstart import LEARNED, check_warm_start
from torchrl_warmstart.infra.run_dirs import (accept_output_dir, cli_errors,
                                              command_output_dir, report_output_dir)

__all__ = ["evaluate", "validate_evaluation", "scene_names", "episode_stem", "portfolio_note",
           "main"]

log = get_logger(__name__)

#: what an episode's result depends on besides its own (scene, method, cap, seed, start)
_EPISODE_KEYS = ("env", "solver", "max_steps", "fast_inference")


def episode_stem(problem: ProblemReporting, method: str, cap: int, seed: int, start: int) -> str:
    """File stem of one episode's records: ``<method>_cap<cap>[_spawn<i>]_seed<seed>``.

    Examples:
        >>> from torchrl_warmstart.config import load_group
        >>> from torchrl_warmstart.problems import make_problem
        >>> p = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"))
        >>> episode_stem(p, "zeros", 100, 0, 0)
        'zeros_cap100_seed0'
    """
    extra = "".join(f"_{k}{v}" for k, v in problem.episode_meta(start).items())
    return f"{method}_cap{int(cap)}{extra}_seed{int(seed)}"


def _positive_ints(values: Any, key: str, example: str = "[100]") -> list[int]:
    if isinstance(values, (int, float)) and not isinstance(values, bool):
        raise ConfigError(f"{key}={values} must be a list, e.g. {key}=[{values}]")
    try:
        out = [int(v) for v in values]
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{key}={values!r} must be a list of integers") from err
    bad = [v for v in values if isinstance(v, bool) or float(v) != int(v)]
    if bad:  # int(1.5) == 1: a cap of 1.5 ran as cap 1
        raise ConfigError(f"{key}={list(values)!r}: {bad} not integers (a {key[:-1]} is a whole "
                          f"number; {bad[0]!r} would run as {int(bad[0])}); e.g. "
                          f"{key}={example}")
    if not out:
        raise ConfigError(f"{key} is empty; give at least one value, e.g. {key}={example}")
    return out


def scene_names(c: Mapping, problem: ProblemDefinition) -> list[str]:
    """The evaluation's scenes: ``scenes`` (``tracks``: its deprecated name), else the env
    group's test scenes.

    Raises:
        ConfigError: both keys set differently, a string instead of a list, or an empty list.
    """
    from torchrl_warmstart.cli import resolve_scene_alias

    key, names = "scenes", resolve_scene_alias(dict(c), "scenes", "tracks")
    if names is None:
        return problem.scene_names("test")
    if isinstance(names, str):
        raise ConfigError(f"{key}={names!r} must be a list of {problem.scene_word} names, "
                          f"e.g. {key}=[{names}]")
    if not names:
        raise ConfigError(f"{key} is empty; name at least one {problem.scene_word}")
    return [str(n) for n in names]


def validate_evaluation(c: Mapping, problem: ProblemDefinition):
    """Checks everything an evaluation needs before its first episode.

    Returns:
        ``(scenes by name, caps, seeds, learned policy or None)``.

    Raises:
        ConfigError: naming the key and the fix (unknown method, empty or non-list caps /
            seeds, a cap < 1, ``max_steps`` < 1, a missing checkpoint or one that does not
            fit the env's observation and action).
    """
    methods = list(c["methods"]) if not isinstance(c["methods"], str) else [c["methods"]]
    for m in methods:
        check_warm_start(m, WARMSTARTS, "methods")
        start_overrides(problem.solver_cfg.get("stop"), m)  # its per-start solver settings
    if not methods:
        raise ConfigError("methods is empty; e.g. methods=[zeros,previous]")
    caps = _positive_ints(c["caps"], "caps")
    if min(caps) < 1:
        raise ConfigError(f"caps={caps}: every cap (solver budget) must be >= 1")
    seeds = _positive_ints(c["seeds"], "seeds", example="[0]")
    if min(seeds) < 0:
        raise ConfigError(f"seeds={seeds} must be >= 0")
    ms = c.get("max_steps")
    if ms is not None and int(ms) < 1:
        raise ConfigError(f"max_steps={ms} must be >= 1 (or null: the env's own truncation)")
    names = scene_names(c, problem)
    scenes = dict(zip([str(n) for n in names], problem.load_scenes([str(n) for n in names])))
    learned = None
    if LEARNED in methods:
        if not c.get("checkpoint"):
            raise ConfigError("methods contains 'learned' but checkpoint is null; pass "
                              "checkpoint=PATH/TO/policy.pt")
        if is_pretrained(c["checkpoint"]):
            trained_for = pretrained_card(c["checkpoint"]).get("problem")
            if trained_for and trained_for != problem.name:
                raise ConfigError(
                    f"{c['checkpoint']} was trained for the {trained_for} problem, not "
                    f"{problem.name}; evaluate it with that problem's env and solver groups "
                    f"(e.g. env=nav solver=mppi for navigation), or pick the pretrained policy "
                    f"of {problem.name}")
        learned = load_learned(c["checkpoint"])
        probe = problem.make_env(list(scenes.values())[:1], seed=0, solver=problem.make_solver(budget=caps[0]))
        arch = learned.module.architecture()
        obs = probe.observation_spec["observation"].shape[-1]
        act = tuple(probe.action_spec.shape)
        if int(arch["obs_dim"]) != int(obs) or (int(arch["horizon"]), len(arch["action_high"])) != act:
            raise ConfigError(
                f"checkpoint {c['checkpoint']} does not fit the {problem.name} env: it maps "
                f"observation {arch['obs_dim']} -> guess ({arch['horizon']}, "
                f"{len(arch['action_high'])}), the env has observation {obs} and guess {act}; "
                f"use a checkpoint trained with env={problem.default_env_group} (this env), or "
                f"evaluate this one with the env it was trained with")
    return scenes, caps, seeds, learned


def portfolio_note(solver_cfg: Mapping[str, Any], methods: list[str]) -> str | None:
    """The line an evaluation with ``solver.portfolio`` prints and its summary carries.

    A portfolio wraps the solver of every method, so a ``zeros`` row is the best of zeros
    and the portfolio's other candidates, not the zeros start; without this note the rows
    read as the plain starts.

    Examples:
        >>> portfolio_note({"portfolio": ["guess", "previous"]}, ["zeros"])[:44]
        'solver.portfolio=[guess, previous] applies t'
        >>> portfolio_note({"portfolio": None}, ["zeros"]) is None
        True
    """
    cands = solver_cfg.get("portfolio")
    if not cands:
        return None
    cands = [str(x) for x in cands]
    rows = ", ".join(f"{m} = best of {'/'.join(dict.fromkeys([m if x == 'guess' else x for x in cands]))}"
                     for m in methods)
    return (f"solver.portfolio=[{', '.join(cands)}] applies to every method's solver: each row "
            f"is a portfolio start ({rows}), not the plain warm start it is named after; "
            "drop solver.portfolio for the plain starts")


def _write_records(path: Path, episode: Episode, fields) -> None:
    def w(tmp: Path) -> None:
        data = np.column_stack([np.asarray(episode.records[k], dtype=np.float64) for k in fields])
        np.savetxt(tmp, data, delimiter=",", header=",".join(fields), comments="", fmt="%.6g")

    atomic_write(path, w)


def _read_records(path: Path) -> dict[str, np.ndarray]:
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    header = path.read_text().split("\n", 1)[0].split(",")
    return {k: data[:, i] for i, k in enumerate(header)}


#: untimed steps each evaluation job drives before its first timed episode
WARMUP_STEPS = 3


def _job(c: dict, problem: Problem, scene_name: str, scene, method: str, cap: int, seed: int,
         learned, out: Path, key: str, digest: str = "") -> list[tuple[dict, Episode, int]]:
    solver = problem.make_solver(budget=int(cap), seed=int(seed), **start_overrides(
        problem.solver_cfg.get("stop"), method))
    env = problem.make_env([scene], seed=int(seed), solver=solver)
    # fast_inference: a learned policy through its numpy twin (same outputs, ~5x less time)
    policy = make_warmstart(method, solver.horizon, policy=learned,
                            control_dim=env.action_spec.shape[-1],
                            fast_inference=bool(c["fast_inference"]))
    results = []
    warmed = False
    for start in range(problem.num_starts(scene)):
        stem = episode_stem(problem, method, cap, seed, start)
        base = out / problem.records_dir / scene_id(scene_name) / stem
        row_file = base.with_suffix(".json")
        if row_file.is_file() and base.with_suffix(".csv").is_file():
            try:
                saved = json.loads(row_file.read_text())
            except json.JSONDecodeError:
                saved = {}
            if saved.get("eval_key") == key:
                ep = Episode(_read_records(base.with_suffix(".csv")), saved["_success"],
                             saved["_failure"], saved["_truncated"], upgrade_row(saved["meta"]))
                results.append((upgrade_row(saved["row"]), ep, start))
                continue
        meta = {SCENE_COLUMN: scene_name, "method": method, "cap": int(cap), "seed": int(seed),
                **problem.episode_meta(start)}
        if not warmed and WARMUP_STEPS > 0:
            # a few untimed steps first: the first solve of a process compiles kernels (move
            # blocking's wrapper, numba's dispatch), which would be charged to whichever
            # method runs first; the episode below is re-seeded, so its records are the same
            run_episode(problem, env, policy, int(seed), start=start, max_steps=WARMUP_STEPS)
            warmed = True
        ep = run_episode(problem, env, policy, int(seed), start=start, max_steps=c["max_steps"],
                         progress_bar=bool(c["progress_bar"]),
                         desc=f"{scene_name} {method} cap{cap} s{seed}", meta=meta)
        row = {**problem.summarize(ep), "problem": problem.name}
        if c["save_records"]:
            _write_records(base.with_suffix(".csv"), ep, problem.record_fields)
            atomic_write(row_file, lambda p, r=row, e=ep: p.write_text(json.dumps(
                {"eval_key": key, "scene_sha256": digest, "row": r, "meta": e.meta,
                 "_success": e.success,
                 "_failure": e.failure, "_truncated": e.truncated}, default=str)))
        results.append((row, ep, start))
    return results


def _indexed_job(i: int, *args: Any) -> tuple[int, list]:
    """:func:`_job` in a worker process, tagged with its index (results arrive unordered)."""
    torch.set_num_threads(1)
    return i, _job(*args)


def evaluate(cfg: DictConfig | Mapping[str, Any], output_dir: str | Path,
             problem: Problem | None = None, on_accept: Any = None) -> dict:
    """Runs every episode of the evaluation config and writes records, summary and figures.

    Args:
        cfg: ``env``, ``solver``, ``scenes`` (scene names; ``tracks``: deprecated; unset:
            the env group's test scenes), ``methods``, ``caps``,
            ``seeds``, ``checkpoint``, ``max_steps``, ``n_jobs``, ``progress_bar``,
            ``save_records``, ``fast_inference``.
        output_dir: where everything is written (finished episodes there are reused).
        problem: the problem (default: built from ``cfg.env`` / ``cfg.solver``).
        on_accept: called with ``output_dir`` once everything is validated and the
            directory is claimed (it holds no other evaluation's episodes), before any
            episode (the entry point writes Hydra's record there).

    Raises:
        ConfigError: a bad config (:func:`validate_evaluation`), an unknown key, an
            output directory that cannot be written, or one holding episodes of another
            checkpoint / config (pass ``overwrite=true`` or another ``output_dir``).

    Returns:
        The summary (``runs``, ``aggregate``, ``config``, ``meta``).

    Examples:
        >>> from torchrl_warmstart.config import load_group
        >>> cfg = {"env": load_group("env", "f1tenth"), "solver": load_group("solver", "cobyla"),
        ...        "scenes": ["generated_0"], "methods": ["zeros"], "caps": [20], "seeds": [0],
        ...        "max_steps": 5, "progress_bar": False}
        >>> import tempfile
        >>> evaluate(cfg, tempfile.mkdtemp())["aggregate"][0]["n_evals_mean"] <= 20
        True
    """
    from torchrl_warmstart.config.builders import with_problem_groups

    c = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    if problem is None:  # no solver group given: the env's problem's own (as env=X brings it)
        c = with_problem_groups(c)
    for k in ("env", "solver"):
        if hasattr(c[k], "keys") and not isinstance(c[k], dict):
            c[k] = OmegaConf.to_container(c[k], resolve=True) if isinstance(c[k], DictConfig) else dict(c[k])
    from torchrl_warmstart.infra.config_checks import (EVALUATE_EXTRA_DEFAULTS, EVALUATE_KEYS,
                                                 check_known_keys)
    from torchrl_warmstart.infra.config_files import command_defaults

    check_known_keys(c, EVALUATE_KEYS, "evaluate")
    # the keys a config built in Python leaves out: conf/evaluate.yaml's values
    c = {**command_defaults("evaluate"), **EVALUATE_EXTRA_DEFAULTS, **c}
    from torchrl_warmstart.cli import resolve_scene_alias

    resolve_scene_alias(c, "scenes", "tracks")  # the deprecated name, with a warning
    out = Path(output_dir)
    problem = problem or make_problem(c["env"], c["solver"])
    scenes, caps, seeds, learned = validate_evaluation(c, problem)
    methods = list(c["methods"])
    key_cfg = {k: c[k] for k in _EPISODE_KEYS}
    if learned is not None:  # a learned episode also depends on the checkpoint's bytes
        import hashlib

        key_cfg["checkpoint_sha256"] = hashlib.sha256(resolve_checkpoint(c["checkpoint"]).read_bytes()).hexdigest()
    keys = {LEARNED: config_hash(key_cfg)}
    key_cfg.pop("checkpoint_sha256", None)
    key = config_hash(key_cfg)
    jobs = [(t, m, cap, s) for t in scenes for cap in caps for m in methods for s in seeds]
    from torchrl_warmstart.infra.eval_dirs import claim_output_dir, episode_key

    digests = {t: scene_digest(scenes[t]) for t in scenes}  # the episodes' key: the content
    claim_output_dir(out, problem.records_dir, jobs, keys, key, bool(c["overwrite"]),
                     scene_digests=digests)
    portfolio = portfolio_note(problem.solver_cfg, methods)
    if portfolio:
        log.warning("%s", portfolio)
    if on_accept is not None:
        on_accept(out)
    log.info("evaluating %d job(s) on %s %s", len(jobs), problem.scene_word + "s",
             ", ".join(scenes))
    n_jobs = int(c["n_jobs"])
    if n_jobs > 1:  # worker processes that die with this one (kill -9 leaves no orphan)
        from torchrl_warmstart.infra.executors import LocalExecutor

        with LocalExecutor(min(n_jobs, len(jobs))) as ex:
            done = dict(ex.map_unordered(_indexed_job, [
                (i, c, problem, t, scenes[t], m, cap, s, learned, out,
                 episode_key(keys.get(m, key), digests[t]), digests[t])
                for i, (t, m, cap, s) in enumerate(jobs)]))
        results = [done[i] for i in range(len(jobs))]
    else:
        from tqdm.auto import tqdm

        results = [_job(c, problem, t, scenes[t], m, cap, s, learned, out,
                        episode_key(keys.get(m, key), digests[t]), digests[t])
                   for t, m, cap, s in tqdm(jobs, desc="episodes", unit="episode",
                                            disable=not c["progress_bar"])]
    rows, episodes = [], {}
    for job in results:
        for row, ep, start in job:
            rows.append(row)
            m = ep.meta
            episodes[(m[SCENE_COLUMN], m["method"], m["cap"], m["seed"], start)] = ep
    problem.episode_figures(episodes, scenes, methods, caps, seeds, out)
    summary = {"problem": problem.name, "runs": rows, "aggregate": problem.aggregate(rows),
               "config": c, "meta": run_metadata(c, seed=None)}
    if portfolio:  # every row's start is a portfolio: say so where the numbers are read
        summary["notes"] = [portfolio]
    atomic_write(out / "summary.json",
                 lambda p: p.write_text(json.dumps(summary, indent=2, default=str)))
    for a in summary["aggregate"]:
        log.info("%s", problem.log_line(a))
    if c["verdict"]:  # the table, summary.md and overview.png (train: its own)
        from torchrl_warmstart.report.verdict import write_verdict

        write_verdict(summary, problem, out)
    return summary


@hydra.main(config_path="../conf", config_name="evaluate", version_base="1.3")
@cli_errors(resume="rerun the same command (same output_dir) to continue: the finished "
                   "episodes are reused", where=command_output_dir)
def main(cfg: DictConfig) -> None:
    """Hydra entry point."""
    from torchrl_warmstart.infra.config_checks import check_threads

    logging.getLogger("torchrl_warmstart").setLevel(logging.INFO)
    torch.set_num_threads(check_threads(cfg["threads"]))
    out = command_output_dir(cfg)  # output_dir, else hydra.run.dir (a multirun: the job's)
    evaluate(cfg, out, on_accept=lambda d: accept_output_dir(d, cfg))
    report_output_dir(out)


if __name__ == "__main__":
    main()
