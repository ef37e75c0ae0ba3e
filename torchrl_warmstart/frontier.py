"""``python -m torchrl_warmstart.frontier``: the effort-quality frontier of each warm start.

Two measurements, one per question:

- **Closed loop** (does a start buy the same laps for less time?): full laps of every
  warm start at a ladder of evaluation caps (default 1, 5, 10, 25, 50, 100, 200) on
  ``scenes``; per (method, cap), the mean time per step (solver + policy inference),
  the mean |xte|, the laps completed and the evaluations per solve.
- **Open loop anytime profile** (how fast does a start approach the answer?): a fixed,
  seeded set of states sampled from a previous-solution MPC drive of each
  ``anytime.scenes`` track (zero-shot by default); for every state and start, the best
  cost after ``k`` evaluations (``k`` in ``anytime.evals``) divided by a reference cost,
  in the style of More and Wild's data profiles. The reference is the best of a long
  expert solve (``anytime.reference_cap`` evaluations from zeros, no early stop) and of
  every start's best within the largest ``k``, so a ratio is never below 1.

The best cost after ``k`` evaluations is the cost a solve capped at ``k`` returns with
early stop off (COBYLA is deterministic), so the profile needs only the public
``Solver.solve``; a per-evaluation callback in the solver would make it one solve per
(state, start) instead of one per ladder rung.

The headline: the **speed-up at equal quality**, the time per step of ``baseline`` at
``reference_cap`` divided by that of ``candidate`` at the smallest cap whose laps and
mean |xte| are no worse (``learned`` vs ``previous`` at cap 100 by default).

Writes into ``output_dir``: ``frontier.json`` (both tables, the headline, the config,
versions and seed), ``frontier_closed_loop.csv``, ``frontier_anytime.csv`` and
``frontier.png``.

Examples:
    >>> rows = [{"method": "previous", "cap": 100, "solve_time_ms_mean": 3.0,
    ...          "xte_abs_mean": 0.03, "laps_completed": 2},
    ...         {"method": "learned", "cap": 10, "solve_time_ms_mean": 0.5,
    ...          "xte_abs_mean": 0.05, "laps_completed": 2},
    ...         {"method": "learned", "cap": 25, "solve_time_ms_mean": 0.75,
    ...          "xte_abs_mean": 0.03, "laps_completed": 2}]
    >>> speedup_at_equal_quality(rows, "previous", "learned", 100)["speedup"]
    4.0
"""
from __future__ import annotations

if __name__ == "__main__":  # --help answers before the heavy imports (no torch for the help)
    from torchrl_warmstart.cli import exit_if_help

    exit_if_help("frontier")

import json
import logging
from collections import defaultdict
from pathlib import Path
from typing import Any, Mapping, Sequence

import hydra
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import step_mdp

from torchrl_warmstart.infra.io import atomic_write, write_csv
from torchrl_warmstart.infra.logging import get_logger
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.infra.scene_keys import SCENE_COLUMN
from torchrl_warmstart.problems.path_tracking.query import PathTrackingQuery
from torchrl_warmstart.problems import Problem, make_problem
from torchrl_warmstart.problems.runner import run_episode
from torchrl_warmstart.infra.config_files import command_defaults
from torchrl_warmstart.config.warmstarts import make_warmstart, start_overrides
from torchrl_warmstart.infra.run_info import run_metadata
from torchrl_warmstart.infra.run_dirs import (accept_output_dir, cli_errors,
                                              command_output_dir, report_output_dir)

__all__ = ["closed_loop_ladder", "sample_states", "resolve_scene_keys", "anytime_profile", "speedup_at_equal_quality",
           "validate_frontier", "run_frontier", "main", "CLOSED_LOOP_FIELDS", "ANYTIME_FIELDS"]

log = get_logger(__name__)

#: columns of ``frontier_closed_loop.csv`` (one row per method and cap, over tracks)
CLOSED_LOOP_FIELDS = ("method", "cap", "tracks", "laps_completed", "solve_time_ms_mean",
                      "policy_time_ms_mean", "n_evals_mean", "n_evals_max", "xte_abs_mean",
                      "progress_mean")
#: columns of ``frontier_anytime.csv`` (one row per method and evaluation budget)
ANYTIME_FIELDS = ("method", "evals", "states", "ratio_median", "ratio_q25", "ratio_q75",
                  "n_evals_max")


