"""Expert data collection (Algorithm 1 of Li et al.): an uncapped MPC labels visited states.

The expert is the MPC itself run long: the configured solver with early stopping off
and a large evaluation cap (``expert_max_evals``), warm-started from all zeros. It
drives the plant (random start points, restart on done) and every step yields one
training pair: the observation the policy will see, and the expert's full ``(H, 2)``
solution as the label for the warm start.

Dataset layout (``out_dir``)::

    manifest.json        config, seed, shard list, num_pairs, per-track expert statistics;
                         written once, when the collection completes
    collection.json      while a collection is unfinished: its settings (checked on resume)
    .collect.lock        flock'ed by the one process collecting into the directory
    shard_00000.pt       a TensorDict of shard_size pairs (torch.save), written atomically
    shard_00001.pt
    ...

Per-pair entries of every shard (``N`` = pairs in the shard, ``H`` = horizon):

- ``"observation"`` ``(N, 25)`` float32: the policy input at the step;
- ``"state"`` ``(N, 4)`` float32: plant state ``(x, y, yaw, v)``;
- ``"xte"`` ``(N, 1)`` float32: cross-track error (m);
- ``("expert", "solution")`` ``(N, H, 2)`` float32: the label, the expert's solution
  (``("next", "mpc", "solution")`` of the step; its first row is the applied control);
- ``("expert", "valid")`` ``(N, 1)`` bool: True (the label is usable);
- ``("expert", "n_evals")`` ``(N, 1)`` int64 and ``("expert", "cost")`` ``(N, 1)`` float32;
- ``("episode", "track")`` ``(N, 1)`` int64: index into ``manifest["config"]["tracks"]``;
- ``("episode", "shard")``, ``("episode", "id")`` (episode index within the shard),
  ``("episode", "step")`` (step within the episode): ``(N, 1)`` int64;
- ``("episode", "lap_completed" | "off_track" | "truncated")`` ``(N, 1)`` bool: how the
  step ended its episode, if it did.

Reproducibility and resumption: shard ``i`` is collected by fresh envs seeded from
``(seed, i, track)`` only, and episode ``k`` of shard ``i`` runs on track
``(i + k) % len(tracks)`` (round robin, so every training track is covered once there
are at least as many shards as tracks). A shard is therefore the same whoever collects
it, in whatever order; re-running with the same arguments after an interruption
collects only the missing shards and ends with exactly the data of an uninterrupted
run, whichever executor (local processes, Ray, SLURM) ran the shards. Every shard
begins a new episode (from rest, at a random point), so a dataset of
many small shards holds more start-up transients than one of few large shards.
"""
from __future__ import annotations

import importlib.util
import json
import math
import os
import time
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import torch
from tensordict import TensorDict

from torchrl_warmstart._logging import atomic_write, get_logger
from torchrl_warmstart.executors import TaskExecutor, check_executor, make_executor
from torchrl_warmstart.locking import DirectoryLock

__all__ = ["collect_expert_data", "load_expert_data", "expert_solver_config", "shard_name",
           "MANIFEST", "COLLECTION", "DATA_FORMAT_VERSION"]

log = get_logger(__name__)

MANIFEST = "manifest.json"
#: settings of a collection that has not finished (replaced by the manifest when it does)
COLLECTION = "collection.json"
LOCK_FILE = ".collect.lock"
DATA_FORMAT_VERSION = 1


def shard_name(index: int) -> str:
    """File name of shard ``index``.

    Examples:
        >>> shard_name(3)
        'shard_00003.pt'
    """
    return f"shard_{int(index):05d}.pt"


def _to_dict(cfg: Any) -> dict:
    try:
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):
            return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    except ImportError:  # pragma: no cover - omegaconf is a dependency
        pass
    return json.loads(json.dumps(dict(cfg), default=str))


