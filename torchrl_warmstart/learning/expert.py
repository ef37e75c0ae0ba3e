"""Expert data collection (Algorithm 1 of Li et al.): an expert MPC labels visited states.

The expert is the problem's own (``problem.make_expert()``: the MPC run long, its stop
rule off, from all zeros; for MPPI a larger sample budget). It drives the problem's
plant from random starts (``problem.expert_env``, restart on done) through the one
episode runner, and every step yields one training pair: the observation the policy
will see, and the expert's full ``(H, m)`` solution as the label for the warm start.

Dataset layout (``out_dir``)::

    manifest.json        config, seed, shard list, num_pairs, per-scene expert statistics;
                         written once, when the collection completes
    collection.json      while a collection is unfinished: its settings (checked on resume)
    .collect.lock        flock'ed by the one process collecting into the directory
    shard_00000.pt       a TensorDict of shard_size pairs (torch.save), written atomically
    shard_00001.pt
    ...

Per-pair entries of every shard (``N`` = pairs in the shard, ``H`` = horizon):

- ``"observation"`` ``(N, obs)`` float32: the policy input at the step;
- ``"state"`` ``(N, 4)`` float32: plant state;
- the problem's extras (``problem.expert_entries``): path tracking ``"xte"`` (m) of the
  state, navigation ``"hit"`` (the step ended in contact);
- ``("expert", "solution")`` ``(N, H, m)`` float32: the label, the expert's solution
  (``("next", "mpc", "solution")`` of the step; its first row is the applied control);
- ``("expert", "valid")`` ``(N, 1)`` bool: True (the label is usable);
- ``("expert", "n_evals")`` ``(N, 1)`` int64, ``("expert", "cost")`` and
  ``("expert", "quality")`` ``(N, 1)`` float32 (the plan quality, for stop-rule calibration);
- ``("episode", "scene")`` ``(N, 1)`` int64: index into ``manifest["config"]["scenes"]``;
- ``("episode", "shard")``, ``("episode", "id")`` (episode index within the shard),
  ``("episode", "step")`` (step within the episode): ``(N, 1)`` int64;
- ``("episode", "success" | "failure" | "truncated")`` ``(N, 1)`` bool: how the step
  ended its episode, if it did (a lap or the goal; off the track or a terminating hit).

Reproducibility and resumption: shard ``i`` is collected by fresh envs seeded from
``(seed, i, scene)`` only, and episode ``k`` of shard ``i`` runs on scene
``(i + k) % len(scenes)`` (round robin, so every training scene is covered once there
are at least as many shards as scenes). A shard is therefore the same whoever collects
it, in whatever order; re-running with the same arguments after an interruption
collects only the missing shards and ends with exactly the data of an uninterrupted
run, whichever executor (local processes, Ray, SLURM) ran the shards. Every shard begins a new episode (at a random start), so a dataset of many small
shards holds more start-up transients than one of few large shards.
"""
from __future__ import annotations

import importlib.util
import json
import math
import os
import time
from collections import defaultdict
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

import numpy as np
import torch
from tensordict import TensorDict

from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.infra.io import atomic_write
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.executors import TaskExecutor, check_executor, make_executor
from torchrl_warmstart.infra.locking import DirectoryLock

if TYPE_CHECKING:  # pragma: no cover
    from torchrl_warmstart.problems import Problem, ProblemDefinition

__all__ = ["ExpertDataError", "expert_solver_key", "collect_expert_data", "load_expert_data",
           "shard_name", "scene_digests", "MANIFEST", "COLLECTION", "DATA_FORMAT_VERSION"]

log = get_logger(__name__)

class ExpertDataError(ConfigError):
    """An expert dataset's file is damaged or of other settings; the message names the file
    and the fix. A :class:`ConfigError` (a ``ValueError``): the entry points print it as one
    ``error:`` line.

    Examples:
        >>> issubclass(ExpertDataError, ValueError)
        True
    """


MANIFEST = "manifest.json"
#: settings of a collection that has not finished (replaced by the manifest when it does)
COLLECTION = "collection.json"
LOCK_FILE = ".collect.lock"
DATA_FORMAT_VERSION = 3  # 3: scenes / (episode, scene), formerly tracks / track