# ----------------------------------------------------------------------------- policies
def _policies(c: Mapping) -> dict[str, TensorDictModuleBase]:
    """One warm-start module per method (the learned one loaded once)."""
    c = {**command_defaults("frontier"), **c}  # the keys a config built in Python leaves out
    horizon = int(c["solver"]["horizon"])
    learned = None
    if "learned" in c["methods"]:
        if not c.get("checkpoint"):
            raise ConfigError("methods contains 'learned' but checkpoint is null; pass "
                              "checkpoint=PATH/TO/policy.pt (or warmstart=classical)")
        from torchrl_warmstart.learning.checkpoint import load_policy

        learned = load_policy(c["checkpoint"])  # a pretrained: name or a policy.pt path
        if c["fast_inference"]:  # its numpy twin, built once for every cap
            learned = make_warmstart("learned", horizon, policy=learned, fast_inference=True)
    return {m: make_warmstart(m, horizon, policy=learned) for m in c["methods"]}


# ----------------------------------------------------------------------------- closed loop
def closed_loop_ladder(c: Mapping, policies: Mapping[str, TensorDictModuleBase],
                       bar=None, problem: Problem | None = None
                       ) -> tuple[list[dict], list[dict]]:
    """Full laps of every (track, method, cap); returns ``(per_lap_rows, per_method_cap_rows)``.

    Args:
        c: the resolved ``frontier`` config (``env``, ``solver``, ``scenes``, ``caps``,
            ``seed``, ``max_steps``).
        policies: warm starts by method name.
        bar: an optional tqdm bar advanced once per lap.
        problem: the run's problem (:func:`run_frontier` builds it once); default: built
            from ``c``'s ``env`` and ``solver`` groups.
    """
    c = resolve_scene_keys(c)
    problem = _problem_of(c, problem)
    tracks = problem.load_scenes(list(c["scenes"]))
    seed = int(c["seed"])
    laps = []
    for track in tracks:
        for method, policy in policies.items():
            for cap in c["caps"]:
                solver = problem.make_solver(budget=int(cap), **start_overrides(
                    problem.solver_cfg.get("stop"), method))
                env = problem.make_env([track], seed=seed, solver=solver)
                lap = run_episode(problem, env, policy, seed, max_steps=c.get("max_steps"),
                                  meta={SCENE_COLUMN: track.name, "method": method, "cap": int(cap),
                                        "seed": seed})
                row = problem.summarize(lap)
                row["n_evals_max"] = int(lap.records["n_evals"].max())
                laps.append(row)
                if bar is not None:
                    bar.update(1)
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in laps:
        groups[(r["method"], r["cap"])].append(r)
    table = []
    for (method, cap), rs in groups.items():
        table.append({
            "method": method, "cap": int(cap), "tracks": len(rs),
            "laps_completed": int(sum(r["lap_completed"] for r in rs)),
            "solve_time_ms_mean": float(np.mean([r["solve_time_ms_mean"] for r in rs])),
            "policy_time_ms_mean": float(np.mean([r["policy_time_ms_mean"] for r in rs])),
            "n_evals_mean": float(np.mean([r["n_evals_mean"] for r in rs])),
            "n_evals_max": int(max(r["n_evals_max"] for r in rs)),
            "xte_abs_mean": float(np.mean([r["xte_abs_mean"] for r in rs])),
            "progress_mean": float(np.mean([r["progress"] for r in rs])),
        })
    order = {m: i for i, m in enumerate(policies)}
    table.sort(key=lambda r: (order[r["method"]], r["cap"]))
    return laps, table


def speedup_at_equal_quality(table: Sequence[Mapping], baseline: str, candidate: str,
                             reference_cap: int) -> dict[str, Any]:
    """The smallest cap at which ``candidate`` matches ``baseline`` at ``reference_cap``.

    "Matches" means at least as many laps completed and a mean |xte| no larger. The
    speed-up is the ratio of the mean times per step (inference included).

    Returns:
        ``{"baseline", "candidate", "reference_cap", "baseline_ms", "cap", "candidate_ms",
        "speedup"}``; ``cap``, ``candidate_ms`` and ``speedup`` are ``None`` when no cap
        of the ladder matches (or a method is missing).
    """
    out: dict[str, Any] = {"baseline": baseline, "candidate": candidate,
                           "reference_cap": int(reference_cap), "baseline_ms": None,
                           "cap": None, "candidate_ms": None, "speedup": None}
    base = [r for r in table if r["method"] == baseline and int(r["cap"]) == int(reference_cap)]
    if not base:
        return out
    b = base[0]
    out["baseline_ms"] = float(b["solve_time_ms_mean"])
    for r in sorted((r for r in table if r["method"] == candidate), key=lambda r: int(r["cap"])):
        if r["laps_completed"] >= b["laps_completed"] and r["xte_abs_mean"] <= b["xte_abs_mean"]:
            out["cap"] = int(r["cap"])
            out["candidate_ms"] = float(r["solve_time_ms_mean"])
            out["speedup"] = float(b["solve_time_ms_mean"] / r["solve_time_ms_mean"])
            break
    return out


