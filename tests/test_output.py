"""Output that reads right: the per-lap progress bar moves, the expert's log says what
it completed, the lap profile shows where the starts differ."""
from __future__ import annotations

import contextlib
import io
import logging

import numpy as np

from torchrl_warmstart.config import load_group
from torchrl_warmstart.mpc import ZerosWarmStart
from torchrl_warmstart.problems import make_problem
from torchrl_warmstart.problems.path_tracking.lap_profile import plot_lap_profile, tightest_corners
from torchrl_warmstart.problems.runner import run_episode


def _problem():
    return make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"),
                        load_group("expert", "cobyla"))


def test_the_lap_progress_bar_moves():
    p = _problem()
    env = p.make_env(p.load_scenes(["generated_0"]), seed=0, solver=p.make_solver(budget=20))
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        ep = run_episode(p, env, ZerosWarmStart(25), 0, max_steps=120, progress_bar=True,
                         desc="lap")
    pct = int(ep.records["progress"][-1] * 100)
    assert pct >= 1
    assert f"| {pct}/100 [" in err.getvalue()  # the bar reached the lap's progress
    assert "%/s" not in err.getvalue()  # no rate unit that says nothing


def test_a_completed_lap_ends_its_bar_at_100_of_100():
    from torchrl_warmstart.mpc import PreviousSolutionWarmStart

    p = _problem()
    env = p.make_env(p.load_scenes(["generated_0"]), seed=0, solver=p.make_solver(budget=20))
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        ep = run_episode(p, env, PreviousSolutionWarmStart(), 0, progress_bar=True, desc="lap")
    assert ep.success  # the lap was completed (about 900 steps)
    shown = err.getvalue().split("\r")
    last = [s for s in shown if s.strip()][-1]  # the bar's last state before it was cleared
    assert "| 100/100 [" in last and "100%" in last, last
    assert "%/s" not in err.getvalue()


def test_the_expert_log_counts_what_the_expert_completed(tmp_path, caplog):
    from torchrl_warmstart.learning.expert import collect_expert_data

    p = _problem()
    with caplog.at_level(logging.INFO, logger="torchrl_warmstart"):
        collect_expert_data(p, ["generated_0"], num_pairs=40, out_dir=tmp_path / "d", seed=0,
                            n_workers=1, shard_size=40, progress_bar=False)
    line = next(r.getMessage() for r in caplog.records if r.getMessage().startswith("expert on"))
    assert "laps completed" in line and "still driving when the data was complete" in line
    assert "successes /" not in line and "unfinished" not in line


def test_the_lap_profile_marks_the_tightest_corners(tmp_path):
    p = _problem()
    track = p.load_scenes(["generated_0"])[0]
    corners = tightest_corners(track)
    radius = np.abs(track.curvature_radius())
    assert len(corners) == 3 and corners[0][1] == radius.min()
    rec = {m: {"progress": np.linspace(0, 1, 100), "xte": np.full(100, x),
               "n_evals": np.full(100, e)} for m, x, e in (("zeros", 0.05, 80.0),
                                                           ("learned", 0.02, 50.0))}
    out = plot_lap_profile(track, rec, tmp_path / "p.png", cap=100, failed=["zeros"])
    assert out.read_bytes()[:4] == b"\x89PNG"
