"""``python -m torchrl_warmstart.train +exp=f1_cobyla``: the whole pipeline of the paper.

1. expert data (Algorithm 1): the expert MPC drives, (observation, solution) pairs are
   stored (shared between runs with the same data settings, resumable);
2. behaviour cloning (MSE) with a validation split;
3. DDPG fine-tuning with the gated DAgger loss (Algorithm 2);
4. evaluation: full laps on the training and zero-shot tracks.

The ablation group picks the variant (``full``, ``no_bc``, ``no_rl``, ``no_dagger``);
``-m ablation=full,no_bc,no_rl,no_dagger seed=0,1,2 hydra/launcher=joblib`` runs them all.
A run directory holds the resolved config, versions and seed, checkpoints, metrics and
the evaluation summary; ``resume=true`` continues an interrupted run from its last
checkpoint.
"""
from __future__ import annotations

if __name__ == "__main__":  # --help answers before the heavy imports (no torch for the help)
    from torchrl_warmstart.cli import exit_if_help

    exit_if_help("train")

import json
import logging
import math
import time
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from torchrl_warmstart.config import validate_structure
from torchrl_warmstart.infra.config_checks import check_output_location, check_train_values
from torchrl_warmstart.config.finetune_builders import (check_finetune_capabilities,
                                                      make_finetune_settings, run_finetune)
from torchrl_warmstart.mpc.warmstart import CLASSICAL
from torchrl_warmstart.evaluate import evaluate, validate_evaluation
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.infra.executors import check_executor
from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.locking import acquire_run_lock
from torchrl_warmstart.infra.loggers import (close_logger, log_hparams, log_metrics, log_summary,
                                             make_logger)
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.ownership import check_dir_owned, claim_scratch_dir, write_marker
from torchrl_warmstart.infra.run_dirs import (STATE_FILE, RunExistsError, accept_output_dir,
                                              cli_errors, refuse_line, report_output_dir,
                                              start_over)
from torchrl_warmstart.infra.run_info import config_hash, run_metadata
from torchrl_warmstart.infra.scene_keys import SCENE_COLUMN
from torchrl_warmstart.learning.bc import train_bc
from torchrl_warmstart.learning.checkpoint import load_policy, save_checkpoint
from torchrl_warmstart.learning.expert import (DATA_FORMAT_VERSION, collect_expert_data,
                                               expert_solver_key, load_expert_data,
                                               scene_digests)
from torchrl_warmstart.learning.policy import make_policy
from torchrl_warmstart.mpc.warmstart import ZerosWarmStart
from torchrl_warmstart.problems import Problem, make_problem

__all__ = ["run_training", "validate_config", "results_key", "main"]

log = get_logger(__name__)


# top-level keys that do not change a run's results: a finished run whose other keys match
# is not run again by resume=true
_RUN_KEY_IGNORED = frozenset({"resume", "overwrite", "fork", "progress_bar", "logger", "threads"})
#: nested keys that do not change results either: where and how fast the data is collected
_NESTED_IGNORED = ("data.n_workers", "data.executor", "data.ray_address", "data.slurm",
                   "data.lock_timeout_s")