def shard_name(index: int) -> str:
    """File name of shard ``index``.

    Examples:
        >>> shard_name(3)
        'shard_00003.pt'
    """
    return f"shard_{int(index):05d}.pt"


def _shard_seed(seed: int, shard: int, track: int) -> int:
    return int(np.random.SeedSequence([int(seed), int(shard), int(track)]).generate_state(1)[0])


def _shard_sizes(num_pairs: int, shard_size: int) -> list[int]:
    n = math.ceil(num_pairs / shard_size)
    return [min(shard_size, num_pairs - i * shard_size) for i in range(n)]


# ---------------------------------------------------------------------------- collection
def _collect_shard(config: dict, problem: "ProblemDefinition", index: int, n_pairs: int,
                   path: str, on_step: Callable[[], None] | None = None,
                   in_worker: bool = False) -> dict:
    """Collects shard ``index`` (``n_pairs`` pairs) and writes it atomically to ``path``.

    The expert (``problem.make_expert``, seeded from ``(seed, shard)``: sampling solvers
    draw from their own generator) drives the problem's expert env of each training scene
    in turn through the episode runner, from all-zero guesses.
    """
    from torchrl_warmstart.mpc.warmstart import ZerosWarmStart
    from torchrl_warmstart.problems.runner import rollout_episode

    if in_worker:
        torch.set_num_threads(1)
    names, seed = config["scenes"], int(config["seed"])
    solver = problem.make_expert(seed=_shard_seed(seed, index, len(names)))
    policy = ZerosWarmStart(solver.horizon, control_dim=len(solver.u_scale))
    envs: dict[int, Any] = {}

    def env_for(k: int):
        if k not in envs:
            envs[k] = problem.expert_env(k, _shard_seed(seed, index, k), solver, names)
        return envs[k]

    parts = []
    episode = 0
    track_k = index % len(names)
    remaining = n_pairs
    step_cb = (lambda _td: on_step()) if on_step is not None else None
    while remaining > 0:
        ro = rollout_episode(env_for(track_k), policy, max_steps=remaining, on_step=step_cb)
        n = ro.batch_size[0]
        nxt = ro.get("next")
        success = nxt.get(problem.success_key).bool().reshape(n, 1)
        terminated = nxt.get("terminated").bool().reshape(n, 1)
        parts.append(TensorDict({
            "observation": ro.get("observation").float(),
            "state": ro.get("state").float(),
            **problem.expert_entries(ro),
            "expert": {
                "solution": nxt.get(("mpc", "solution")).float(),
                "valid": torch.ones(n, 1, dtype=torch.bool),
                "n_evals": nxt.get(("mpc", "n_evals")).long().reshape(n, 1),
                "cost": nxt.get(("mpc", "cost")).float().reshape(n, 1),
                "quality": nxt.get(("mpc", "quality")).float().reshape(n, 1),
            },
            "episode": {
                "scene": torch.full((n, 1), track_k, dtype=torch.int64),
                "shard": torch.full((n, 1), int(index), dtype=torch.int64),
                "id": torch.full((n, 1), episode, dtype=torch.int64),
                "step": torch.arange(n, dtype=torch.int64).reshape(n, 1),
                "success": success,
                "failure": terminated & ~success,
                "truncated": nxt.get("truncated").bool().reshape(n, 1),
            },
        }, batch_size=[n]))
        remaining -= n
        if bool(nxt.get("done")[-1]):
            episode += 1
            track_k = (index + episode) % len(names)
    data = torch.cat(parts, 0)
    atomic_write(path, lambda tmp: torch.save(data, tmp))
    return _shard_stats(data, names)