def expert_solver_config(solver_cfg: Mapping, expert_max_evals: int | None,
                         expert_cfg: Mapping | None = None) -> dict:
    """The expert's solver config: ``solver_cfg`` with early stop off and the large cap,
    or for MPPI (``solver.name == "mppi"``) with the ``expert`` group's samples and
    iterations on top.

    Examples:
        >>> expert_solver_config({"max_evals": 100, "early_stop": True}, 500)
        {'max_evals': 500, 'early_stop': False}
        >>> expert_solver_config({"name": "mppi", "num_samples": 200}, None,
        ...                      {"name": "mppi", "num_samples": 2000, "iterations": 10})
        {'name': 'mppi', 'num_samples': 2000, 'iterations': 10}
    """
    s = _to_dict(solver_cfg)
    if s.get("name") == "mppi":
        s.update({k: v for k, v in _to_dict(expert_cfg or {}).items() if k != "name"})
        return s
    s["max_evals"] = int(expert_max_evals)
    s["early_stop"] = False
    return s


def _shard_seed(seed: int, shard: int, track: int) -> int:
    return int(np.random.SeedSequence([int(seed), int(shard), int(track)]).generate_state(1)[0])


def _shard_sizes(num_pairs: int, shard_size: int) -> list[int]:
    n = math.ceil(num_pairs / shard_size)
    return [min(shard_size, num_pairs - i * shard_size) for i in range(n)]


# ---------------------------------------------------------------------------- collection
def _collect_shard(config: dict, index: int, n_pairs: int, path: str,
                   on_step: Callable[[], None] | None = None, in_worker: bool = False) -> dict:
    """Collects shard ``index`` (``n_pairs`` pairs) and writes it atomically to ``path``."""
    from torchrl.envs.utils import step_mdp

    from torchrl_warmstart.builders import is_navigation, make_env, make_scenes, make_solver
    from torchrl_warmstart.mpc.warmstart import ZerosWarmStart

    if in_worker:
        torch.set_num_threads(1)
    env_cfg, solver_cfg, names = config["env"], config["solver"], config["tracks"]
    nav = is_navigation(env_cfg)
    tracks = make_scenes(names, env_cfg)
    solver = make_solver(solver_cfg, env_cfg)
    if hasattr(solver, "reseed"):  # MPPI: the shard's samples depend on (seed, shard) only
        solver.reseed(_shard_seed(config["seed"], index, len(names)))
    policy = ZerosWarmStart(solver.horizon)
    envs: dict[int, Any] = {}

    def env_for(k: int):
        if k not in envs:
            envs[k] = make_env(env_cfg, solver_cfg, [tracks[k]],
                               seed=_shard_seed(config["seed"], index, k), solver=solver,
                               random_start=True)
        return envs[k]

    rec: dict[str, list] = defaultdict(list)
    episode = 0
    track_k = index % len(tracks)
    env = env_for(track_k)
    step_in_ep = 0
    with torch.no_grad():
        td = env.reset()
        for _ in range(n_pairs):
            td = policy(td)
            td = env.step(td)
            nxt = td.get("next")
            lap = bool(nxt.get("goal_reached" if nav else "lap_completed"))
            terminated = bool(nxt.get("terminated"))
            truncated = bool(nxt.get("truncated"))
            rec["observation"].append(td.get("observation"))
            rec["state"].append(td.get("state"))
            rec["quality"].append(nxt.get("hit") if nav else td.get("xte"))
            rec["solution"].append(nxt.get(("mpc", "solution")))
            rec["n_evals"].append(nxt.get(("mpc", "n_evals")))
            rec["cost"].append(nxt.get(("mpc", "cost")))
            rec["track"].append(track_k)
            rec["id"].append(episode)
            rec["step"].append(step_in_ep)
            rec["lap"].append(lap)
            rec["off"].append(terminated and not lap)
            rec["trunc"].append(truncated)
            if on_step is not None:
                on_step()
            if bool(nxt.get("done")):
                episode += 1
                step_in_ep = 0
                track_k = (index + episode) % len(tracks)
                env = env_for(track_k)
                td = env.reset()
            else:
                step_in_ep += 1
                td = step_mdp(td)

    def col(key, dtype):
        return torch.tensor(rec[key], dtype=dtype).reshape(n_pairs, 1)

    n = n_pairs
    data = TensorDict(
        {
            "observation": torch.stack(rec["observation"]).float(),
            "state": torch.stack(rec["state"]).float(),
            # path tracking: the step's xte (m); navigation: whether the step hit
            **({"hit": torch.stack(rec["quality"]).bool().reshape(n, 1)} if nav else
               {"xte": torch.stack(rec["quality"]).float().reshape(n, 1)}),
            "expert": {
                "solution": torch.stack(rec["solution"]).float(),
                "valid": torch.ones(n, 1, dtype=torch.bool),
                "n_evals": torch.stack(rec["n_evals"]).long().reshape(n, 1),
                "cost": torch.stack(rec["cost"]).float().reshape(n, 1),
            },
            "episode": {
                "track": col("track", torch.int64),
                "shard": torch.full((n, 1), int(index), dtype=torch.int64),
                "id": col("id", torch.int64),
                "step": col("step", torch.int64),
                ("goal_reached" if nav else "lap_completed"): col("lap", torch.bool),
                ("hit_terminated" if nav else "off_track"): col("off", torch.bool),
                "truncated": col("trunc", torch.bool),
            },
        },
        batch_size=[n],
    )
    atomic_write(path, lambda tmp: torch.save(data, tmp))
    return _shard_stats(data, names)


