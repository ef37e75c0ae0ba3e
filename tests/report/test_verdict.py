"""The verdict after a run (report/verdict.py): the table, summary.md and overview.png."""
from __future__ import annotations

import math

import numpy as np

from torchrl_warmstart.config import load_group
from torchrl_warmstart.problems import get_problem_class, make_problem
from torchrl_warmstart.report.verdict import (MIN_PAIRS, budget_label, verdict_tables,
                                              write_verdict)

PT = get_problem_class("path_tracking").report_spec()
NAV = get_problem_class("navigation").report_spec()


def _rows(evals: dict[str, float], n_tracks: int, seeds=(0, 1), fail=(), cap=100):
    rng = np.random.default_rng(0)
    rows = []
    for t in range(n_tracks):
        for s in seeds:
            for m, e in evals.items():
                rows.append({"track": f"T{t}", "method": m, "cap": cap, "seed": s,
                             "lap_completed": (m, t) not in fail,
                             "n_evals_mean": e + rng.normal(0, 1.0),
                             "solve_time_ms_mean": e / 100, "policy_time_ms_mean": 0.1,
                             "xte_abs_mean": 0.03})
    return rows


def test_a_clear_win_gets_ratios_p_values_and_a_verdict_that_says_so():
    rows = _rows({"zeros": 80.0, "previous": 60.0, "learned": 50.0}, n_tracks=4)
    (t,) = verdict_tables(rows, PT, {"train": [], "zero-shot": [f"T{i}" for i in range(4)]})
    assert t["split"] == "zero-shot" and t["ours"] == "learned"
    assert t["methods"]["learned"]["done"] == 8 and t["methods"]["learned"]["episodes"] == 8
    r = t["ratios"]["previous"]["effort"]
    assert r["n"] == 8 >= MIN_PAIRS and abs(r["ratio"] - 50 / 60) < 0.02 and r["p"] < 0.05
    assert "needs fewer evaluations than previous" in t["verdict"] and "zeros" in t["verdict"]
    assert "too few" not in t["verdict"]


def test_losing_laps_is_named_before_any_effort_saving():
    rows = _rows({"previous": 60.0, "learned": 50.0}, n_tracks=3, fail={("learned", 0)})
    (t,) = verdict_tables(rows, PT, {"train": ["T0", "T1", "T2"], "zero-shot": []})
    assert "completes fewer laps than previous (4 vs 6)" in t["verdict"]


def test_too_few_pairs_get_no_p_value_and_say_why():
    rows = _rows({"previous": 60.0, "learned": 61.0}, n_tracks=1, seeds=(0,))
    (t,) = verdict_tables(rows, PT, {"train": ["T0"], "zero-shot": []})
    assert math.isnan(t["ratios"]["previous"]["effort"]["p"])
    assert "needs more evaluations than previous" in t["verdict"]
    assert "too few for a significance test" in t["verdict"]


def test_mppi_budgets_are_samples_never_a_cap():
    assert budget_label(NAV, 200) == "200 samples"
    assert budget_label(PT, 100) == "evaluation cap 100"


def test_write_verdict_writes_summary_md_and_the_overview_figure(tmp_path, caplog):
    problem = make_problem(load_group("env", "f1tenth"), load_group("solver", "cobyla"))
    rows = _rows({"zeros": 80.0, "previous": 60.0, "learned": 50.0}, n_tracks=2)
    for r, name in zip(rows, [t for t in problem.scene_names("test") for _ in range(6)]):
        r["track"] = name
    with caplog.at_level("INFO", logger="torchrl_warmstart"):
        path = write_verdict({"runs": rows}, problem, tmp_path)
    md = path.read_text()
    assert md.startswith("# COBYLA path tracking: summary")
    assert "**Verdict (zero-shot, evaluation cap 100):" in md
    assert "| learned / baseline | evaluations | ms/step | mean \\|xte\\| (m) |" in md
    assert (tmp_path / "overview.png").stat().st_size > 5_000
    assert "verdict:" in caplog.text and str(path) in caplog.text


def test_an_mppi_summary_shows_samples_and_compares_steps(tmp_path):
    problem = make_problem(load_group("env", "nav"), load_group("solver", "mppi"))
    rows = []
    for i, name in enumerate(problem.scene_names("test")):
        for spawn in (0, 1):
            for m, steps in (("zeros", 130), ("previous", 92), ("learned", 88)):
                rows.append({"track": name, "method": m, "cap": 200, "seed": 0, "spawn": spawn,
                             "goal_reached": True, "steps": steps + i + spawn,
                             "n_evals_mean": 200.0, "solve_time_ms_mean": 5.0,
                             "policy_time_ms_mean": 0.1, "hit_steps": 0})
    md = write_verdict({"runs": rows}, problem, tmp_path, figure=False).read_text()
    assert "## test, 200 samples" in md and "cap" not in md
    assert "| method | goals | samples per step | steps | ms/step (policy) | hit steps |" in md
    assert "learned needs fewer steps than previous" in md