def _shard_stats(data: TensorDict, names: Sequence[str]) -> dict:
    """Per-scene episode statistics of one shard (JSON-able).

    Besides the episode counts, every problem-specific per-pair entry (``xte``, ``hit``,
    ...) is summed as ``<entry>_abs_sum`` (its mean absolute value in the manifest).
    """
    ep = data.get("episode")
    tr = ep.get("scene").reshape(-1)
    ids = ep.get("id").reshape(-1)
    succ = ep.get("success").reshape(-1)
    fail = ep.get("failure").reshape(-1)
    trunc = ep.get("truncated").reshape(-1)
    extras = [k for k in data.keys() if k not in ("observation", "state", "expert", "episode")]
    evals = data.get(("expert", "n_evals")).reshape(-1).double()
    out: dict[str, dict] = {}
    for k in sorted(set(tr.tolist())):
        m = tr == k
        ended = succ[m] | fail[m] | trunc[m]
        episodes = len(set(ids[m].tolist()))
        out[names[k]] = {
            "steps": int(m.sum()),
            "episodes": episodes,
            "successes": int(succ[m].sum()),
            "failures": int(fail[m].sum()),
            "truncated": int(trunc[m].sum()),
            "unfinished": episodes - int(ended.sum()),
            **{f"{x}_abs_sum": float(data.get(x).reshape(-1)[m].double().abs().sum()) for x in extras},
            "n_evals_sum": float(evals[m].sum()),
        }
    return out


def _aggregate_stats(per_shard: Sequence[Mapping[str, Mapping]]) -> dict:
    tot: dict[str, dict] = {}
    for stats in per_shard:
        for name, st in stats.items():
            t = tot.setdefault(name, defaultdict(float))
            for key, v in st.items():
                t[key] += v
    out = {}
    for name, t in sorted(tot.items()):
        steps = max(int(t["steps"]), 1)
        out[name] = {k: int(v) for k, v in t.items() if not k.endswith("_sum")}
        for k, v in t.items():
            if k.endswith("_abs_sum"):
                out[name][k[:-len("_abs_sum")] + "_abs_mean"] = v / steps
        out[name]["n_evals_mean"] = t["n_evals_sum"] / steps
    return out


def _read_shard(path: Path) -> TensorDict:
    try:
        data = torch.load(path, map_location="cpu", weights_only=False)  # our own pickled TensorDict
    except Exception as err:  # noqa: BLE001 - any failure means an unreadable shard
        raise ExpertDataError(f"expert data shard {path} is unreadable ({type(err).__name__}: "
                              f"{err}); delete it and re-run collect_expert_data with the same "
                              "arguments to re-collect it") from err
    if not isinstance(data, TensorDict) or ("expert", "solution") not in data.keys(True):
        raise ExpertDataError(f"expert data shard {path} is not an expert-data TensorDict; "
                              "delete it and re-run collect_expert_data with the same arguments")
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
        raise ExpertDataError(f"{path} is unreadable ({type(err).__name__}: {err}); delete "
                              f"{path.parent} or choose another out_dir") from err


def scene_digests(problem: "ProblemDefinition", names: Sequence[str]) -> list[str]:
    """The content hash of each scene (:func:`~torchrl_warmstart.infra.scene_keys.scene_digest`):
    expert data is keyed by what the scenes are, not by their names."""
    from torchrl_warmstart.infra.scene_keys import scene_digest

    return [scene_digest(s) for s in problem.load_scenes(list(names))]


def _redefined(config: dict, old: dict) -> list[str]:
    """The scenes of ``config`` that ``old`` (same settings otherwise) had other content for."""
    rest = {k: v for k, v in config.items() if k != "scene_sha256"}
    if {k: v for k, v in old.items() if k != "scene_sha256"} != rest:
        return []
    before = old.get("scene_sha256") or [None] * len(config["scenes"])
    return [n for n, a, b in zip(config["scenes"], config["scene_sha256"], before) if a != b]


def _say_if_redefined(out: Path, config: dict) -> None:
    """Logs a warning when a dataset beside ``out`` has these settings on other scene content."""
    try:
        siblings = sorted(out.parent.glob("*/" + MANIFEST))
    except OSError:
        return
    for f in siblings:
        try:
            old = json.loads(f.read_text()).get("config") or {}
        except (OSError, ValueError, UnicodeDecodeError, AttributeError):
            continue
        changed = _redefined(config, old)
        if changed:
            log.warning("%s: the same settings, but %s now mean%s other content (%s); that data "
                        "is not reused: collecting anew into %s", f.parent, ", ".join(changed),
                        "s" if len(changed) == 1 else "",
                        "it was keyed by name only" if not old.get("scene_sha256")
                        else "other geometry", out)
            return