def _shard_stats(data: TensorDict, names: Sequence[str]) -> dict:
    """Per-track episode statistics of one shard (JSON-able)."""
    ep = data.get("episode")
    nav = "goal_reached" in ep.keys()
    k_done, k_off, k_q = (("goals_reached", "hit_terminated", "hit_steps") if nav else
                          ("laps_completed", "off_track", "xte_abs_sum"))
    tr = ep.get("track").reshape(-1)
    ids = ep.get("id").reshape(-1)
    lap = ep.get("goal_reached" if nav else "lap_completed").reshape(-1)
    off = ep.get(k_off).reshape(-1)
    trunc = ep.get("truncated").reshape(-1)
    xte = data.get("hit").reshape(-1).double() if nav else data.get("xte").reshape(-1).abs()
    evals = data.get(("expert", "n_evals")).reshape(-1).double()
    out: dict[str, dict] = {}
    for k in sorted(set(tr.tolist())):
        m = tr == k
        ended = lap[m] | off[m] | trunc[m]
        episodes = len(set(ids[m].tolist()))
        out[names[k]] = {
            "steps": int(m.sum()),
            "episodes": episodes,
            k_done: int(lap[m].sum()),
            k_off: int(off[m].sum()),
            "truncated": int(trunc[m].sum()),
            "unfinished": episodes - int(ended.sum()),
            k_q: float(xte[m].double().sum()),
            "n_evals_sum": float(evals[m].sum()),
        }
    return out


def _aggregate_stats(per_shard: Sequence[Mapping[str, Mapping]]) -> dict:
    tot: dict[str, dict] = {}
    for stats in per_shard:
        for name, s in stats.items():
            t = tot.setdefault(name, defaultdict(float))
            for key, v in s.items():
                t[key] += v
    out = {}
    for name, t in sorted(tot.items()):
        steps = max(int(t["steps"]), 1)
        out[name] = {k: int(v) for k, v in t.items()
                     if k not in ("xte_abs_sum", "hit_steps", "n_evals_sum")}
        if "xte_abs_sum" in t:
            out[name]["xte_abs_mean"] = t["xte_abs_sum"] / steps
        if "hit_steps" in t:
            out[name]["hit_steps"] = int(t["hit_steps"])
        out[name]["n_evals_mean"] = t["n_evals_sum"] / steps
    return out