# ----------------------------------------------------------------------------- open loop
def _problem_of(c: Mapping, problem: Problem | None) -> Problem:
    """``problem``, or the one of ``c``'s ``env`` and ``solver`` groups when none is given."""
    return problem if problem is not None else make_problem(c["env"], c["solver"])


def sample_states(c: Mapping, bar=None, problem: Problem | None = None
                  ) -> list[tuple[TensorDictBase, PathTrackingQuery]]:
    """The fixed, seeded states of the anytime profile, with the TensorDict each start reads.

    On each ``anytime.scenes`` track, a previous-solution MPC (cap ``anytime.sample_cap``)
    drives ``anytime.drive_steps`` steps from rest (or until it leaves the track); then
    ``anytime.states_per_track`` of the visited steps (after the first ``anytime.skip``)
    are drawn without replacement with ``anytime.seed``. Each sample keeps the observation
    and the previous solution at that step, so every warm start, the learned one included,
    sees exactly what it would see in closed loop. ``problem``: as in
    :func:`closed_loop_ladder`.
    """
    c = resolve_scene_keys(c)
    a = c["anytime"]
    problem = _problem_of(c, problem)
    rng = np.random.default_rng(int(a["seed"]))
    prev = make_warmstart("previous")
    samples = []
    for track in problem.load_scenes(list(a["scenes"])):
        solver = problem.make_solver(budget=int(a["sample_cap"]))
        env = problem.make_env([track], seed=int(a["seed"]), solver=solver)
        env.set_seed(int(a["seed"]))
        td = env.reset()
        visited = []
        with torch.no_grad():
            for _ in range(int(a["drive_steps"])):
                visited.append((td.clone(), env.base_env.mpc_query()))
                td = env.step(prev(td))
                if bool(td.get(("next", "done"))):
                    break
                td = step_mdp(td)
        pool = visited[int(a["skip"]):]
        if not pool:
            raise ConfigError(f"anytime: the drive on {track.name} left the track within "
                              f"anytime.skip={a['skip']} steps; lower anytime.skip")
        k = min(int(a["states_per_track"]), len(pool))
        samples += [pool[i] for i in sorted(rng.choice(len(pool), size=k, replace=False))]
        if bar is not None:
            bar.update(1)
    return samples


def anytime_profile(c: Mapping, samples: Sequence[tuple[TensorDictBase, PathTrackingQuery]],
                    policies: Mapping[str, TensorDictModuleBase], bar=None,
                    problem: Problem | None = None
                    ) -> tuple[dict[str, np.ndarray], np.ndarray, list[dict]]:
    """Best cost after each ``anytime.evals`` budget, per state and start, over a reference.

    Returns:
        ``(ratios, reference, table)``: ``ratios[method]`` is ``(states, budgets)``,
        ``reference`` the ``(states,)`` reference costs, ``table`` the quartiles of the
        ratio per (method, budget) (:data:`ANYTIME_FIELDS`). ``problem``: as in
        :func:`closed_loop_ladder`.
    """
    a = c["anytime"]
    problem = _problem_of(c, problem)
    budgets = sorted(int(k) for k in a["evals"])
    solvers = {k: problem.make_solver(budget=k, stop=None) for k in budgets}
    expert = problem.make_solver(budget=int(a["reference_cap"]), stop=None)
    horizon = int(c["solver"]["horizon"])
    best = {m: np.empty((len(samples), len(budgets))) for m in policies}
    n_max = {m: np.zeros(len(budgets), dtype=np.int64) for m in policies}
    reference = np.empty(len(samples))
    with torch.no_grad():
        for i, (td, query) in enumerate(samples):
            reference[i] = expert.solve(query, np.zeros((horizon, 2))).cost
            for m, policy in policies.items():
                guess = policy(td.clone()).get("action").detach().cpu().numpy().astype(np.float64)
                for j, k in enumerate(budgets):
                    res = solvers[k].solve(query, guess)
                    best[m][i, j] = res.cost
                    n_max[m][j] = max(n_max[m][j], res.n_evals)
            if bar is not None:
                bar.update(1)
    floor = np.minimum(reference, np.min([b[:, -1] for b in best.values()], axis=0))
    floor = np.maximum(floor, 1e-12)
    ratios = {m: b / floor[:, None] for m, b in best.items()}
    table = []
    for m, r in ratios.items():
        for j, k in enumerate(budgets):
            q25, q50, q75 = np.percentile(r[:, j], [25, 50, 75])
            table.append({"method": m, "evals": k, "states": len(samples), "ratio_median": float(q50),
                          "ratio_q25": float(q25), "ratio_q75": float(q75),
                          "n_evals_max": int(n_max[m][j])})
    return ratios, floor, table