def _check_settings(out: Path, config: dict) -> None:
    """Refuses a directory whose manifest (or unfinished collection) has other settings."""
    for name in (MANIFEST, COLLECTION):
        path = out / name
        if not path.is_file():
            continue
        old = _read_json(path).get("config", {})
        changed = _redefined(config, old) if "scene_sha256" in config else []
        if changed:
            how = ("keyed by name only: it cannot be told from other geometry" if not
                   old.get("scene_sha256") else "the name now means other geometry")
            raise ValueError(f"{out} holds expert data of {', '.join(changed)} collected on "
                             f"other content ({how}); reusing it would train on the other "
                             "geometry: use another out_dir or delete this one to start over")
        if old != config:
            diff = sorted(k for k in set(config) | set(old) if config.get(k) != old.get(k))
            raise ExpertDataError(f"{out} holds expert data collected with other settings "
                                  f"(differing: {diff}); use another out_dir or delete this one "
                                  "to start over")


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


def expert_solver_key(solver_cfg: Mapping[str, Any]) -> dict[str, Any]:
    """The part of the solver config that expert data depends on: all of it but the fast
    solver's stop rule (the expert uses ``expert.stop``, never ``solver.stop``), so that
    changing ``solver.stop`` reuses the data.

    Examples:
        >>> expert_solver_key({"max_evals": 100, "stop": {"rule": "cost_below"}})
        {'max_evals': 100}
    """
    return {k: v for k, v in dict(solver_cfg).items() if k != "stop"}


