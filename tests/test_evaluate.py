from __future__ import annotations

import json

import numpy as np
import pytest
from omegaconf import OmegaConf

from torchrl_warmstart.config import load_group
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.evaluate import evaluate
from torchrl_warmstart.problems import Episode, make_problem
from torchrl_warmstart.problems.path_tracking.problem import PathTrackingProblem

RECORD_FIELDS = PathTrackingProblem.record_fields
evaluate_laps = evaluate


def _problem():
    return make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"))


def _cfg(**kw):
    c = {"env": OmegaConf.to_container(load_group("env", "f1tenth")),
         "solver": OmegaConf.to_container(load_group("solver", "cobyla")),
         "tracks": ["generated_0"], "methods": ["zeros", "previous"], "caps": [40],
         "seeds": [0, 1], "checkpoint": None, "max_steps": 60, "n_jobs": 1,
         "progress_bar": False, "save_records": True}
    c.update(kw)
    return c


def test_evaluate_writes_records_summary_and_figures(tmp_path):
    summary = evaluate_laps(_cfg(), tmp_path)
    assert len(summary["runs"]) == 4
    agg = {(a["method"], a["cap"]): a for a in summary["aggregate"]}
    assert set(agg) == {("zeros", 40), ("previous", 40)}
    assert agg[("zeros", 40)]["seeds"] == 2
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["meta"]["versions"]["torchrl"].startswith("0.14")
    assert on_disk["meta"]["config_hash"]
    csv = tmp_path / "laps" / "generated_0" / "previous_cap40_seed1.csv"
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape == (60, len(RECORD_FIELDS))
    assert np.all(data[:, RECORD_FIELDS.index("n_evals")] <= 40)
    for png in ("paths_generated_0_cap40.png", "evals_hist_generated_0_cap40.png",
                "lap_profile_generated_0_cap40.png", "overview.png"):
        assert (tmp_path / png).read_bytes()[:4] == b"\x89PNG"
    # the verdict: no learned start here, and summary.md says so
    md = (tmp_path / "summary.md").read_text()
    assert "no learned start in this evaluation" in md and "| previous | 2/2 |" in md
    # the console counts what the report counts: segments driven, not laps
    from torchrl_warmstart.problems import make_problem
    from torchrl_warmstart.config import load_group

    line = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla")).log_line(
        agg[("zeros", 40)])
    assert "driven 2/2 segments (max_steps; laps 0/2)" in line
    # a 60-step segment: not a lap, but completed (the car stayed on the track)
    for r in summary["runs"]:
        assert r["steps"] == 60 and not r["lap_completed"] and not r["off_track"]
        assert r["completed"]
    assert agg[("zeros", 40)]["completed"] == 2 and agg[("zeros", 40)]["laps_completed"] == 0


def test_segment_that_leaves_the_track_is_not_completed():
    rec = {k: np.zeros(3) for k in RECORD_FIELDS}
    off = Episode(rec, success=False, failure=True, truncated=False)
    cut = Episode(rec, success=False, failure=False, truncated=True)
    slow = Episode(rec, success=False, failure=False, truncated=False)
    assert not off.completed and cut.completed and not slow.completed
    p = _problem()
    assert p.summarize(cut)["completed"] and not p.summarize(slow)["completed"]


def test_finished_episodes_are_kept_and_a_rerun_resumes(tmp_path):
    first = evaluate(_cfg(methods=["zeros"], seeds=[0]), tmp_path)
    row = tmp_path / "laps" / "generated_0" / "zeros_cap40_seed0.json"
    mtime = row.stat().st_mtime_ns
    again = evaluate(_cfg(methods=["zeros", "previous"], seeds=[0]), tmp_path)
    assert row.stat().st_mtime_ns == mtime  # the finished episode was not run again
    assert again["runs"][0] == first["runs"][0]
    assert {r["method"] for r in again["runs"]} == {"zeros", "previous"}


def test_bad_inputs_fail_before_the_first_episode(tmp_path):
    for kw, match in (({"tracks": ["generated_0", "Monza"]}, "Monza"), ({"caps": [0]}, "caps"),
                      ({"caps": 60}, "must be a list"), ({"seeds": []}, "seeds is empty"),
                      ({"max_steps": 0}, "max_steps"), ({"tracks": "generated_0"}, "must be a list")):
        with pytest.raises((ConfigError, FileNotFoundError), match=match):
            evaluate(_cfg(**kw), tmp_path / "bad")
        assert not (tmp_path / "bad" / "laps").exists()


def test_checkpoint_of_another_problem_is_refused(tmp_path):
    from torchrl_warmstart.learning.checkpoint import save_checkpoint
    from torchrl_warmstart.learning.policy import make_policy

    nav_like = make_policy(24, 25, [0.6, 5.0], hidden=(8,))
    save_checkpoint(tmp_path / "nav.pt", nav_like)
    with pytest.raises(ConfigError, match="does not fit"):
        evaluate(_cfg(methods=["learned"], checkpoint=str(tmp_path / "nav.pt")), tmp_path / "o")


def test_seeds_change_the_noise_not_the_setup(tmp_path):
    summary = evaluate_laps(_cfg(methods=["zeros"], seeds=[0, 1], save_records=False), tmp_path)
    a, b = summary["runs"]
    assert a["xte_abs_mean"] != b["xte_abs_mean"]


def test_learned_without_checkpoint_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="checkpoint"):
        evaluate_laps(_cfg(methods=["learned"]), tmp_path)
    with pytest.raises(ConfigError, match="unknown warm start 'ours'"):
        evaluate_laps(_cfg(methods=["ours"]), tmp_path)