def _read_shard(path: Path) -> TensorDict:
    try:
        data = torch.load(path, map_location="cpu", weights_only=False)  # our own pickled TensorDict
    except Exception as err:  # noqa: BLE001 - any failure means an unreadable shard
        raise ValueError(f"expert data shard {path} is unreadable ({type(err).__name__}: {err}); "
                         "delete it and re-run collect_expert_data with the same arguments to "
                         "re-collect it") from err
    if not isinstance(data, TensorDict) or ("expert", "solution") not in data.keys(True):
        raise ValueError(f"expert data shard {path} is not an expert-data TensorDict; delete it "
                         "and re-run collect_expert_data with the same arguments")
    return data


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def _pair_bar(total: int, initial: int, enabled: bool):
    if enabled and importlib.util.find_spec("tqdm") is not None:
        from tqdm.auto import tqdm

        return tqdm(total=total, initial=initial, desc="expert pairs", unit="pair",
                    mininterval=1.0)
    return _NoBar()


def _write_json(path: Path, obj: dict) -> None:
    atomic_write(path, lambda p: p.write_text(json.dumps(obj, indent=2, default=str)))


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is unreadable ({type(err).__name__}: {err}); delete "
                         f"{path.parent} or choose another out_dir") from err


def _check_settings(out: Path, config: dict) -> None:
    """Refuses a directory whose manifest (or unfinished collection) has other settings."""
    for name in (MANIFEST, COLLECTION):
        path = out / name
        if not path.is_file():
            continue
        old = _read_json(path).get("config", {})
        if old != config:
            diff = sorted(k for k in set(config) | set(old) if config.get(k) != old.get(k))
            raise ValueError(f"{out} holds expert data collected with other settings (differing: "
                             f"{diff}); use another out_dir or delete this one to start over")


def _is_complete(out: Path, config: dict, num_pairs: int, sizes: Sequence[int]) -> bool:
    """Whether ``out`` already holds this exact dataset (read only: no file is written)."""
    if not (out / MANIFEST).is_file():
        return False
    _check_settings(out, config)
    manifest = _read_json(out / MANIFEST)
    if not manifest.get("complete") or manifest.get("num_pairs") != num_pairs:
        return False
    if [s.get("file") for s in manifest.get("shards", [])] != [shard_name(i)
                                                              for i in range(len(sizes))]:
        return False
    for i, size in enumerate(sizes):
        f = out / shard_name(i)
        try:
            if not f.is_file() or _read_shard(f).batch_size[0] != size:
                return False
        except ValueError:
            return False
    return True


def _scan_shards(out: Path, sizes: Sequence[int], names: Sequence[str]
                 ) -> tuple[dict[int, dict], list[int]]:
    """Statistics of the readable shards present, and the indices still to collect."""
    stats: dict[int, dict] = {}
    todo: list[int] = []
    for i, size in enumerate(sizes):
        f = out / shard_name(i)
        if not f.is_file():
            todo.append(i)
            continue
        try:
            d = _read_shard(f)
        except ValueError as err:
            log.warning("%s; re-collecting it", err)
            todo.append(i)
            continue
        if d.batch_size[0] != size:
            log.warning("shard %s has %d pairs, %d expected (num_pairs changed); re-collecting it",
                        f, d.batch_size[0], size)
            todo.append(i)
            continue
        stats[i] = _shard_stats(d, names)
    extra = sorted(p.name for p in out.glob("shard_*.pt")
                   if p.name not in {shard_name(i) for i in range(len(sizes))})
    if extra:
        log.info("ignoring %d shard file(s) beyond the %d expected in %s", len(extra), len(sizes),
                 out)
    return stats, todo