# ----------------------------------------------------------------------------- outputs
def resolve_scene_keys(c: Mapping[str, Any]) -> dict:
    """A copy of ``c`` with the deprecated ``tracks`` / ``anytime.tracks`` moved into
    ``scenes`` / ``anytime.scenes`` (one warning line each).

    Examples:
        >>> resolve_scene_keys({"tracks": ["IMS"], "anytime": {"scenes": ["IMS"]}})["scenes"]
        ['IMS']
    """
    from torchrl_warmstart.cli import resolve_scene_alias

    c = dict(c)
    resolve_scene_alias(c, "scenes", "tracks")
    if isinstance(c.get("anytime"), Mapping):
        c["anytime"] = dict(c["anytime"])
        resolve_scene_alias(c["anytime"], "scenes", "tracks", where="anytime.")
    return c


def validate_frontier(c: Mapping[str, Any], problem: Problem | None = None) -> Problem:
    """Checks a frontier config before the first lap; raises :class:`ConfigError`.

    Unknown top-level keys, the methods, caps and checkpoint (its problem and its fit to
    the env, as :func:`~torchrl_warmstart.evaluate.validate_evaluation` checks them for
    ``evaluate``), ``candidate`` / ``baseline`` (warm-start names), ``reference_cap`` (one
    of ``caps``) and the anytime profile's scenes, budgets and counts; the deprecated ``tracks`` keys are
    moved to ``scenes`` (:func:`resolve_scene_keys`).

    Returns:
        The problem it validated with (``problem``, or the one of ``c``'s groups).
    """
    from torchrl_warmstart.infra.config_checks import FRONTIER_KEYS, check_known_keys
    from torchrl_warmstart.evaluate import validate_evaluation
    from torchrl_warmstart.config.warmstarts import WARMSTARTS

    check_known_keys(c, FRONTIER_KEYS, "frontier")
    c = resolve_scene_keys(c)
    problem = _problem_of(c, problem)
    validate_evaluation({"scenes": c["scenes"], "methods": c["methods"], "caps": c["caps"],
                         "seeds": [c["seed"]], "checkpoint": c.get("checkpoint"),
                         "max_steps": c.get("max_steps")}, problem)
    for key in ("candidate", "baseline"):
        if c[key] not in WARMSTARTS:
            raise ConfigError(f"{key}={c[key]!r} is not a warm start; choose from {WARMSTARTS}")
    caps = [int(k) for k in c["caps"]]
    if int(c["reference_cap"]) not in caps:
        raise ConfigError(f"reference_cap={c['reference_cap']} is not in caps={caps}: the "
                          "headline compares the baseline at that cap; add it to caps or pick "
                          "one of them")
    a = c["anytime"]
    problem.load_scenes(list(a["scenes"]))
    evals = [int(k) for k in a["evals"]]
    if not evals or min(evals) < 1:
        raise ConfigError(f"anytime.evals={evals}: give at least one budget, each >= 1")
    for key in ("states_per_track", "drive_steps", "sample_cap", "reference_cap"):
        if int(a[key]) < 1:
            raise ConfigError(f"anytime.{key}={a[key]} must be >= 1")
    if int(a["skip"]) < 0:
        raise ConfigError(f"anytime.skip={a['skip']} must be >= 0")
    return problem


def _take_output_dir(out: Path, overwrite: bool) -> None:
    """Only a frontier's own directory, and an earlier frontier's results only with
    ``overwrite=true`` (a frontier does not resume: it would replace them)."""
    from torchrl_warmstart.infra.ownership import check_dir_owned, take_output_dir

    fix = "choose another output_dir= (a new or empty directory)"
    found = check_dir_owned(out, "frontier", "output_dir", overwrite, fix=fix)
    if found and not overwrite and (out / "frontier.json").is_file():
        raise ConfigError(f"output_dir {out} holds an earlier frontier ({out / 'frontier.json'}); "
                          f"re-running would replace it: {fix}, or pass overwrite=true to "
                          "replace it")
    take_output_dir(out, "frontier", "output_dir", overwrite, fix=fix)