def _flat(d: Any, prefix: str = "") -> dict:
    if isinstance(d, dict):
        out = {}
        for k, v in d.items():
            out.update(_flat(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: d}


def results_key(c: dict) -> tuple[str, dict]:
    """The hash of a config's results-relevant part, and that part flattened (``a.b`` keys)."""
    part = {k: v for k, v in c.items() if k not in _RUN_KEY_IGNORED}
    # the removed top-level `device` key (always "cpu") stays in the hash: older runs resume
    part.setdefault("device", "cpu")
    flat = {k: v for k, v in _flat(part).items()
            if not any(k == n or k.startswith(n + ".") for n in _NESTED_IGNORED)}
    return config_hash(flat), flat


def _int_at_least(c: dict, key: str, low: int) -> int:
    node: Any = c
    for part in key.split("."):
        node = node[part]
    try:
        value = int(node)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{key}={node!r} must be an integer >= {low}") from err
    if value < low or isinstance(node, bool):
        raise ConfigError(f"{key}={node!r} must be an integer >= {low}")
    return value


def validate_config(c: dict) -> Problem:
    """Fails fast, naming the key, on values that would only break an hour into the run.

    The generic groups are checked by their structured configs
    (:func:`~torchrl_warmstart.config.validate_structure`: unknown keys, types, ranges).

    Returns:
        The run's :class:`~torchrl_warmstart.problems.Problem` (which validated the
        ``env``, ``solver`` and ``expert`` groups and loaded every scene).
    """
    check_train_values(c)
    problem = make_problem(c["env"], c["solver"], c["expert"])
    problem.load_scenes(problem.scene_names("train") + problem.scene_names("test"))
    for k in ("data.num_pairs", "data.shard_size", "data.n_workers", "collector.frames_per_batch",
              "collector.total_frames", "collector.max_episode_steps", "collector.checkpoint_every",
              "buffer.batch_size", "buffer.capacity", "bc.epochs", "bc.batch_size"):
        _int_at_least(c, k, 1)
    problem.gate_threshold()
    try:
        check_executor(str(c["data"]["executor"]))
    except (ValueError, ImportError) as err:
        raise ConfigError(f"data.executor: {err}") from err
    # the evaluation after training: every scene, method and budget must exist before the work
    ev = c["eval"]
    from torchrl_warmstart.cli import resolve_scene_alias

    for key, split in (("scenes", "train"), ("zero_shot_scenes", "test")):
        # eval.tracks / eval.zero_shot_tracks: the deprecated names, with a warning
        names = resolve_scene_alias(ev, key, key.replace("scenes", "tracks"), where="eval.")
        ev[key] = problem.scene_names(split) if names is None else names
    for k in ("scenes", "zero_shot_scenes", "baselines"):
        if isinstance(ev.get(k), str):
            raise ConfigError(f"eval.{k}={ev[k]!r} must be a list, e.g. eval.{k}=[{ev[k]}]")
    for b in ev["baselines"] or []:
        if b not in CLASSICAL:  # the methods without a policy
            raise ConfigError(f"eval.baselines: unknown baseline {b!r}; choose from "
                              f"{list(CLASSICAL)}")
    try:
        validate_evaluation({"scenes": list(ev["scenes"]) + list(ev["zero_shot_scenes"]),
                             "methods": list(ev["baselines"] or []) or ["zeros"],
                             "caps": ev["caps"], "seeds": ev["seeds"],
                             "max_steps": ev["max_steps"]}, problem)
    except ConfigError as err:
        raise ConfigError(f"eval: {err}") from err
    # what fine-tuning asks of the problem (the plan cost of ablation=cost), tried now
    check_finetune_capabilities(c, problem)
    return problem


def _check_locations(c: dict, run_dir: Path) -> None:
    """The run directory and the expert data directory can take the run's files (before work).

    The sizes are floors, not estimates of the whole run: the expert data (~0.5 KiB per
    pair, when it is not collected yet), the replay buffer inside ``finetune_state.pt``
    (~1 KiB per transition) and 16 MiB for checkpoints, logs and records.
    """
    buffer = min(int(c["buffer"]["capacity"]), int(c["collector"]["total_frames"]))
    check_output_location(run_dir, "the run directory (hydra.run.dir)",
                          need_bytes=(16 << 20) + buffer * 1024)
    data = Path(str(c["data"]["dir"]))
    if not data.is_dir() or not any(data.iterdir()):
        check_output_location(data, "data.dir", need_bytes=int(c["data"]["num_pairs"]) * 512)


def _load_state(run_dir: Path) -> dict:
    p = run_dir / STATE_FILE
    if not p.is_file():
        return {}
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ConfigError(f"{p} is unreadable ({type(err).__name__}: {err}); the run directory "
                          "is damaged: pass overwrite=true to start over, or delete the file "
                          "to redo every phase") from err


def _save_state(run_dir: Path, state: dict) -> None:
    atomic_write(run_dir / STATE_FILE, lambda p: p.write_text(json.dumps(state, indent=2)))


def _data_dir(c: dict, problem: Problem) -> Path:
    names = problem.scene_names("train")
    key = {"env": c["env"], "solver": expert_solver_key(c["solver"]), "expert": c["expert"],
           "tracks": names, "scene_sha256": scene_digests(problem, names),  # content, not names
           "num_pairs": c["data"]["num_pairs"],
           "shard_size": c["data"]["shard_size"], "seed": c["data"]["seed"],
           "format": DATA_FORMAT_VERSION}
    return Path(c["data"]["dir"]) / f"{c['exp_name']}_{config_hash(key)}"


def _read_timing(timing: Path, data_dir: Path) -> dict:
    """The expert data's ``collection_time.json`` (the ``no_bc`` ablation's extra RL time)."""
    try:
        rec = json.loads(timing.read_text())
        float(rec["collection_time_s"])
        return rec
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ConfigError(f"{timing} is unreadable ({type(err).__name__}: {err}); the time the "
                          "expert data took cannot be re-measured once it is collected: delete "
                          f"{data_dir} to collect (and time) it again, or restore the file") from err


def _collect(c: dict, problem: Problem, run_dir: Path, state: dict) -> tuple[Path, float]:
    """Expert data; returns its directory and the wall time its collection took."""
    data_dir = _data_dir(c, problem)
    timing = data_dir / "collection_time.json"
    n_total = math.ceil(int(c["data"]["num_pairs"]) / int(c["data"]["shard_size"]))
    n_before = len(list(data_dir.glob("shard_*.pt"))) if data_dir.is_dir() else 0
    rec = _read_timing(timing, data_dir) if timing.is_file() else None  # damaged: refuse now
    t0 = time.time()
    d = c["data"]
    collect_expert_data(problem, problem.scene_names("train"),
                        num_pairs=int(d["num_pairs"]), out_dir=data_dir,
                        seed=int(d["seed"]), n_workers=int(d["n_workers"]),
                        executor=str(d["executor"]),
                        executor_options={"ray_address": d["ray_address"], "submitit": d["slurm"]},
                        lock_timeout_s=d["lock_timeout_s"],
                        shard_size=int(c["data"]["shard_size"]),
                        progress_bar=bool(c["progress_bar"]))
    spent = time.time() - t0
    if rec is None and timing.is_file():
        rec = _read_timing(timing, data_dir)
    if rec is None:
        # a resumed collection timed only its own shards: extrapolate to the whole set
        done_now = max(n_total - n_before, 1)
        rec = {"collection_time_s": spent * n_total / done_now,
               "measured_s": spent, "shards_timed": done_now, "shards_total": n_total}
        atomic_write(timing, lambda p: p.write_text(json.dumps(rec)))
    state["data"] = {"dir": str(data_dir), "collection_time_s": rec["collection_time_s"]}
    link = run_dir / "expert_data"
    if not link.exists() and not link.is_symlink():
        try:  # the run directory points at the (shared) dataset it trained on
            link.symlink_to(data_dir.resolve(), target_is_directory=True)
        except OSError:
            pass
    _save_state(run_dir, state)
    return data_dir, float(rec["collection_time_s"])


def _fit_normalizer_without_expert(problem: Problem, policy, seed: int, steps: int = 500) -> None:
    """``no_bc``: observation statistics from the fast MPC with zero guesses (no labels)."""
    env = problem.make_env(problem.load_scenes(problem.scene_names("train")), seed=seed,
                           random_start=True)
    obs = []
    with torch.no_grad():
        while sum(len(o) for o in obs) < steps:
            r = env.rollout(steps, ZerosWarmStart(*env.action_spec.shape[-2:]),
                            break_when_any_done=True)
            obs.append(r["observation"])
    policy.module.normalizer.fit(torch.cat(obs)[:steps])


def _open_run_dir(c: dict, run_dir: Path, forked_from: str | None,
                  on_accept: Any = None) -> tuple[dict, dict] | Path:
    """Takes the run directory: its lock, its state (resume / overwrite / fork) and its config.

    Nothing of the run is written before it is accepted (config valid, lock held, nothing
    relabelled); then ``on_accept(run_dir)`` runs (the entry point writes Hydra's record and
    starts the log file there).

    Returns:
        ``(state, meta)`` of the run to do here, or the run directory of a fork (the config
        changed and ``fork=true``) or of a finished run (``resume=true``) to return instead.
    """
    _check_locations(c, run_dir)
    # only a run directory a command of this package made is re-used or emptied
    check_dir_owned(run_dir, "train", "hydra.run.dir", overwrite=bool(c.get("overwrite")))
    acquire_run_lock(run_dir)  # a second process on this run directory is refused
    state = _load_state(run_dir)
    if state and not c.get("resume") and not c.get("overwrite"):
        raise RunExistsError(refuse_line(run_dir, f"a run ({STATE_FILE})"))
    run_key, flat = results_key(c)
    if state and c.get("resume"):
        old_flat = state.get("run_config")
        if state.get("run_key") not in (None, run_key):
            if old_flat is None:
                differ = ["(the saved config predates this check)"]
            else:
                differ = sorted(k for k in set(flat) | set(old_flat) if flat.get(k) != old_flat.get(k))
            if not c.get("fork"):
                raise ConfigError(
                    f"resume=true in {run_dir}, but the results-relevant config differs from the "
                    f"one the run was made with: {differ}. Resuming would relabel its results. "
                    "Restore those values, pass fork=true to start a new run (in "
                    f"{run_dir}-fork-<hash>) with the new config, or overwrite=true to discard it")
            fork_dir = run_dir.parent / f"{run_dir.name}-fork-{run_key[:8]}"
            log.info("config changed (%s): forking into a new run %s", ", ".join(differ), fork_dir)
            return fork_dir
    if c.get("overwrite"):  # nothing of the old run stays (its logs and dashboards included)
        state = {}
        start_over(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_marker(run_dir, "train")
    scratch = c["buffer"]["scratch_dir"]
    if scratch and c["ablation"]["rl"]:  # one run's replay buffer: a second run is refused now
        claim_scratch_dir(scratch, owner=str(run_dir))
    meta = run_metadata(c, seed=int(c["seed"]))
    if forked_from:
        meta["forked_from"] = forked_from
    state.update(run_key=run_key, run_config=flat)
    _save_state(run_dir, state)
    if c.get("resume") and state.get("eval_done") and (run_dir / "summary.json").is_file():
        log.info("run already finished with this config: %s (summary.json kept)", run_dir)
        return run_dir
    if on_accept is not None:
        on_accept(run_dir)
    atomic_write(run_dir / "config.yaml", lambda p: p.write_text(OmegaConf.to_yaml(c)))
    atomic_write(run_dir / "meta.json", lambda p: p.write_text(json.dumps(meta, indent=2)))
    return state, meta


def _behaviour_cloning(c: dict, problem: Problem, policy, run_dir: Path, state: dict,
                       meta: dict, timings: dict, log_fn) -> tuple[Any, float]:
    """Phase 1: expert data (Algorithm 1) and behaviour cloning; returns the policy and the
    expert data's collection time."""
    ab, seed = c["ablation"], int(c["seed"])
    collection_time = 0.0
    if ab["bc"] or ab["extra_rl_time_from_collection"]:
        t0 = time.time()
        data_dir, collection_time = _collect(c, problem, run_dir, state)
        timings["data_s"] = time.time() - t0
        timings["data_collection_s"] = collection_time  # logged with the totals, at the last frame
    bc_path = run_dir / "bc_policy.pt"
    if ab["bc"]:
        if state.get("bc_done") and bc_path.is_file():
            policy = load_policy(bc_path)
            log.info("BC already done: loaded %s", bc_path)
        else:
            t0 = time.time()
            data = load_expert_data(data_dir)
            if c["policy"]["residual"]:
                from torchrl_warmstart.learning.bc import previous_expert_plans

                data = previous_expert_plans(data)
            bc = c["bc"]
            metrics = train_bc(policy, data, epochs=int(bc["epochs"]),
                               batch_size=int(bc["batch_size"]), lr=float(bc["lr"]),
                               val_fraction=float(bc["val_fraction"]), seed=seed,
                               checkpoint_path=bc_path, log_fn=log_fn,
                               progress_bar=bool(c["progress_bar"]))
            timings["bc_s"] = time.time() - t0
            save_checkpoint(bc_path, policy, extra={"phase": "bc", "metrics": metrics,
                                                     "config_hash": meta["config_hash"]})
            state.update(bc_done=True, bc_metrics=metrics, timings=timings)
            _save_state(run_dir, state)
    elif not state.get("normalizer_fitted"):
        _fit_normalizer_without_expert(problem, policy, seed)
    return policy, collection_time


def _fine_tune(c: dict, problem: Problem, policy, run_dir: Path, state: dict, meta: dict,
               timings: dict, collection_time: float, log_fn):
    """Phase 2: DDPG + gated DAgger (Algorithm 2) on the run's ``problem`` (the one
    :func:`validate_config` built: not rebuilt); writes ``policy.pt``."""
    ab, seed = c["ablation"], int(c["seed"])
    policy.train()
    if ab["rl"]:
        if state.get("rl_done") and (run_dir / "policy.pt").is_file():
            return load_policy(run_dir / "policy.pt")
        t0 = time.time()
        extra = collection_time if ab["extra_rl_time_from_collection"] else 0.0
        ft = run_finetune(c, policy, run_dir, seed=seed, lambda_=float(c["loss"]["lambda_"]),
                          extra_time_s=extra, resume=bool(c["resume"]), log_fn=log_fn,
                          progress_bar=bool(c["progress_bar"]), problem=problem)
        timings["rl_s"] = time.time() - t0
        state.update(rl_done=True, rl_metrics=ft, timings=timings)
        save_checkpoint(run_dir / "policy.pt", policy,
                        extra={"phase": "rl", "metrics": ft, "config_hash": meta["config_hash"]})
        _save_state(run_dir, state)
    else:
        save_checkpoint(run_dir / "policy.pt", policy, extra={"phase": "bc",
                                                               "config_hash": meta["config_hash"]})
    return policy


#: ablations whose evaluation also drives the baselines (zeros, previous) by default
_BASELINE_ABLATIONS = ("full", "cost")


def _evaluate_run(c: dict, problem: Problem, run_dir: Path, log_fn, frame: int = 0) -> dict:
    """The evaluation on the training and zero-shot scenes (learned, and the baselines),
    logged at the run's last fine-tuning frame ``frame``."""
    ev, ab = c["eval"], c["ablation"]
    # the baselines come with the methods a default run trains (the paper's full, ours cost);
    # ablation.eval_baselines=true|false decides for any other
    with_baselines = ab["eval_baselines"] if ab["eval_baselines"] is not None \
        else ab["name"] in _BASELINE_ABLATIONS
    baselines = list(ev["baselines"] or []) if with_baselines else []
    eval_cfg = {"env": c["env"], "solver": c["solver"],
                "scenes": list(ev["scenes"]) + list(ev["zero_shot_scenes"]),
                "methods": ["learned", *baselines], "caps": list(ev["caps"]),
                "seeds": list(ev["seeds"]), "checkpoint": str(run_dir / "policy.pt"),
                "max_steps": ev["max_steps"], "n_jobs": 1,
                "progress_bar": bool(c["progress_bar"]), "save_records": True, "verdict": False}
    summary = evaluate(eval_cfg, run_dir / "eval", problem=problem)
    for a in summary["aggregate"]:
        split = "train" if a[SCENE_COLUMN] in ev["scenes"] else "zero_shot"
        prefix = f"eval/{split}/{a[SCENE_COLUMN]}/{a['method']}/cap{a['cap']}"
        log_fn({f"{prefix}/{k}": v for k, v in problem.eval_metrics(a).items()}, frame)
    return summary


def run_training(cfg: DictConfig | dict, run_dir: str | Path, forked_from: str | None = None,
                 on_accept: Any = None) -> dict:
    """Runs (or resumes) one training run in ``run_dir``; returns the final summary.

    Args:
        cfg: the composed train config (``conf/train.yaml`` + overrides).
        run_dir: the run directory (resolved config, state, checkpoints, logs, results).
        forked_from: the run this one was forked from (``fork=true``), recorded in its meta.
        on_accept: called with the run directory once the run is accepted, before anything
            of the run is written (see :func:`_open_run_dir`).
    """
    if not isinstance(cfg, DictConfig):  # a dict without solver / expert: the problem's own
        from torchrl_warmstart.config.builders import with_problem_groups

        cfg = with_problem_groups(cfg, ("solver", "expert"))
    c: dict[str, Any] = validate_structure(cfg)
    run_dir = Path(run_dir)
    problem = validate_config(c)
    try:
        make_finetune_settings(c["collector"], int(c["seed"]))
    except ValueError as err:
        raise ConfigError(str(err)) from err
    opened = _open_run_dir(c, run_dir, forked_from, on_accept)
    if isinstance(opened, Path) and opened != run_dir:  # the config changed: a new run beside
        forked = dict(c, fork=False, resume=bool((opened / STATE_FILE).is_file()))
        return run_training(forked, opened, forked_from=str(run_dir), on_accept=on_accept)
    if isinstance(opened, Path):  # finished before with this config
        return json.loads((run_dir / "summary.json").read_text())
    state, meta = opened
    seed = int(c["seed"])
    torch.manual_seed(seed)
    np.random.seed(seed)
    torch.set_num_threads(int(c["threads"]))
    ab = c["ablation"]
    logger = make_logger(c["logger"], run_dir / "logs", f"{c['exp_name']}_{ab['name']}_s{seed}",
                         config=c, fresh=bool(c.get("overwrite")) and not c.get("resume"))

    log_hparams(logger, c)

    def log_fn(metrics: dict, step: int) -> None:  # fine-tuning, evaluation, times: frames
        log_metrics(logger, metrics, step, axis="frames")

    def bc_log_fn(metrics: dict, epoch: int) -> None:  # behaviour cloning: its own epochs
        log_metrics(logger, metrics, epoch, axis="bc_epoch")

    try:
        return _train_logged(c, problem, run_dir, state, meta, logger, log_fn, bc_log_fn)
    finally:
        close_logger(logger)  # wandb: the run is finished even when training failed


def _train_logged(c: dict, problem: Problem, run_dir: Path, state: dict, meta: dict, logger,
                  log_fn, bc_log_fn) -> dict:
    """:func:`run_training` once its run directory and logger are set up."""
    seed, ab = int(c["seed"]), c["ablation"]
    t_run = time.time()
    timings = dict(state.get("timings", {}))
    probe = problem.make_env(problem.load_scenes(problem.scene_names("train")[:1]))
    policy = make_policy(probe.observation_spec["observation"].shape[-1],
                         probe.action_spec.shape[-2], probe.action_spec.space.high[0].clone(),
                         hidden=tuple(c["policy"]["hidden"]),
                         residual=bool(c["policy"]["residual"]))

    policy, collection_time = _behaviour_cloning(c, problem, policy, run_dir, state, meta,
                                                 timings, bc_log_fn)
    policy = _fine_tune(c, problem, policy, run_dir, state, meta, timings, collection_time,
                        log_fn)
    last_frame = int((state.get("rl_metrics") or {}).get("frames", 0))
    t0 = time.time()
    summary = _evaluate_run(c, problem, run_dir, log_fn, frame=last_frame)
    timings["eval_s"] = time.time() - t0

    timings["total_s"] = timings.get("total_s", 0.0) + time.time() - t_run
    log_fn({f"time/{k}": v for k, v in timings.items()}, last_frame)
    state.update(eval_done=True, timings=timings)
    _save_state(run_dir, state)
    result = {"run_dir": str(run_dir), "ablation": ab["name"], "seed": seed,
              "timings": timings, "meta": meta, "eval": summary["aggregate"],
              "bc": state.get("bc_metrics"), "rl": state.get("rl_metrics")}
    atomic_write(run_dir / "summary.json", lambda p: p.write_text(json.dumps(result, indent=2,
                                                                             default=str)))
    from torchrl_warmstart.report.verdict import write_verdict

    md = write_verdict(summary, problem, run_dir, run_dir=run_dir)  # table, summary.md, overview.png
    log_summary(logger, md, run_dir / "overview.png", last_frame)
    log.info("run finished in %.1f min: %s", timings["total_s"] / 60, run_dir)
    return result


def _run_dir_of(cfg: Any) -> str:
    from hydra.core.hydra_config import HydraConfig

    return HydraConfig.get().runtime.output_dir


@hydra.main(config_path="../conf", config_name="train", version_base="1.3")
@cli_errors(resume="continue it with the same command and resume=true (from its last "
                   "checkpoint)", where=_run_dir_of)
def main(cfg: DictConfig) -> None:
    """Hydra entry point."""
    from hydra.core.hydra_config import HydraConfig

    logging.getLogger("torchrl_warmstart").setLevel(logging.INFO)
    result = run_training(cfg, HydraConfig.get().runtime.output_dir,
                          on_accept=lambda d: accept_output_dir(d, cfg))
    report_output_dir(result["run_dir"], "run directory")


if __name__ == "__main__":
    main()
