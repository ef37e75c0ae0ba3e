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

from torchrl_warmstart._logging import atomic_write, get_logger
from torchrl_warmstart.builders import (ConfigError, is_navigation, make_env, make_expert_solver,
                                        make_scenes, make_solver, scene_names)
from torchrl_warmstart.loggers import LOGGER_BACKENDS, log_metrics, make_logger
from torchrl_warmstart.run_info import config_hash, run_metadata

__all__ = ["run_training", "validate_config", "main"]

log = get_logger(__name__)
STATE_FILE = "run_state.json"


# top-level keys that do not change a run's results: a finished run whose other keys match
# is not run again by resume=true
_RUN_KEY_IGNORED = frozenset({"resume", "overwrite", "progress_bar", "logger", "threads"})


def validate_config(c: dict) -> None:
    """Fails fast, naming the key, on values that would only break an hour into the run."""
    ab = c["ablation"]
    for k in ("name", "bc", "rl", "lambda_", "extra_rl_time_from_collection"):
        if k not in ab:
            raise ConfigError(f"ablation.{k} is missing; use one of conf/ablation/*.yaml")
    if not 0.0 <= float(ab["lambda_"]) <= 1.0:
        raise ConfigError(f"ablation.lambda_={ab['lambda_']} must lie in [0, 1]")
    if not ab["bc"] and not ab["rl"]:
        raise ConfigError("ablation with bc=false and rl=false trains nothing")
    if c["logger"].get("backend") not in LOGGER_BACKENDS:
        raise ConfigError(f"logger.backend={c['logger'].get('backend')!r}; choose one of "
                          f"{LOGGER_BACKENDS}")
    make_solver(c["solver"], c["env"])
    make_expert_solver(c["solver"], c["env"], c["expert"])
    make_scenes(scene_names(c["env"], "train") + scene_names(c["env"], "test"), c["env"])
    for k in ("num_pairs", "shard_size", "n_workers"):
        if int(c["data"][k]) < 1:
            raise ConfigError(f"data.{k}={c['data'][k]} must be >= 1")
    if float(c["loss"]["dagger_threshold"]) < 0:
        raise ConfigError("loss.dagger_threshold must be >= 0 (m of accumulated |xte|; "
                          "navigation: the guess plan's obstacle + border cost)")


def _load_state(run_dir: Path) -> dict:
    p = run_dir / STATE_FILE
    return json.loads(p.read_text()) if p.is_file() else {}


def _save_state(run_dir: Path, state: dict) -> None:
    atomic_write(run_dir / STATE_FILE, lambda p: p.write_text(json.dumps(state, indent=2)))


def _data_dir(c: dict) -> Path:
    key = {"env": c["env"], "solver": c["solver"], "expert": c["expert"],
           "tracks": scene_names(c["env"], "train"), "num_pairs": c["data"]["num_pairs"],
           "shard_size": c["data"]["shard_size"], "seed": c["data"]["seed"]}
    return Path(c["data"]["dir"]) / f"{c['exp_name']}_{config_hash(key)}"


def _collect(c: dict, run_dir: Path, state: dict) -> tuple[Path, float]:
    """Expert data; returns its directory and the wall time its collection took."""
    from torchrl_warmstart.learning.expert import collect_expert_data

    data_dir = _data_dir(c)
    timing = data_dir / "collection_time.json"
    n_total = math.ceil(int(c["data"]["num_pairs"]) / int(c["data"]["shard_size"]))
    n_before = len(list(data_dir.glob("shard_*.pt"))) if data_dir.is_dir() else 0
    t0 = time.time()
    expert_cap = c["expert"].get("max_evals")
    collect_expert_data(c["env"], c["solver"], scene_names(c["env"], "train"),
                        num_pairs=int(c["data"]["num_pairs"]), out_dir=data_dir,
                        expert_max_evals=None if expert_cap is None else int(expert_cap),
                        expert_cfg=c["expert"],
                        seed=int(c["data"]["seed"]), n_workers=int(c["data"]["n_workers"]),
                        shard_size=int(c["data"]["shard_size"]),
                        progress_bar=bool(c["progress_bar"]))
    spent = time.time() - t0
    if timing.is_file():
        rec = json.loads(timing.read_text())
    else:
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