def test_missing_checkpoint_names_the_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.pt"):
        evaluate_laps(_cfg(methods=["learned"], checkpoint=str(tmp_path / "nope.pt")), tmp_path)


def test_reported_step_time_is_the_controllers_whole_step():
    n = 4
    rec = {k: np.zeros(n) for k in RECORD_FIELDS}
    rec["solve_time"] = np.full(n, 0.004)
    rec["policy_time"] = np.full(n, 0.001)
    rec["step_time"] = np.full(n, 0.006)  # observation + warm start + query + solve
    s = _problem().summarize(Episode(rec, True, False, False))
    assert s["solve_time_ms_mean"] == pytest.approx(6.0)
    assert s["solver_time_ms_mean"] == pytest.approx(4.0)
    assert s["policy_time_ms_mean"] == pytest.approx(1.0)
    # records saved before the whole step was recorded: solve + inference
    del rec["step_time"]
    assert _problem().summarize(Episode(rec, True, False, False))["solve_time_ms_mean"] \
        == pytest.approx(5.0)


def test_warmstart_group_selects_methods_and_requires_a_checkpoint(tmp_path):
    from hydra import compose, initialize_config_dir
    from omegaconf.errors import InterpolationToMissingValueError

    conf = str(__import__("pathlib").Path(__file__).resolve().parents[1] / "conf")
    with initialize_config_dir(config_dir=conf, version_base="1.3"):
        assert list(compose("evaluate", overrides=["warmstart=previous"]).methods) == ["previous"]
        cfg = compose("evaluate", overrides=["warmstart=learned", f"output_dir={tmp_path}"])
    with pytest.raises(InterpolationToMissingValueError, match="warmstart.checkpoint"):
        evaluate_laps(cfg, tmp_path)


def test_a_corrupt_checkpoint_fails_before_any_episode(tmp_path):
    bad = tmp_path / "policy.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(Exception, match="policy.pt"):
        evaluate(_cfg(methods=["zeros", "learned"], checkpoint=str(bad)), tmp_path / "out")
    assert not (tmp_path / "out" / "laps").exists()  # no lap ran, nothing half-written


def test_the_python_api_works_from_any_directory(tmp_path):
    """README's example: configs resolve from the package, not the working directory."""
    import subprocess
    import sys

    code = ("from torchrl.envs.utils import check_env_specs\n"
            "from torchrl_warmstart.config import load_group\n"
            "from torchrl_warmstart.problems import make_problem\n"
            "from torchrl_warmstart.mpc import PreviousSolutionWarmStart\n"
            "p = make_problem(load_group('env', 'f1tenth'), load_group('solver', 'cobyla'))\n"
            "env = p.make_env(p.load_scenes(['generated_0']), seed=0)\n"
            "check_env_specs(env)\n"
            "r = env.rollout(5, PreviousSolutionWarmStart())\n"
            "print(int(r['next', 'mpc', 'n_evals'].max()))\n")
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert 1 <= int(res.stdout.strip().splitlines()[-1]) <= 100


def test_every_job_warms_up_untimed_before_its_timed_episodes(tmp_path, monkeypatch):
    """Compilation is never charged to the first method: each job drives a few untimed
    steps first, and the timed episodes' records are what they are without it."""
    import torchrl_warmstart.evaluate as ev
    from torchrl_warmstart.problems.runner import run_episode

    calls = []

    def counting(*args, **kw):
        calls.append(kw.get("max_steps"))
        return run_episode(*args, **kw)

    monkeypatch.setattr(ev, "run_episode", counting)
    summary = evaluate(_cfg(methods=["zeros", "previous"], seeds=[0], max_steps=20), tmp_path / "a")
    assert calls == [ev.WARMUP_STEPS, 20, ev.WARMUP_STEPS, 20]
    monkeypatch.setattr(ev, "WARMUP_STEPS", 0)
    cold = evaluate(_cfg(methods=["zeros", "previous"], seeds=[0], max_steps=20), tmp_path / "b")
    for a, b in zip(summary["runs"], cold["runs"]):
        assert (a["method"], a["n_evals_mean"], a["xte_abs_mean"]) == \
            (b["method"], b["n_evals_mean"], b["xte_abs_mean"])


def test_a_timed_episode_starts_on_a_settled_heap():
    """The objects alive before an episode are frozen, so a full collection of the
    import heap is never charged to the step it happens to fall in; garbage cycles made
    before the episode are collected first, not frozen."""
    import gc
    import weakref

    from torchrl_warmstart.config.warmstarts import make_warmstart
    from torchrl_warmstart.problems.runner import run_episode

    class Node:
        pass

    problem = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"))
    env = problem.make_env(problem.load_scenes(["generated_0"]), seed=0,
                           solver=problem.make_solver(budget=5))
    policy = make_warmstart("zeros", 25, control_dim=2)
    gc.unfreeze()
    gc.disable()  # no automatic collection until the episode's own
    try:
        cycle = Node()
        cycle.self = cycle  # garbage only the cyclic collector frees
        dead = weakref.ref(cycle)
        del cycle
        alive = len(gc.get_objects())
        ep = run_episode(problem, env, policy, 0, max_steps=3)
        assert ep.steps == 3
        assert dead() is None, "a garbage cycle made before the episode was frozen, not freed"
        assert gc.get_freeze_count() >= 0.9 * alive
    finally:
        gc.enable()
        gc.unfreeze()