def run_frontier(cfg: DictConfig | Mapping[str, Any], output_dir: str | Path,
                 on_accept: Any = None) -> dict:
    """Runs both measurements and writes the JSON, the two CSV tables and the figure.

    Everything is validated first (:func:`validate_frontier`), then ``output_dir`` is taken:
    a new or empty directory, or an earlier frontier's with ``overwrite=true`` (anything
    else is refused: :mod:`~torchrl_warmstart.infra.ownership`); ``on_accept`` is then
    called with ``output_dir`` (the entry point writes Hydra's record there).
    """
    from tqdm.auto import tqdm

    from torchrl_warmstart.report.figures.frontier import frontier_figure

    from torchrl_warmstart.config.builders import with_problem_groups

    c = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    c = with_problem_groups(c)  # no solver group given: the env's problem's own
    out = Path(output_dir)
    # the keys a config built in Python leaves out: conf/frontier.yaml's values (after the
    # deprecated tracks= moved to scenes=, which the declared scenes must not contradict)
    c = resolve_scene_keys({**command_defaults("frontier"), **resolve_scene_keys(c)})
    problem = make_problem(c["env"], c["solver"])  # the one problem of this run
    if problem.name == "navigation":
        return _run_navigation_frontier(c, out, on_accept, problem)
    validate_frontier(c, problem)
    from torchrl_warmstart.infra.config_checks import check_output_location

    check_output_location(out, "output_dir", need_bytes=1 << 20)
    caps = [int(k) for k in c["caps"]]
    _take_output_dir(out, bool(c["overwrite"]))
    if on_accept is not None:
        on_accept(out)
    policies = _policies(c)
    torch.manual_seed(int(c["seed"]))
    a = c["anytime"]
    n_jobs = (len(c["scenes"]) * len(policies) * len(caps) + len(a["scenes"])
              + len(a["scenes"]) * int(a["states_per_track"]))
    bar = tqdm(total=n_jobs, desc="frontier", disable=not c["progress_bar"])
    laps, table = closed_loop_ladder(c, policies, bar=bar, problem=problem)
    samples = sample_states(c, bar=bar, problem=problem)
    bar.total = bar.n + len(samples)  # a drive that leaves the track gives fewer states
    ratios, reference, anytime = anytime_profile(c, samples, policies, bar=bar, problem=problem)
    bar.close()
    headline = speedup_at_equal_quality(table, str(c["baseline"]), str(c["candidate"]),
                                        int(c["reference_cap"]))
    budgets = sorted(int(k) for k in a["evals"])
    result = {
        "headline": headline, "closed_loop": table, "laps": laps, "anytime": anytime,
        "anytime_ratios": {m: r.tolist() for m, r in ratios.items()},
        "anytime_reference": reference.tolist(), "anytime_evals": budgets,
        "config": c, "meta": run_metadata(c, seed=int(c["seed"])),
    }
    atomic_write(out / "frontier.json",
                 lambda p: p.write_text(json.dumps(result, indent=2, default=str)))
    write_csv(out / "frontier_closed_loop.csv", table, CLOSED_LOOP_FIELDS)
    write_csv(out / "frontier_anytime.csv", anytime, ANYTIME_FIELDS)
    frontier_figure(table, ratios, budgets, out / "frontier.png",
                    taus=[float(t) for t in a["taus"]], headline=headline)
    return result


def _requested_scenes(c: dict) -> list[str] | None:
    """``scenes=[...]`` when the user set it: the ladder's maps (``scenes`` is the word every
    command takes). ``None`` when it is still ``conf/frontier.yaml``'s default, whose race
    tracks are the path-tracking ladder's, not maps."""
    from omegaconf import OmegaConf

    from torchrl_warmstart.infra.config_files import conf_dir

    scenes = c.get("scenes")
    if not scenes:
        return None
    default = OmegaConf.load(conf_dir() / "frontier.yaml").get("scenes")
    return None if list(scenes) == list(default or []) else [str(s) for s in scenes]