def collect_expert_data(env_cfg: Mapping, solver_cfg: Mapping, track_names: Sequence[str],
                        num_pairs: int, out_dir: str | os.PathLike,
                        expert_max_evals: int | None, seed: int, n_workers: int = 1,
                        shard_size: int = 500, progress_bar: bool = True,
                        expert_cfg: Mapping | None = None,
                        executor: str | TaskExecutor = "local",
                        executor_options: Mapping[str, Any] | None = None,
                        lock_timeout_s: float | None = None) -> Path:
    """Collects ``num_pairs`` (observation, expert solution) pairs into sharded files.

    Re-running with the same arguments resumes: complete shards are kept, missing or
    unreadable ones are (re)collected, and the result equals an uninterrupted run's. A
    complete dataset is only read (it may live on a read-only disk). One collection at a
    time writes into ``out_dir`` (a lock file): a second one waits for the first (then
    finds the data complete), or refuses after ``lock_timeout_s``. ``manifest.json`` is
    written once, atomically, when the last shard is in; until then ``collection.json``
    records the settings, so that a resume with other settings is refused.

    Args:
        env_cfg: the ``env`` config group (``random_start`` is forced on).
        solver_cfg: the ``solver`` group; the expert uses it with ``early_stop=False`` and
            ``max_evals=expert_max_evals``.
        track_names: training tracks (round robin over episodes and shards).
        num_pairs: total pairs to collect.
        out_dir: dataset directory (created).
        expert_max_evals: the expert's evaluation cap (path tracking; ignored for MPPI).
        seed: non-negative base seed; shard ``i`` depends on ``(seed, i)`` only.
        n_workers: parallel workers; each collects whole shards. With ``executor="local"``
            and ``n_workers=1`` the shards are collected in this process.
        shard_size: pairs per shard (the last shard may be smaller).
        progress_bar: tqdm bar over pairs (advanced per shard with workers).
        expert_cfg: the ``expert`` group; for MPPI (navigation) its samples and iterations
            define the expert (see :func:`expert_solver_config`).
        executor: where the shards run: ``"local"`` (loky processes that die with this
            one), ``"ray"``, ``"submitit"`` (see :mod:`torchrl_warmstart.executors`), or a
            built :class:`~torchrl_warmstart.executors.TaskExecutor` (left open).
            The shards' bytes do not depend on it.
        executor_options: :func:`~torchrl_warmstart.executors.make_executor` keywords
            (``ray_address``, ``submitit``); submitit's job files default to
            ``out_dir/submitit``.
        lock_timeout_s: how long to wait for another collection into ``out_dir`` (None:
            as long as it takes; 0: refuse at once).

    Returns:
        ``out_dir`` as a :class:`~pathlib.Path`.

    Raises:
        ValueError: on invalid arguments, or when ``out_dir`` already holds data collected
            with different settings (env, solver, tracks, seed, shard size or cap).
        PermissionError: ``out_dir`` is read-only and does not hold the complete dataset.
        DirectoryLockedError: another collection holds ``out_dir`` past ``lock_timeout_s``.

    Examples:
        >>> from omegaconf import OmegaConf  # doctest: +SKIP
        >>> out = collect_expert_data(OmegaConf.load("conf/env/f1tenth.yaml"),
        ...                           OmegaConf.load("conf/solver/cobyla.yaml"), ["generated_0"],
        ...                           num_pairs=100, out_dir="/tmp/expert", expert_max_evals=60,
        ...                           seed=0, shard_size=50, n_workers=2)  # doctest: +SKIP
        >>> len(load_expert_data(out))  # doctest: +SKIP
        100
    """
    from torchrl_warmstart.builders import make_scenes, make_solver
    from torchrl_warmstart.run_info import config_hash, run_metadata

    if isinstance(track_names, str):
        track_names = [track_names]
    names = [str(n) for n in track_names]
    if not names:
        raise ValueError("collect_expert_data needs at least one training track")
    mppi = _to_dict(solver_cfg).get("name") == "mppi"
    if int(num_pairs) < 1 or int(shard_size) < 1 or (not mppi and int(expert_max_evals) < 1):
        raise ValueError(f"num_pairs, shard_size and expert_max_evals must be >= 1, got "
                         f"{num_pairs}, {shard_size}, {expert_max_evals}")
    if int(seed) < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    num_pairs, shard_size, n_workers = int(num_pairs), int(shard_size), max(1, int(n_workers))
    if isinstance(executor, str):
        check_executor(executor)
    env_c = _to_dict(env_cfg)
    env_c["random_start"] = True
    solver_c = expert_solver_config(solver_cfg, expert_max_evals, expert_cfg)
    config = {"format_version": DATA_FORMAT_VERSION, "env": env_c, "solver": solver_c,
              "tracks": names, "seed": int(seed), "shard_size": shard_size,
              "expert_max_evals": None if mppi else int(expert_max_evals),
              "warm_start": "zeros"}
    config = json.loads(json.dumps(config, default=str))
    # fail fast (in this process) on bad tracks or solver settings
    make_scenes(names, env_c)
    make_solver(solver_c, env_c)

    out = Path(out_dir)
    sizes = _shard_sizes(num_pairs, shard_size)
    if _is_complete(out, config, num_pairs, sizes):
        log.info("expert data in %s is complete (%d pairs, %d shards)", out, num_pairs, len(sizes))
        return out
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock = DirectoryLock(out, LOCK_FILE, what="expert data collection",
                             timeout_s=lock_timeout_s).acquire()
    except PermissionError as err:
        raise PermissionError(f"{out} is not writable and does not hold the complete expert data "
                              f"for these settings ({err.strerror}); make it writable, or "
                              "collect into another out_dir") from err
    try:
        if _is_complete(out, config, num_pairs, sizes):  # finished while we waited
            log.info("expert data in %s was completed by another process", out)
            return out
        _check_settings(out, config)
        for tmp in [*out.glob(".shard_*.tmp"), *out.glob(f".{MANIFEST}.*.tmp")]:
            tmp.unlink(missing_ok=True)  # left by a killed writer (we hold the lock)
        stats, todo = _scan_shards(out, sizes, names)
        if not (out / COLLECTION).is_file():
            _write_json(out / COLLECTION, {"config": config, "config_hash": config_hash(config),
                                           "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                        time.gmtime())})
        if todo:
            _dispatch(config, out, sizes, todo, stats, names, n_workers, executor,
                      executor_options, progress_bar, mppi, expert_max_evals)
        done = sorted(stats)
        manifest = {
            "config": config,
            "config_hash": config_hash(config),
            "seed": int(seed),
            "num_pairs": num_pairs,
            "num_shards": len(sizes),
            "shards": [{"file": shard_name(i), "index": i, "num_pairs": sizes[i],
                        "stats": stats[i]} for i in done],
            "collected_pairs": int(sum(sizes[i] for i in done)),
            "complete": len(done) == len(sizes),
            "expert_stats": _aggregate_stats([stats[i] for i in done]),
            "meta": run_metadata(config, seed=int(seed)),
        }
        _write_json(out / MANIFEST, manifest)
        (out / COLLECTION).unlink(missing_ok=True)
    finally:
        lock.release()
    for name, s in manifest["expert_stats"].items():
        if mppi:
            log.info("expert on %-12s: %d steps, %d goals / %d episodes (%d unfinished), %d hit "
                     "steps", name, s["steps"], s["goals_reached"], s["episodes"],
                     s["unfinished"], s["hit_steps"])
        else:
            log.info("expert on %-12s: %d steps, %d laps / %d episodes (%d off track, %d "
                     "unfinished), |xte| %.3f m", name, s["steps"], s["laps_completed"],
                     s["episodes"], s["off_track"], s["unfinished"], s["xte_abs_mean"])
    return out


def _dispatch(config: dict, out: Path, sizes: Sequence[int], todo: Sequence[int],
              stats: dict[int, dict], names: Sequence[str], n_workers: int,
              executor: str | TaskExecutor, executor_options: Mapping[str, Any] | None,
              progress_bar: bool, mppi: bool, expert_max_evals: int | None) -> None:
    """Collects the shards ``todo`` (in this process or on the executor) into ``stats``."""
    remaining = sum(sizes[i] for i in todo)
    where = (executor.name if isinstance(executor, TaskExecutor) else executor)
    log.info("collecting %d expert pairs (%d shard(s) of %d, expert %s, tracks %s) into %s on "
             "%s with %d worker(s)%s", remaining, len(todo), config["shard_size"],
             f"{config['solver'].get('num_samples')} x {config['solver'].get('iterations')} "
             "samples" if mppi else f"cap {expert_max_evals} evals", ", ".join(names), out,
             where, n_workers, f" (resuming: {len(stats)} shard(s) present)" if stats else "")
    if len(sizes) < len(names):
        log.warning("only %d shard(s) for %d tracks: tracks %s get no episode; lower shard_size",
                    len(sizes), len(names), names[len(sizes):])
    bar = _pair_bar(sum(sizes), sum(sizes) - remaining, progress_bar)
    try:
        if executor == "local" and n_workers == 1:
            for i in todo:
                stats[i] = _collect_shard(config, i, sizes[i], str(out / shard_name(i)),
                                          on_step=lambda: bar.update(1))
            return
        jobs = [(config, i, sizes[i], str(out / shard_name(i))) for i in todo]
        if isinstance(executor, TaskExecutor):
            for i, s in executor.map_unordered(_shard_job, jobs):
                stats[i] = s
                bar.update(sizes[i])
            return
        with make_executor(executor, min(n_workers, len(todo)), **dict(executor_options or {}),
                           default_folder=out / "submitit") as ex:
            for i, s in ex.map_unordered(_shard_job, jobs):
                stats[i] = s
                bar.update(sizes[i])
    finally:
        bar.close()


def _shard_job(config: dict, index: int, n_pairs: int, path: str) -> tuple[int, dict]:
    """A worker's job: one whole shard; returns ``(index, stats)``."""
    return index, _collect_shard(config, index, n_pairs, path, in_worker=True)


# ---------------------------------------------------------------------------- loading
def load_expert_data(out_dir: str | os.PathLike) -> TensorDict:
    """Concatenates the shards listed in ``out_dir/manifest.json`` into one TensorDict.

    Raises:
        FileNotFoundError: ``out_dir`` or its manifest does not exist, or a listed shard is
            missing.
        ValueError: the manifest or a shard is unreadable (the message names the file).

    Examples:
        >>> data = load_expert_data("runs/expert")  # doctest: +SKIP
        >>> data["observation"].shape, data["expert", "solution"].shape  # doctest: +SKIP
        (torch.Size([N, 25]), torch.Size([N, 25, 2]))
    """
    out = Path(out_dir)
    hint = "collect it with torchrl_warmstart.learning.expert.collect_expert_data"
    if not out.is_dir():
        raise FileNotFoundError(f"no expert data directory {out}; {hint}")
    mpath = out / MANIFEST
    if not mpath.is_file():
        if (out / COLLECTION).is_file():
            present = len(list(out.glob("shard_*.pt")))
            raise FileNotFoundError(f"the expert data collection into {out} has not finished "
                                    f"({present} shard file(s) so far, no {MANIFEST} yet); re-run "
                                    "collect_expert_data with the same arguments to finish it")
        raise FileNotFoundError(f"{out} has no {MANIFEST} (not an expert dataset, or its "
                                f"collection never started); {hint}")
    try:
        manifest = json.loads(mpath.read_text())
        files = [s["file"] for s in manifest["shards"]]
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as err:
        raise ValueError(f"expert data manifest {mpath} is unreadable ({err})") from err
    if not files:
        raise ValueError(f"{mpath} lists no shard; the collection has not finished a shard yet "
                         "(re-run collect_expert_data with the same arguments)")
    if not manifest.get("complete", False):
        log.warning("expert data in %s is incomplete (%d of %d shards); re-run "
                    "collect_expert_data with the same arguments to finish it", out, len(files),
                    manifest.get("num_shards", "?"))
    parts = []
    for name in files:
        f = out / name
        if not f.is_file():
            raise FileNotFoundError(f"expert data shard {f} listed in {mpath} is missing; re-run "
                                    "collect_expert_data with the same arguments to re-collect it")
        parts.append(_read_shard(f))
    try:
        return torch.cat(parts, dim=0)
    except Exception as err:  # noqa: BLE001
        raise ValueError(f"the shards of {out} do not share one layout ({err})") from err