def collect_expert_data(problem: "Problem", track_names: Sequence[str], num_pairs: int,
                        out_dir: str | os.PathLike, seed: int, n_workers: int = 1,
                        shard_size: int = 500, progress_bar: bool = True,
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
        problem: the :class:`~torchrl_warmstart.problems.Problem`; its defining half
            (:class:`~torchrl_warmstart.problems.ProblemDefinition`) collects: its expert
            (``make_expert``) drives its expert env (``expert_env``: random starts). It is
            sent to the workers (a problem pickles as its config groups); its report spec
            names the successes in the log.
        track_names: training scenes (round robin over episodes and shards).
        num_pairs: total pairs to collect.
        out_dir: dataset directory (created).
        seed: non-negative base seed; shard ``i`` depends on ``(seed, i)`` only.
        n_workers: parallel workers; each collects whole shards. With ``executor="local"``
            and ``n_workers=1`` the shards are collected in this process.
        shard_size: pairs per shard (the last shard may be smaller).
        progress_bar: tqdm bar over pairs (advanced per shard with workers).
        executor: where the shards run: ``"local"`` (loky processes that die with this
            one), ``"ray"``, ``"submitit"`` (see :mod:`torchrl_warmstart.infra.executors`), or a
            built :class:`~torchrl_warmstart.infra.executors.TaskExecutor` (left open).
            The shards' bytes do not depend on it.
        executor_options: :func:`~torchrl_warmstart.infra.executors.make_executor` keywords
            (``ray_address``, ``submitit``); submitit's job files default to
            ``out_dir/submitit``.
        lock_timeout_s: how long to wait for another collection into ``out_dir`` (None:
            as long as it takes; 0: refuse at once).

    Returns:
        ``out_dir`` as a :class:`~pathlib.Path`.

    Raises:
        ValueError: on invalid arguments, or when ``out_dir`` already holds data collected
            with different settings (problem, env, solver, expert, scenes, seed, shard size).
        PermissionError: ``out_dir`` is read-only and does not hold the complete dataset.
        DirectoryLockedError: another collection holds ``out_dir`` past ``lock_timeout_s``.

    Examples:
        >>> from torchrl_warmstart.infra.config_files import load_group
        >>> from torchrl_warmstart.problems import make_problem
        >>> p = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"),
        ...                  {"max_evals": 60})
        >>> out = collect_expert_data(p, ["generated_0"], num_pairs=100, out_dir="/tmp/expert",
        ...                           seed=0, shard_size=50, n_workers=2)  # doctest: +SKIP
        >>> len(load_expert_data(out))  # doctest: +SKIP
        100
    """
    from torchrl_warmstart.infra.run_info import config_hash, run_metadata

    if isinstance(track_names, str):
        track_names = [track_names]
    names = [str(n) for n in track_names]
    if not names:
        raise ValueError(f"collect_expert_data needs at least one training {problem.scene_word}")
    if int(num_pairs) < 1 or int(shard_size) < 1:
        raise ValueError(f"num_pairs and shard_size must be >= 1, got {num_pairs}, {shard_size}")
    if int(seed) < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    num_pairs, shard_size, n_workers = int(num_pairs), int(shard_size), max(1, int(n_workers))
    if isinstance(executor, str):
        check_executor(executor)
    config = {"format_version": DATA_FORMAT_VERSION, "problem": problem.name,
              "env": problem.env_cfg,
              "solver": expert_solver_key(problem.solver_cfg),
              "expert": problem.expert_cfg,
              "scenes": names, "seed": int(seed), "shard_size": shard_size,
              "warm_start": "zeros"}
    config = json.loads(json.dumps(config, default=str))
    # fail fast (in this process) on bad scenes or expert settings
    config["scene_sha256"] = scene_digests(problem, names)  # keyed by content, not by name
    problem.make_expert()

    out = Path(out_dir)
    sizes = _shard_sizes(num_pairs, shard_size)
    if not out.exists():
        _say_if_redefined(out, config)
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
            _dispatch(config, problem, out, sizes, todo, stats, names, n_workers, executor,
                      executor_options, progress_bar)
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
    spec = problem.report_spec()
    done_word = spec.done_column if spec is not None else "successes"
    for name, st in manifest["expert_stats"].items():
        # an episode still driving when its shard was full is neither a success nor a failure
        log.info("expert on %-12s: %d steps in %d episodes from random starts: %d %s "
                 "completed, %d failed, %d still driving when the data was complete%s%s",
                 name, st["steps"], st["episodes"], st["successes"], done_word, st["failures"],
                 st["unfinished"], f", {st['truncated']} timed out" if st.get("truncated") else "",
                 "".join(f", {k} {v:.3f}" for k, v in st.items() if k.endswith("_abs_mean")))
    return out


def _dispatch(config: dict, problem: "ProblemDefinition", out: Path, sizes: Sequence[int],
              todo: Sequence[int], stats: dict[int, dict], names: Sequence[str], n_workers: int,
              executor: str | TaskExecutor, executor_options: Mapping[str, Any] | None,
              progress_bar: bool) -> None:
    """Collects the shards ``todo`` (in this process or on the executor) into ``stats``."""
    remaining = sum(sizes[i] for i in todo)
    where = (executor.name if isinstance(executor, TaskExecutor) else executor)
    log.info("collecting %d expert pairs (%d shard(s) of %d, expert %s, %ss %s) into %s on "
             "%s with %d worker(s)%s", remaining, len(todo), config["shard_size"],
             config["expert"], problem.scene_word, ", ".join(names), out, where, n_workers, f" (resuming: {len(stats)} shard(s) present)" if stats else "")
    if len(sizes) < len(names):
        log.warning("only %d shard(s) for %d scenes: scenes %s get no episode; lower shard_size",
                    len(sizes), len(names), names[len(sizes):])
    bar = _pair_bar(sum(sizes), sum(sizes) - remaining, progress_bar)
    try:
        if executor == "local" and n_workers == 1:
            for i in todo:
                stats[i] = _collect_shard(config, problem, i, sizes[i], str(out / shard_name(i)),
                                          on_step=lambda: bar.update(1))
            return
        jobs = [(config, problem, i, sizes[i], str(out / shard_name(i))) for i in todo]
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


def _shard_job(config: dict, problem: "ProblemDefinition", index: int, n_pairs: int, path: str
               ) -> tuple[int, dict]:
    """A worker's job: one whole shard; returns ``(index, stats)``."""
    return index, _collect_shard(config, problem, index, n_pairs, path, in_worker=True)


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
        raise ExpertDataError(f"expert data manifest {mpath} is unreadable ({type(err).__name__}: "
                              f"{err}); delete {out} and re-run collect_expert_data (train: the "
                              "same command) to collect it again") from err
    if not files:
        raise ExpertDataError(f"{mpath} lists no shard; the collection has not finished a shard "
                              "yet (re-run collect_expert_data with the same arguments)")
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
        raise ExpertDataError(f"the shards of {out} do not share one layout ({err})") from err