def _run_navigation_frontier(c: dict, out: Path, on_accept: Any = None,
                             problem: Problem | None = None) -> dict:
    """The MPPI sample ladder (:mod:`torchrl_warmstart.mppi_frontier`) for ``env=nav``."""
    from tqdm.auto import tqdm

    from torchrl_warmstart.infra.config_checks import (FRONTIER_KEYS, check_known_keys,
                                                 check_output_location)
    from torchrl_warmstart.evaluate import validate_evaluation
    from torchrl_warmstart.mppi_frontier import run_navigation_frontier

    check_known_keys(c, FRONTIER_KEYS, "frontier")
    problem = _problem_of(c, problem)
    maps = list(c["nav_maps"] or _requested_scenes(c) or problem.scene_names("test"))
    seeds = list(c["seeds"] or [c["seed"]])
    validate_evaluation({"scenes": maps, "methods": c["methods"], "caps": c["caps"],
                         "seeds": seeds, "checkpoint": c.get("checkpoint"),
                         "max_steps": c.get("max_steps")}, problem)
    if int(c["reference_cap"]) not in [int(k) for k in c["caps"]]:
        raise ConfigError(f"reference_cap={c['reference_cap']} is not in caps={list(c['caps'])}: "
                          "the headline compares the baseline at that K; add it to caps")
    check_output_location(out, "output_dir", need_bytes=1 << 20)
    if on_accept is not None:
        on_accept(out)
    policies = _policies(c)
    scenes = problem.load_scenes(maps)
    n = sum(problem.num_starts(s) for s in scenes) * len(seeds) * len(policies) * len(c["caps"])
    bar = tqdm(total=n, desc="mppi frontier", unit="episode",
               disable=not c["progress_bar"])
    c = {**c, "nav_maps": maps, "seeds": seeds}
    result = run_navigation_frontier(c, policies, out, bar=bar, problem=problem)
    bar.close()
    return result


def _print_summary(result: Mapping) -> None:
    if "table" in result:  # the MPPI sample ladder (env=nav)
        from torchrl_warmstart.mppi_frontier import format_ladder

        print(format_ladder(result["table"], result["headline"]))
        return
    for r in result["closed_loop"]:
        print(f"{r['method']:>9s} cap {r['cap']:4d}: {r['solve_time_ms_mean']:7.3f} ms/step "
              f"(policy {r['policy_time_ms_mean']:.3f}), {r['n_evals_mean']:6.1f} evals, "
              f"|xte| {r['xte_abs_mean']:.4f} m, laps {r['laps_completed']}/{r['tracks']}")
    for r in result["anytime"]:
        print(f"{r['method']:>9s} k={r['evals']:4d}: best/ref median {r['ratio_median']:.3f} "
              f"[{r['ratio_q25']:.3f}, {r['ratio_q75']:.3f}] over {r['states']} states")
    h = result["headline"]
    methods = {r["method"] for r in result["closed_loop"]}
    if h["candidate"] not in methods or h["baseline"] not in methods:
        print(f"speed-up at equal quality: needs both {h['candidate']!r} and {h['baseline']!r} in "
              f"methods (a learned start: warmstart=all warmstart.checkpoint=PATH)")
    elif h["baseline_ms"] is None:
        print(f"speed-up at equal quality: reference_cap={h['reference_cap']} is not in caps")
    elif h["speedup"] is None:
        print(f"speed-up at equal quality: {h['candidate']} never matches {h['baseline']} at "
              f"cap {h['reference_cap']} on this ladder")
    else:
        print(f"speed-up at equal quality: {h['candidate']} at cap {h['cap']} "
              f"({h['candidate_ms']:.3f} ms/step) matches {h['baseline']} at cap "
              f"{h['reference_cap']} ({h['baseline_ms']:.3f} ms/step): {h['speedup']:.2f}x")


@hydra.main(config_path="../conf", config_name="frontier", version_base="1.3")
@cli_errors(resume="the frontier is not resumable: rerun the same command to start it again")
def main(cfg: DictConfig) -> None:
    """Hydra entry point: prints both tables and the headline."""
    from torchrl_warmstart.infra.config_checks import check_threads

    logging.getLogger("torchrl_warmstart").setLevel(logging.INFO)
    torch.set_num_threads(check_threads(cfg["threads"]))
    out = command_output_dir(cfg)  # output_dir, else hydra.run.dir (a multirun: the job's)
    _print_summary(run_frontier(cfg, out, on_accept=lambda d: accept_output_dir(d, cfg)))
    report_output_dir(out)


if __name__ == "__main__":
    main()