def _fit_normalizer_without_expert(c: dict, policy, seed: int, steps: int = 500) -> None:
    """``no_bc``: observation statistics from the fast MPC with zero guesses (no labels)."""
    from torchrl_warmstart.mpc.warmstart import ZerosWarmStart

    env = make_env(c["env"], c["solver"], make_scenes(scene_names(c["env"], "train"), c["env"]),
                   seed=seed, random_start=True)
    obs = []
    with torch.no_grad():
        while sum(len(o) for o in obs) < steps:
            r = env.rollout(steps, ZerosWarmStart(env.action_spec.shape[-2]),
                            break_when_any_done=True)
            obs.append(r["observation"])
    policy.module.normalizer.fit(torch.cat(obs)[:steps])


def run_training(cfg: DictConfig | dict, run_dir: str | Path) -> dict:
    """Runs (or resumes) one training run in ``run_dir``; returns the final summary."""
    from torchrl_warmstart.evaluate import evaluate_laps
    from torchrl_warmstart.finetune_builders import run_finetune
    from torchrl_warmstart.learning.bc import train_bc
    from torchrl_warmstart.learning.checkpoint import load_policy, save_checkpoint
    from torchrl_warmstart.learning.expert import load_expert_data
    from torchrl_warmstart.learning.policy import make_policy

    c: dict[str, Any] = (OmegaConf.to_container(cfg, resolve=True)
                         if isinstance(cfg, DictConfig) else dict(cfg))
    run_dir = Path(run_dir)
    validate_config(c)
    state = _load_state(run_dir)
    if state and not c.get("resume") and not c.get("overwrite"):
        raise ConfigError(f"run directory {run_dir} already holds a run ({STATE_FILE}); pass "
                          "resume=true to continue it or overwrite=true to start over")
    if c.get("overwrite") and not c.get("resume"):
        state = {}
        for stale in ("finetune_state.pt", "bc_policy.pt", "policy.pt"):
            (run_dir / stale).unlink(missing_ok=True)
    run_dir.mkdir(parents=True, exist_ok=True)
    seed = int(c["seed"])
    meta = run_metadata(c, seed=seed)
    run_key = config_hash({k: v for k, v in c.items() if k not in _RUN_KEY_IGNORED})
    if c.get("resume") and state.get("eval_done") and state.get("run_key") == run_key \
            and (run_dir / "summary.json").is_file():
        log.info("run already finished with this config: %s (summary.json kept)", run_dir)
        return json.loads((run_dir / "summary.json").read_text())
    atomic_write(run_dir / "config.yaml", lambda p: p.write_text(OmegaConf.to_yaml(c)))
    atomic_write(run_dir / "meta.json", lambda p: p.write_text(json.dumps(meta, indent=2)))
    torch.manual_seed(seed)
    np.random.seed(seed)
    torch.set_num_threads(int(c.get("threads", 1)))
    ab = c["ablation"]
    logger = make_logger(c["logger"], run_dir / "logs", f"{c['exp_name']}_{ab['name']}_s{seed}",
                         config=c)

    def log_fn(metrics: dict, step: int) -> None:
        log_metrics(logger, metrics, step)

    t_run = time.time()
    timings = dict(state.get("timings", {}))

    # ---- Phase 1: expert data and behaviour cloning
    env_probe = make_env(c["env"], c["solver"],
                         make_scenes(scene_names(c["env"], "train")[:1], c["env"]))
    obs_dim = env_probe.observation_spec["observation"].shape[-1]
    horizon = env_probe.action_spec.shape[-2]
    high = env_probe.action_spec.space.high[0].clone()
    policy = make_policy(obs_dim, horizon, high, hidden=tuple(c["policy"]["hidden"]))
    collection_time = 0.0
    if ab["bc"] or ab["extra_rl_time_from_collection"]:
        t0 = time.time()
        data_dir, collection_time = _collect(c, run_dir, state)
        timings["data_s"] = time.time() - t0
        log_fn({"time/data_collection_s": collection_time}, 0)
    bc_path = run_dir / "bc_policy.pt"
    if ab["bc"]:
        if state.get("bc_done") and bc_path.is_file():
            policy = load_policy(bc_path)
            log.info("BC already done: loaded %s", bc_path)
        else:
            t0 = time.time()
            data = load_expert_data(data_dir)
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
        _fit_normalizer_without_expert(c, policy, seed)

    # ---- Phase 2: DDPG + gated DAgger
    policy.train()
    if ab["rl"]:
        if state.get("rl_done") and (run_dir / "policy.pt").is_file():
            policy = load_policy(run_dir / "policy.pt")
        else:
            t0 = time.time()
            extra = collection_time if ab["extra_rl_time_from_collection"] else 0.0
            ft = run_finetune(c, policy, run_dir, seed=seed, lambda_=float(ab["lambda_"]),
                              extra_time_s=extra, resume=bool(c.get("resume")), log_fn=log_fn,
                              progress_bar=bool(c["progress_bar"]))
            timings["rl_s"] = time.time() - t0
            state.update(rl_done=True, rl_metrics=ft, timings=timings)
            save_checkpoint(run_dir / "policy.pt", policy,
                            extra={"phase": "rl", "metrics": ft, "config_hash": meta["config_hash"]})
            _save_state(run_dir, state)
    else:
        save_checkpoint(run_dir / "policy.pt", policy, extra={"phase": "bc",
                                                               "config_hash": meta["config_hash"]})

    # ---- Evaluation on the training and zero-shot tracks
    ev = c["eval"]
    baselines = list(ev.get("baselines") or []) if ab.get("eval_baselines", ab["name"] == "full") else []
    eval_cfg = {"env": c["env"], "solver": c["solver"],
                "tracks": list(ev["tracks"]) + list(ev["zero_shot_tracks"]),
                "methods": ["learned", *baselines], "caps": list(ev["caps"]),
                "seeds": list(ev["seeds"]), "checkpoint": str(run_dir / "policy.pt"),
                "max_steps": ev.get("max_steps"), "n_jobs": 1,
                "progress_bar": bool(c["progress_bar"]), "save_records": True}
    nav = is_navigation(c["env"])
    evaluate_fn = evaluate_laps
    if nav:  # episodes from every spawn of every map; caps are MPPI sample counts
        from torchrl_warmstart.evaluate_nav import evaluate_navigation as evaluate_fn
    t0 = time.time()
    summary = evaluate_fn(eval_cfg, run_dir / "eval")
    timings["eval_s"] = time.time() - t0
    timings["total_s"] = timings.get("total_s", 0.0) + time.time() - t_run
    for a in summary["aggregate"]:
        split = "train" if a["track"] in ev["tracks"] else "zero_shot"
        prefix = f"eval/{split}/{a['track']}/{a['method']}/cap{a['cap']}"
        if nav:
            log_fn({f"{prefix}/solve_time_ms": a["solve_time_ms_mean"],
                    f"{prefix}/goals": a["goal_reached"], f"{prefix}/hit_steps": a["hit_steps_mean"],
                    f"{prefix}/steer_std": a["steer_std"],
                    f"{prefix}/time_to_goal_s": a["time_to_goal_s_mean"] or math.nan}, 0)
            continue
        log_fn({f"{prefix}/n_evals": a["n_evals_mean"],
                f"{prefix}/solve_time_ms": a["solve_time_ms_mean"],
                f"{prefix}/xte": a["xte_abs_mean"], f"{prefix}/laps": a["laps_completed"]}, 0)
    log_fn({f"time/{k}": v for k, v in timings.items()}, 0)
    state.update(eval_done=True, timings=timings, run_key=run_key)
    _save_state(run_dir, state)
    result = {"run_dir": str(run_dir), "ablation": ab["name"], "seed": seed,
              "timings": timings, "meta": meta, "eval": summary["aggregate"],
              "bc": state.get("bc_metrics"), "rl": state.get("rl_metrics")}
    atomic_write(run_dir / "summary.json", lambda p: p.write_text(json.dumps(result, indent=2,
                                                                             default=str)))
    log.info("run finished in %.1f min: %s", timings["total_s"] / 60, run_dir)
    return result


@hydra.main(config_path="../conf", config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> None:
    """Hydra entry point."""
    from hydra.core.hydra_config import HydraConfig

    logging.getLogger("torchrl_warmstart").setLevel(logging.INFO)
    run_training(cfg, HydraConfig.get().runtime.output_dir)


if __name__ == "__main__":
    main()
